"""The rule language in which an LLM writes rules, and its compiler.

    RULE find_done_holding
    FAMILY "find a/an <object>"
    DESCRIPTION "IF the task is to find a/an <object> AND the gripper has it THEN done."
    IF holding(<o>)
    AND is_a(<o>, <object>)
    THEN special action: 'done'

IF/AND/THEN over the fixed predicate library (`predicates.py`), `NOT` for negation as
failure, SOAR-style `<variables>` bound from the FAMILY pattern or by matching known
receptacles and objects (nearest first). Actions: `motor action: <form>`,
`attend to subtask: <task text>`, `special action: 'done'` or `'quit'`. In actions, `<x>`
is the bound value and `<x:type>` its type; in statements (`fact`, `previous_task`) things
are named by their type, since world knowledge is general.

There is no escape into Python: the parser accepts only these tokens, and compiling
never evaluates any text.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace
from functools import lru_cache
from itertools import compress, filterfalse
from typing import Any

from ..knowledge.environment import EnvironmentKnowledge
from ..sim.actions import VERBS, ActionParseError, parse_action, spoken_verbs
from ..sim.catalog import normalize_type
from ..sim.families import family_regex
from .base import DONE, MOTOR_PREFIX, QUIT, SUBTASK_PREFIX, Production, Situation
from .predicates import BINDS_TYPE, PREDICATES, UnknownStatement

NAME_RE = re.compile(r"[a-z][a-z0-9_]{0,63}")
VAR_RE = re.compile(r"<([a-z_][a-z0-9_]*)(:type)?>")
CONST_RE = re.compile(r"[A-Za-z][A-Za-z0-9]*(?:_[A-Za-z0-9]+)*")
STRING_RE = re.compile(r'"([^"\\\n]*)"')
COND_RE = re.compile(r"(NOT\s+)?([a-z_]+)\s*\((.*)\)")


class RuleError(ValueError):
    """A rule that does not parse or compile; names the rule, the line and the problem."""

    def __init__(self, rule: str, line: int, problem: str, source: str = ""):
        where = f"{source}:" if source else ""
        super().__init__(f"{where}line {line}: rule {rule or '?'}: {problem}")
        self.rule, self.line, self.problem = rule, line, problem


class RuleSizeError(RuleError):
    """A rule past MAX_CONDITIONS or MAX_VARIABLES (a learner may write one and should
    say so: induction's fit refused such rules with no word)."""


@dataclass(frozen=True)
class Arg:
    kind: str  # "var", "const", "string", "bool"
    value: str
    as_type: bool = False


@dataclass(frozen=True)
class Condition:
    negated: bool
    predicate: str
    args: tuple[Arg, ...]
    line: int
    group: tuple[Condition, ...] = ()
    """For `NOT (c1 AND c2 ...)`: no binding satisfies all of them (predicate is empty)."""

    def text(self) -> str:
        if self.group:
            return "NOT (" + " AND ".join(c.text() for c in self.group) + ")"
        return ("NOT " if self.negated else "") + f"{self.predicate}(" + ", ".join(
            _arg_text(a) for a in self.args) + ")"


def _arg_text(a: Arg) -> str:
    if a.kind == "var":
        return f"<{a.value}{':type' if a.as_type else ''}>"
    if a.kind == "string":
        return f'"{a.value}"'
    return a.value


@dataclass(frozen=True)
class Rule:
    name: str
    family: str
    description: str
    conditions: tuple[Condition, ...]
    action: str
    line: int = 1

    def to_text(self) -> str:
        lines = [f"RULE {self.name}", f'FAMILY "{self.family}"']
        if self.description:
            lines.append(f'DESCRIPTION "{self.description}"')
        for i, c in enumerate(self.conditions):
            lines.append(("IF " if i == 0 else "AND ") + c.text())
        lines.append(f"THEN {self.action}")
        return "\n".join(lines) + "\n"


# ------------------------------------------------------------------- parsing
def _split_args(text: str) -> list[str]:
    """Split on commas outside double quotes."""
    parts, cur, quoted = [], "", False
    for ch in text:
        if ch == '"':
            quoted = not quoted
        if ch == "," and not quoted:
            parts.append(cur.strip())
            cur = ""
        else:
            cur += ch
    if cur.strip() or parts:
        parts.append(cur.strip())
    return parts


def _parse_arg(tok: str) -> Arg | None:
    if m := VAR_RE.fullmatch(tok):
        return Arg("var", m.group(1), bool(m.group(2)))
    if m := STRING_RE.fullmatch(tok):
        return Arg("string", m.group(1))
    if tok in ("true", "false"):
        return Arg("bool", tok)
    if CONST_RE.fullmatch(tok) and "__" not in tok:
        return Arg("const", tok)
    return None


def parse_rules(text: str, source: str = "") -> list[Rule]:
    """Parse one or more rules. Raises RuleError naming the rule, line and problem.
    Rules are immutable, so a text parsed before is not parsed again (the decision set
    rebuilds an agent on the hand-written rules for every item it reads)."""
    return list(_parse(text, source))


@lru_cache(maxsize=1024)
def _parse(text: str, source: str) -> tuple[Rule, ...]:
    rules: list[Rule] = []
    cur: dict[str, Any] | None = None

    def finish(line_no: int) -> None:
        nonlocal cur
        if cur is None:
            return
        if cur["action"] is None:
            raise RuleError(cur["name"], line_no, "missing THEN line", source)
        _check_size(cur, source)
        rules.append(Rule(cur["name"], cur["family"], cur["description"],
                          tuple(cur["conds"]), cur["action"], cur["line"]))
        cur = None

    for no, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        keyword, _, rest = line.partition(" ")
        rest = rest.strip()
        name = cur["name"] if cur else ""
        if keyword == "RULE":
            finish(no)
            if not NAME_RE.fullmatch(rest) or "__" in rest:
                raise RuleError(rest, no, "a rule name is lower case letters, digits and "
                                "underscores (at most 64, no '__')", source)
            cur = {"name": rest, "family": None, "description": "", "conds": [],
                   "action": None, "line": no}
            continue
        if cur is None:
            raise RuleError("", no, f"expected 'RULE <name>', got {line[:60]!r}", source)
        if cur["action"] is not None:
            raise RuleError(name, no, "nothing may follow the THEN line of a rule", source)
        if keyword == "FAMILY":
            m = STRING_RE.fullmatch(rest)
            if not m or not m.group(1).strip():
                raise RuleError(name, no, 'FAMILY takes a quoted task family, e.g. '
                                'FAMILY "find a/an <object>"', source)
            cur["family"] = m.group(1).strip()
            try:
                family_regex(cur["family"])
            except ValueError as e:
                raise RuleError(name, no, str(e), source) from None
        elif keyword == "DESCRIPTION":
            m = STRING_RE.fullmatch(rest)
            if not m:
                raise RuleError(name, no, "DESCRIPTION takes one double-quoted string "
                                "without quotes or backslashes inside", source)
            cur["description"] = m.group(1)
        elif keyword in ("IF", "AND"):
            if cur["family"] is None:
                raise RuleError(name, no, "FAMILY must come before the conditions", source)
            if (keyword == "IF") != (not cur["conds"]):
                raise RuleError(name, no, "the first condition starts with IF, the others "
                                "with AND", source)
            cur["conds"].append(_parse_condition(name, no, rest, source))
        elif keyword == "THEN":
            if cur["family"] is None:
                raise RuleError(name, no, "FAMILY must come before THEN", source)
            cur["action"] = _parse_action(name, no, rest, source)
        else:
            raise RuleError(name, no, f"unknown keyword {keyword[:30]!r} (expected RULE, "
                            "FAMILY, DESCRIPTION, IF, AND or THEN)", source)
    finish(len(text.splitlines()) + 1)
    if not rules:
        raise RuleError("", 1, "no rule found", source)
    return tuple(rules)


MAX_CONDITIONS = 32
"""The most conditions (each of a NOT group counted) a rule may have: the rules written by
hand or learned have at most 16, and each is one more search a step."""
MAX_VARIABLES = 16
"""The most <variables> a rule may name (at most 9 in those): each bound one is one more
level of the search for a binding (a rule of 10,000 took 46 s a step)."""


def _check_size(rule: dict[str, Any], source: str) -> None:
    """A rule within MAX_CONDITIONS and MAX_VARIABLES."""
    conds = sum(len(c.group) or 1 for c in rule["conds"])
    if conds > MAX_CONDITIONS:
        raise RuleSizeError(rule["name"], rule["line"], f"{conds} conditions; a rule has "
                            f"at most {MAX_CONDITIONS}", source)
    names = {v for c in rule["conds"] for v in _var_args(c)} | {
        v for v, _ in VAR_RE.findall(f"{rule['family']} {rule['action']}")}
    if len(names) > MAX_VARIABLES:
        raise RuleSizeError(rule["name"], rule["line"], f"{len(names)} variables; a rule "
                            f"names at most {MAX_VARIABLES}", source)


def _split_group(text: str) -> list[str]:
    """Split `a(x) AND NOT b(y)` on AND outside quotes and parentheses."""
    parts, cur, depth, quoted, i = [], "", 0, False, 0
    while i < len(text):
        ch = text[i]
        if ch == '"':
            quoted = not quoted
        elif not quoted and ch == "(":
            depth += 1
        elif not quoted and ch == ")":
            depth -= 1
        if not quoted and depth == 0 and text.startswith(" AND ", i):
            parts.append(cur.strip())
            cur, i = "", i + 5
            continue
        cur += ch
        i += 1
    parts.append(cur.strip())
    return parts


def _parse_condition(rule: str, no: int, text: str, source: str,
                     grouped: bool = False) -> Condition:
    g = re.fullmatch(r"NOT\s*\((.*)\)", text)
    if g and not COND_RE.fullmatch(text[3:].strip()):
        if grouped:  # refused before it is parsed: NOT nested 5,000 deep overflowed
            raise RuleError(rule, no, "NOT (...) groups cannot be nested", source)
        items = [_parse_condition(rule, no, t, source, grouped=True)
                 for t in _split_group(g.group(1))]
        return Condition(True, "", (), no, tuple(items))
    m = COND_RE.fullmatch(text)
    if not m:
        raise RuleError(rule, no, f"a condition is [NOT] predicate(arg, ...), got {text[:60]!r}",
                        source)
    negated, pred, arg_text = bool(m.group(1)), m.group(2), m.group(3)
    if pred not in PREDICATES:
        raise RuleError(rule, no, f"unknown predicate {pred!r} (known: "
                        f"{', '.join(sorted(PREDICATES))})", source)
    args = []
    for tok in _split_args(arg_text):
        a = _parse_arg(tok)
        if a is None:
            raise RuleError(rule, no, f"bad argument {tok[:40]!r}: expected <variable>, a "
                            'name, a "string" or true/false', source)
        args.append(a)
    return Condition(negated, pred, tuple(args), no)


def _parse_action(rule: str, no: int, text: str, source: str) -> str:
    if text in (DONE, QUIT):
        return text
    if text.startswith(SUBTASK_PREFIX):
        task = text[len(SUBTASK_PREFIX):].strip()
        if not task or not re.fullmatch(r"[A-Za-z0-9 /<>:_'-]+", task):
            raise RuleError(rule, no, "attend to subtask: takes a task text of words and "
                            "<variables>", source)
        return SUBTASK_PREFIX + task
    if text.startswith(MOTOR_PREFIX):
        body = text[len(MOTOR_PREFIX):].strip()
        for v in VERBS:
            # a second argument follows the preposition: put <o> in <r>
            shape = v.args[:1] + ("in|on",) + v.args[1:] if len(v.args) > 1 else v.args
            if body.startswith(v.words + " "):
                toks = body[len(v.words):].split()
                if len(toks) == len(shape) and all(
                    (re.fullmatch(s, t) if s == "in|on" else _parse_arg(t) is not None
                     and _parse_arg(t).kind in ("var", "const"))  # type: ignore[union-attr]
                    for s, t in zip(shape, toks, strict=True)
                ):
                    return MOTOR_PREFIX + body
        raise RuleError(rule, no, f"unknown motor action {body[:50]!r} (forms: "
                        f"{spoken_verbs()})", source)
    raise RuleError(rule, no, "THEN takes 'motor action: ...', 'attend to subtask: ...' or "
                    "special action: 'done' / 'quit'", source)


# ----------------------------------------------------------------- compiling
_UNBOUND = object()


def _indexed(s: Situation, predicate: str, i: int, values: list[Any]) -> list[str] | None:
    """The things that make argument i of the predicate true, all of them true (so they
    are not tested again), looked up instead of tried one by one (None where no lookup
    applies), nearest first as the full lists are: `located_in(<o>, <l>)` tried every
    object against every thing, 10^8 tests a step in a kitchen of 10,000 objects."""
    env = s.env
    if predicate == "located_in" and i == 1:
        o = env.objects.get(values[0])
        loc = o.location if o is not None else None
        return [loc] if loc in env.receptacles or loc in env.objects else []
    if predicate == "located_in" and i == 0 and values[1] is not _UNBOUND:
        return env.at_place().get(values[1], [])  # one place: one distance, id order
    if predicate == "is_a" and i == 0 and values[1] is not _UNBOUND:
        if values[1] in env.receptacles or values[1] in env.objects:
            return [values[1]]  # a task naming the very thing by its id (see _is_a)
        return _of_type(s, normalize_type(values[1]))
    if predicate == "holding":
        return [env.gripper] if env.gripper in env.objects else []
    if predicate == "at":
        return [env.location] if env.location in env.receptacles else []
    return None


def _truth(s: Situation, p, k: int, values: tuple[Any, ...]) -> set[str]:
    """Every known thing x for which p holds with x as argument k (the others given):
    one pass per step, shared by every rule, where a rule would otherwise test its
    candidates one by one. The lookups of `_indexed`, complete here: `is_a` of a type
    named by an id also holds for that id's twins."""
    cache: dict = s.__dict__.setdefault("_truth", {})
    key = (p.name, k, tuple("" if v is _UNBOUND else v for v in values))
    got = cache.get(key)
    if got is None:
        env = s.env

        def known(x: Any) -> set[str]:
            return {x} if x in env.receptacles or x in env.objects else set()
        if p.name == "is_a" and k == 0:
            got = set(_of_type(s, normalize_type(values[1]))) | known(values[1])
        elif p.name == "located_in" and k == 0:
            got = set(env.at_place().get(values[1], []))
        elif p.name == "located_in":
            o = env.objects.get(values[0])
            got = known(o.location) if o is not None else set()
        elif p.name in ("holding", "at"):
            got = known(env.gripper if p.name == "holding" else env.location)
        elif p.holds_of is not None and len(values) == 1:
            got = p.holds_of(s)
        else:  # an R argument holds only of a receptacle (predicates.py)
            things = (env.receptacles.keys() if p.kinds[k] == "R"
                      else env.receptacles.keys() | env.objects.keys())
            test = p.test
            got = ({x for x in things if test(s, (x,))} if len(values) == 1 else
                   {x for x in things if test(s, values[:k] + (x,) + values[k + 1:])})
        cache[key] = got
    return got


class _Solutions:
    """An iterator's items, produced as the first reader asks for them and kept for any
    later reader (the other rules of the step)."""

    def __init__(self, items: Iterator[Any]):
        self._items = items
        self._got: list[Any] = []
        self._done = False

    def __iter__(self) -> Iterator[Any]:
        i = 0
        while True:
            if i == len(self._got):
                if self._done:
                    return
                try:
                    self._got.append(next(self._items))
                except StopIteration:
                    self._done = True
                    return
            yield self._got[i]
            i += 1


def _of_type(s: Situation, normal: str) -> list[str]:
    """Known things of the normalised type, nearest first (receptacles, then objects)."""
    cache: dict = s.__dict__.setdefault("_of_type", {})
    got = cache.get(normal)
    if got is None:
        recs = s.env.receptacles
        got = cache[normal] = [r for r in s.receptacles_by_distance
                               if normalize_type(recs[r].type) == normal
                               ] + s.objects_of_type(normal)
    return got


def _places(s: Situation) -> dict[str, str]:
    """Each known object's place where that is a known thing (what `located_in(<o>,
    <place>)` binds)."""
    return s.env.places()


def _place(places: dict[str, str], x: str | None, hops: int) -> str | None:
    """x's place `hops` places up (0: x itself), None where there is none known."""
    for _ in range(hops):
        x = places.get(x)  # type: ignore[arg-type]
    return x


def _twin_group(c: Condition) -> tuple[Arg, Arg, Arg] | None:
    """(<v>, T, W) for `NOT (is_a(<v>, T) AND NOT same(<v>, W))`, "no other thing of
    type T than W" (same's arguments either way round), else None: it is decided from a
    count of the things of each type (`_has_twin`), not by trying each of them."""
    if len(c.group) != 2:
        return None
    a, n = c.group
    if (a.negated or a.predicate != "is_a" or a.args[0].kind != "var"
            or not n.negated or n.predicate != "same"):
        return None
    v = a.args[0]
    others = [x for x in n.args if not (x.kind == "var" and x.value == v.value)]
    if len(others) != 1 or a.args[1] == v:
        return None
    return v, a.args[1], others[0]


def _twin_hops(f: Condition, earlier: set[str], bound: set[str], up: dict[str, int],
               typed: dict[str, int]) -> tuple[int | None, int | None] | None:
    """Where a binder may take the twin group f as a filter (`_twin_group`): how many
    places up from its thing are the thing whose type is T and the thing W (None: bound
    before the binder, or not a variable); None where f is no such filter."""
    tw = _twin_group(f)
    if tw is None or tw[0].value in earlier:
        return None
    _, t, w = tw
    t_hop = typed.get(t.value) if t.kind == "var" else None
    w_hop = up.get(w.value) if w.kind == "var" else None
    if (t.kind == "var" and t_hop is None and t.value not in bound
            or w.kind == "var" and w_hop is None and w.value not in bound
            or t_hop is None and w_hop is None):
        return None
    return t_hop, w_hop


def _type_count(s: Situation, t: str) -> set[str]:
    """The things is_a(<v>, t) grounds, told apart as `same` tells them (by normalised
    id), counted up to two: kept per type and step, so whether a thing has a twin is one
    lookup, not a search."""
    cache: dict = s.__dict__.setdefault("_type_count", {})
    norms = cache.get(t)
    if norms is None:
        norms = cache[t] = set()
        for x in _indexed(s, "is_a", 0, [_UNBOUND, t]) or ():
            norms.add(normalize_type(x))
            if len(norms) == 2:
                break
    return norms


def _has_twin(s: Situation, t: str, w: str) -> bool:
    """Whether is_a(<v>, t) holds of a thing <v> not the same as w (`_twin_group`)."""
    norms = _type_count(s, t)
    return len(norms) > 1 or bool(norms) and normalize_type(w) not in norms


def _without_twins(s: Situation, places: dict[str, str], xs: list[str], hops: tuple,
                   fixed: tuple) -> list[str]:
    """The candidates xs for which a twin group does not hold (`RuleProduction._twin_of`
    for each, read per type: a normalised id is computed only for a type of one thing)."""
    env = s.env
    ts = [fixed[0]] * len(xs) if hops[0] is None else [
        env.type_of(_place(places, x, hops[0])) for x in xs]  # type: ignore[arg-type]
    ws = [fixed[1]] * len(xs) if hops[1] is None else xs if hops[1] == 0 else [
        _place(places, x, hops[1]) for x in xs]
    many, single = set(), {}  # a type or a place not known yet: kept (`_twin_of`)
    for t in set(ts) - {None}:
        norms = _type_count(s, t)
        if len(norms) > 1:
            many.add(t)
        elif norms:
            single[t] = next(iter(norms))
    return [x for x, t, w in zip(xs, ts, ws, strict=True) if t not in many and (
        t not in single or w is None or normalize_type(w) == single[t])]


def _pure(c: Condition) -> bool:
    """Whether c reads only the knowledge: a statement (`fact`) may ask the oracle and
    report an unknown statement, so no condition is moved past one, nor one pruned."""
    return all("S" not in PREDICATES[g.predicate].kinds for g in (c.group or (c,)))


def _var_args(c: Condition) -> list[str]:
    return [a.value for g in (c.group or (c,)) for a in g.args if a.kind == "var"]


@dataclass(frozen=True)
class _Binder:
    """A positive condition that binds one new variable `var` (argument `pos`), and the
    later conditions on that variable alone (`filters`) tested with it: a thing they
    reject would fail them wherever it went, so it is never tried. A filter may be on
    where the thing is (`located_in(<o>, <l>) AND is_a(<l>, Fridge)`): `hops` says how
    many places up from the thing its variable is; `located_in` itself, which binds that
    place, stays in the rule and is a filter that the place be known. So does
    `is_a(<o>, <t>)` binding <o>'s type, a filter that it has one; a twin group on that
    type (`_twin_group`) is then a filter too. `located_in(<o>, <l>)` binding both is a
    binder of <o> whose place is <l> (`place`)."""
    var: str
    pos: int
    filters: tuple[Condition, ...]
    hops: tuple[Any, ...]
    """Per filter, how many places up from the thing its variable is; for a "twin"
    filter, (that of its type's variable or None, that of its other thing or None)."""
    kinds: tuple[str, ...]
    """Per filter: "test" (a truth set), "place" (located_in: the place is known),
    "type" (is_a(<x>, <t>) binding <t>: x has a type) or "twin" (`_twin_group`)."""
    at: tuple[int, ...]
    """The filters' places in the rule."""
    next_to: tuple[bool, ...]
    """For each filter, whether only filters before it stand between it and the binder
    (a thing it rejected did get as far as it)."""
    key: tuple
    """What the candidates depend on besides the bindings (shared by rules alike)."""
    place: str = ""
    """For `located_in(<o>, <l>)` binding both: <l>, bound to the place of each <o>."""


_SKIP = "skip"
"""A plan's step for a condition an earlier binder's filters already decided."""

_SMALL = 32
"""Candidates of a binder tested one by one before its filters' truth sets are built:
the nearest thing that holds is found without a pass over every known thing."""


MAX_BINDINGS = 1000
"""Bindings tried per precondition for one whose action can be taken now (the nearest
first); a rule whose first thousand all cannot be taken does not apply."""

MAX_SEARCH = 200_000
"""Steps of one search for a binding (a condition tried under a binding, in NOT groups
too): the hand-written rules take at most a few thousand, while six variables each over
every receptacle took 30 s a step. A search that runs out gives up: the rule does not
apply (never that a NOT holds)."""


class _GaveUp(Exception):
    """A search for a binding took more than MAX_SEARCH steps."""


class RuleProduction(Production):
    """A Production compiled from the rule language."""

    def __init__(self, rule: Rule, source: str = ""):
        super().__init__()
        self.rule = rule
        self.name = rule.name
        self.family = rule.family
        self.description = rule.description
        self.provenance = {"source": "rule", "file": source}
        self._check(source)
        self.unknown_statements: list[str] = []
        self.impossible = ""
        """After a failed precondition: the action of the first binding under which the
        conditions held but whose action the situation says cannot be taken now."""
        self._env: EnvironmentKnowledge | None = None
        self._start: dict[str, str] = {}
        # Precomputed per condition (by identity): the positive form of a negated one,
        # and a text key under which its groundings are shared across rules in a step.
        self._reasons = [f"condition {i} does not hold: {c.text()}"
                         for i, c in enumerate(rule.conditions, 1)]
        self._positive: dict[int, tuple[Condition, ...]] = {}
        self._key: dict[int, str] = {}
        self._names: dict[int, list[str]] = {}
        self._plans: dict[tuple, tuple] = {}
        self._pruned = 0
        """The furthest place of a binder's filter that rejected a thing (`_furthest`)."""
        self._steps = 0
        """Steps of the search under way (MAX_SEARCH)."""
        self._orders: dict[tuple, tuple[Condition, ...]] = {}
        self._twins = {id(c.group): tw for c in rule.conditions
                       if c.group and (tw := _twin_group(c)) is not None}
        """The twin groups (`_twin_group`), by the identity of their conditions."""
        for c in rule.conditions:
            if c.negated and not c.group:
                self._positive[id(c)] = (replace(c, negated=False),)
        groups = [g for cond in rule.conditions for g in cond.group]
        for c in [*rule.conditions, *groups, *(q for qs in self._positive.values() for q in qs)]:
            self._key[id(c)] = f"{c.predicate}({', '.join(_arg_text(a) for a in c.args)})"
            self._names[id(c)] = _var_args(c)

    def _check(self, source: str) -> None:
        """Static checks: arity, argument kinds, every variable bound before use."""
        r = self.rule
        bound = {v for v, _ in VAR_RE.findall(r.family)}
        for c in r.conditions:
            if c.group:
                local = set(bound)
                for g in c.group:
                    local = self._check_condition(g, local, source)
                continue
            local = self._check_condition(c, bound, source)
            if not c.negated:
                bound = local
        for v, _ in VAR_RE.findall(r.action):
            if v not in bound:
                # The fix is said with the error, not only what is wrong: a model told
                # only that renamed or dropped the variable (benchmarks/RESULTS.md).
                raise RuleError(r.name, r.line, f"the action uses <{v}>, which no family "
                                "pattern or positive condition binds; add a condition "
                                f"without NOT that is true of it, such as is_a(<{v}>, "
                                "CounterTop) with its type", source)

    def _check_condition(self, c: Condition, bound: set[str], source: str) -> set[str]:
        """Check one predicate condition; return the variables bound after it."""
        r = self.rule
        p = PREDICATES[c.predicate]
        if len(c.args) != len(p.kinds):
            raise RuleError(r.name, c.line, f"{c.predicate} takes {len(p.kinds)} "
                            f"argument(s): {p.signature}", source)
        local = set(bound)
        for i, (a, k) in enumerate(zip(c.args, p.kinds, strict=True)):
            if k == "S":
                if a.kind != "string":
                    raise RuleError(r.name, c.line, f"argument {i + 1} of {c.predicate} "
                                    'must be a "quoted statement"', source)
                for v, _ in VAR_RE.findall(a.value):
                    if v not in local:
                        raise RuleError(r.name, c.line, f"variable <{v}> is used in a "
                                        "statement before it is bound", source)
            elif k == "B":
                if a.kind != "bool":
                    raise RuleError(r.name, c.line, f"argument {i + 1} of {c.predicate} "
                                    "must be true or false", source)
            elif a.kind == "bool" or (a.kind == "string" and k != "T"):
                raise RuleError(r.name, c.line, f"argument {i + 1} of {c.predicate} "
                                f"cannot be {_arg_text(a)}", source)
            elif a.kind == "var" and a.value not in local:
                if k == "T" and (c.predicate, i) not in BINDS_TYPE:
                    raise RuleError(r.name, c.line, f"variable <{a.value}> is used before "
                                    "it is bound", source)
                local.add(a.value)
        return local

    # ------------------------------------------------------------ evaluation
    def precondition(self, situation: Situation) -> tuple[bool, str]:
        return self._match(situation, True)

    def holds(self, situation: Situation) -> bool:
        return self._match(situation, False)[0]

    def violations(self, situation: Situation) -> set[tuple] | None:
        """For a rule whose every condition is a NOT (a goal of what must not be), the
        bindings that make one of them false, as (the condition's index, its bindings
        less the task's); None for any other rule. A look-ahead measures progress by
        them (learn.lookahead): the conditions hold where there are none."""
        conds = self.rule.conditions
        if not conds or not all(c.negated for c in conds):
            return None
        start_vars = self.match_task(situation.task)
        if start_vars is None:
            return None
        ids = _id_index(situation)
        start = {n: ids.get(v.lower(), v) for n, v in start_vars.items()}
        out: set[tuple] = set()
        self._steps = 0
        try:
            for i, c in enumerate(conds):
                for b in self._holds(situation, c.group or self._positive[id(c)],
                                     dict(start)):
                    out.add((i, frozenset((n, v) for n, v in b.items() if n not in start)))
        except _GaveUp:
            return None
        return out

    def _match(self, situation: Situation, reason: bool) -> tuple[bool, str]:
        self.unknown_statements = []
        matches = situation.__dict__.setdefault("_task_match", {})
        if self.family not in matches:
            matches[self.family] = self.match_task(situation.task)
        task_vars = matches[self.family]
        if task_vars is None:
            return False, f"the current task is not '{self.family}'"
        ids = _id_index(situation)
        start = {k: ids.get(v.lower(), v) for k, v in task_vars.items()}
        self._start = start
        furthest = [0]
        self._env = situation.env
        self.impossible = ""
        self._pruned = 0
        self._steps = 0  # one budget for the search and the reason (`_furthest`)
        try:
            for n, b in enumerate(self._solve(situation, 0, start, furthest)):
                self.bindings = b
                if situation.can_take(action := self.apply()):
                    return True, ""
                self.impossible = self.impossible or action
                if n + 1 >= MAX_BINDINGS:
                    break
        except _GaveUp:
            return False, (f"the search for a binding gave up after {MAX_SEARCH:,} steps "
                           "(too many variables over too many things)")
        if self.impossible:
            return False, f"it holds, but its action cannot be taken now: {self.impossible}"
        if self.unknown_statements:
            return False, f"got unknown statement: {self.unknown_statements[0]}"
        if not reason:
            return False, ""
        return False, self._reasons[self._furthest(situation, start, furthest[0])]

    def _furthest(self, s: Situation, start: dict[str, str], reached: int) -> int:
        """The first condition no binding got past, trying them in the rule's order: the
        longest prefix of the conditions that holds. The search got to `reached`; a thing
        a binder's filter rejected (`_Binder`) might have got as far as that filter, so
        the prefixes up to the furthest such are tried. Called where nothing held and no
        statement was unknown: a prefix reads only what the full search already read."""
        for k in range(self._pruned, reached, -1):
            if self._first(self._solve(s, 0, dict(start), [0], end=k)) is not None:
                return k
        return reached

    @staticmethod
    def _first(solutions: Iterator[dict[str, str]]) -> dict[str, str] | None:
        """The first binding of a search, None where there is none or it gave up."""
        try:
            return next(solutions, None)
        except _GaveUp:
            return None

    def holds_with(self, situation: Situation, bindings: dict[str, str]) -> bool:
        """Whether the conditions hold with some of their variables bound beforehand (the
        induce writer tests candidate conditions on a decision's own things)."""
        self._steps = 0
        return self._first(self._solve(situation, 0, dict(bindings), [0])) is not None

    def can_give(self, situation: Situation, action: str, limit: int = 1000) -> bool:
        """Whether some binding under which the precondition holds (not only the first,
        which the engine fires) gives `action`; call after a successful precondition on
        the same situation. The first binding is kept."""
        first = self.bindings
        self._steps = 0
        try:
            for n, b in enumerate(self._solve(situation, 0, self._start, [0])):
                self.bindings = b
                if self.apply() == action:
                    return True
                if n + 1 >= limit:
                    break
            return False
        except _GaveUp:
            return False
        finally:
            self.bindings = first

    def _solve(self, s: Situation, i: int, b: dict[str, str], furthest: list[int],
               end: int | None = None) -> Iterator[dict[str, str]]:
        """The bindings under which conditions i.. (to `end`) hold, in the order of trying
        them one by one in the rule's order, nearest first; `furthest` gets the index of
        the last condition reached."""
        conds = self.rule.conditions
        end = len(conds) if end is None else end
        key = (frozenset(b), i, end)
        got = self._plans.get(key)
        if got is None:
            got = self._plans[key] = self._plan(set(b), i, end)
        plan, first = got
        furthest[0] = max(furthest[0], i)
        for j in first:
            c = conds[j]
            if (self._exists(s, c.group or self._positive[id(c)], b) if c.negated
                    else next(iter(self._ground(s, c, b)), None) is None):
                if all(k in first for k in range(i, j)):
                    furthest[0] = max(furthest[0], j)
                else:
                    self._pruned = max(self._pruned, j)
                return
        yield from self._walk(s, plan, i, end, b, furthest)

    def _plan(self, bound: set[str], i0: int, end: int) -> tuple[tuple, tuple[int, ...]]:
        """How each condition is evaluated with the variables `bound` at i0: a _Binder
        for a positive one that binds one new thing (or a thing and its place), taking
        with it the later conditions on that thing alone, its places and its type
        (across conditions that only read the knowledge); _SKIP for those and for the
        conditions on no variable bound after i0, which are decided first, once (the
        second part of the plan); None to ground as written."""
        conds = self.rule.conditions
        plan: list = [None] * len(conds)
        first, later = [], set()
        for j in range(i0, end):
            c = conds[j]
            if not _pure(c):
                break
            if not later & set(_var_args(c)) and (c.negated or set(_var_args(c)) <= bound):
                first.append(j)
                plan[j] = _SKIP
            elif not c.negated:
                later.update(v for v in _var_args(c) if v not in bound)
        for i in range(i0, end):
            c = conds[i]
            if plan[i] is _SKIP or c.negated:
                continue
            new = [a for a in _var_args(c) if a not in bound]
            pos = [n for n, a in enumerate(c.args) if a.kind == "var" and a.value in new]
            # located_in(<o>, <l>) binding both binds <o> among the known objects, and
            # <l> as its place: <l>'s conditions are filters one place up
            both = c.predicate == "located_in" and len(new) == 2 and new[0] != new[1]
            if both or len(new) == 1 and PREDICATES[c.predicate].kinds[pos[0]] in "ROE":
                at, hops, kinds = [], [], []
                up = {new[0]: 0, new[1]: 1} if both else {new[0]: 0}
                typed: dict[str, int] = {}  # <t> of is_a(<x>, <t>) binding x's type
                earlier = bound | set(new)  # bound before conds[j] (by any condition)
                for j in range(i + 1, end):
                    f = conds[j]
                    if not _pure(f):
                        break
                    names = _var_args(f)
                    binds = [n for n in names if n not in earlier and not f.negated]
                    earlier |= set(binds)
                    if plan[j] is not None:
                        continue
                    if f.group:
                        hop = _twin_hops(f, earlier, bound, up, typed)
                        if hop is not None:
                            at.append(j)
                            hops.append(hop)
                            kinds.append("twin")
                            plan[j] = _SKIP
                        continue
                    if (f.predicate == "located_in" and not f.negated and len(names) == 2
                            and names[0] in up and names[1] not in bound | up.keys()):
                        at.append(j)  # the place of a thing: known, and maybe filtered
                        hops.append(up[names[0]] + 1)
                        kinds.append("place")
                        up[names[1]] = up[names[0]] + 1
                        continue
                    if (f.predicate == "is_a" and len(names) == 2 and names[0] in up
                            and binds == names[1:]):
                        at.append(j)  # binds a thing's type, kept in the rule to bind it
                        hops.append(up[names[0]])
                        kinds.append("type")
                        typed[names[1]] = up[names[0]]
                        continue
                    mine = [n for n in names if n in up]
                    if len(mine) == 1 and all(n in bound or n == mine[0] for n in names):
                        at.append(j)
                        hops.append(up[mine[0]])
                        kinds.append("test")
                        plan[j] = _SKIP
                filters = tuple(conds[j] for j in at)
                key = ("bind", self._key[id(c)], both, tuple(
                    kind + " " + f.text() for kind, f in zip(kinds, filters, strict=True)))
                next_to = tuple(at[:n] == list(range(i + 1, j)) for n, j in enumerate(at))
                plan[i] = _Binder(new[0], pos[0], filters, tuple(hops), tuple(kinds),
                                  tuple(at), next_to, key, new[1] if both else "")
            bound.update(new)
        return tuple(plan), tuple(first)

    def _walk(self, s: Situation, plan: tuple, i: int, end: int, b: dict[str, str],
              furthest: list[int]) -> Iterator[dict[str, str]]:
        self._count_step()
        if i == end:
            yield b
            return
        furthest[0] = max(furthest[0], i)
        c, step = self.rule.conditions[i], plan[i]
        if step is _SKIP:
            yield from self._walk(s, plan, i + 1, end, b, furthest)
        elif c.negated:
            if not self._exists(s, c.group or self._positive[id(c)], b):
                yield from self._walk(s, plan, i + 1, end, b, furthest)
        elif step is None:
            for b2 in self._ground(s, c, b):
                yield from self._walk(s, plan, i + 1, end, b2, furthest)
        else:
            sols, pruned = self._bind(s, c, step, b)
            places = _places(s)
            for x in sols:
                b2 = {**b, step.var: x, step.place: places[x]} if step.place else {
                    **b, step.var: x}
                yield from self._walk(s, plan, i + 1, end, b2, furthest)
            for n in pruned:
                if step.next_to[n] and step.kinds[n] != "twin":
                    furthest[0] = max(furthest[0], step.at[n])
                else:
                    self._pruned = max(self._pruned, step.at[n])

    def _bind(self, s: Situation, c: Condition, step: _Binder, b: dict[str, str]
              ) -> tuple[Iterable[str], set[int]]:
        """The values of step.var, in order, under which c and step.filters hold (the
        nearest few tested one by one, the rest read from truth sets, `_truth`, or from
        the count of things per type, `_type_count`), and the filters that rejected one
        (by index, complete once they are all read). Kept on the Situation as groundings
        are (`_ground`)."""
        key = (step.key, tuple(b.get(n, "") for n in self._names[id(c)]), tuple(
            tuple(b.get(n, "") for n in self._names[id(f)]) for f in step.filters))
        cache: dict = s.__dict__.setdefault("_ground_cache", {})
        got = cache.get(key)
        if got is None:
            p = PREDICATES[c.predicate]
            checks: list[tuple] = []
            for n, (f, h, kind) in enumerate(zip(step.filters, step.hops, step.kinds,
                                                 strict=True)):
                if kind == "twin":  # the other thing and the type, where already bound
                    _, t, w = _twin_group(f)  # type: ignore[misc]
                    fixed = [b.get(a.value) if a.kind == "var" else a.value for a in (t, w)]
                    checks.append((kind, n, h, tuple(fixed)))
                elif kind != "test":
                    checks.append((kind, n, h, None))
                else:
                    q = PREDICATES[f.predicate]
                    values = self._values(s, f, b, q)
                    checks.append((kind, n, h, (q, f.negated, values.index(_UNBOUND),
                                                tuple(values))))
            values = self._values(s, c, b, p)
            base = None if step.place else _indexed(s, p.name, step.pos, values)
            if step.place:  # located_in(<o>, <l>) binding both: o's place is known
                base = s.objects_by_distance
                checks.insert(0, ("place", -1, 1, None))
            elif base is None:  # the condition itself is a filter of every candidate
                base = {"R": s.receptacles_by_distance, "O": s.objects_by_distance}.get(
                    p.kinds[step.pos], s.things_by_distance)
                checks.insert(0, ("test", -1, 0, (p, False, step.pos, tuple(values))))
            # a twin group is one lookup per candidate: it runs first, so the thousands
            # of apples it rejects build no truth set (what it rejects may not have got as
            # far as it: `_walk` leaves that to `_furthest`)
            checks.sort(key=lambda check: check[0] != "twin")
            pruned: set[int] = set()
            got = cache[key] = (_Solutions(self._filtered(s, base, checks, pruned)), pruned)
        return got

    def _keeps(self, s: Situation, places: dict[str, str], x: str, kind: str, h: Any,
               data: Any) -> bool:
        """Whether the binder's check (`_bind`) keeps the candidate x, tested alone."""
        if kind == "twin":
            return not self._twin_of(s, places, x, h, data)
        y = _place(places, x, h)
        if y is None or kind == "place":
            return y is not None
        if kind == "type":
            return bool(s.env.type_of(y))
        q, neg, k, v = data
        return self._test(q, s, v[:k] + (y,) + v[k + 1:]) != neg

    @staticmethod
    def _twin_of(s: Situation, places: dict[str, str], x: str, hops: tuple, fixed: tuple
                 ) -> bool:
        """Whether a twin group (`_twin_group`) holds for the candidate x: T the type of
        the thing hops[0] places up from x (or fixed), W the thing hops[1] up (or fixed).
        It is tested before the filters that bind them (`_bind`): where the place or the
        type is not known, x is kept for those filters to reject."""
        t = fixed[0] if hops[0] is None else s.env.type_of(_place(places, x, hops[0]))
        w = fixed[1] if hops[1] is None else _place(places, x, hops[1])
        return t is not None and w is not None and _has_twin(s, t, w)

    def _one_by_one(self, s: Situation, places: dict[str, str], xs: list[str],
                    checks: list, pruned: set[int]) -> Iterator[str]:
        """The candidates xs that every check keeps, each tested alone."""
        for x in xs:
            for kind, n, h, data in checks:
                if not self._keeps(s, places, x, kind, h, data):
                    if n >= 0:
                        pruned.add(n)
                    break
            else:
                yield x

    def _filtered(self, s: Situation, base: list[str], checks: list, pruned: set[int]
                  ) -> Iterator[str]:
        places = _places(s)
        yield from self._one_by_one(s, places, base[:_SMALL], checks, pruned)
        rest = base[_SMALL:]
        for i, (kind, n, h, data) in enumerate(checks):
            if not rest:
                return
            if len(rest) <= _SMALL:  # a few left: tested one by one, no truth set built
                yield from self._one_by_one(s, places, rest, checks[i:], pruned)
                return
            if kind == "twin":
                kept = _without_twins(s, places, rest, h, data)
                if n >= 0 and len(kept) < len(rest):
                    pruned.add(n)
                rest = kept
                continue
            up = [_place(places, x, h - 1) for x in rest] if h > 1 else rest
            if kind == "place":
                kept = list(compress(rest, map(places.__contains__, up)))
            elif kind == "type":
                type_of, get = s.env.type_of, places.get
                kept = [x for x, u in zip(rest, up, strict=True)
                        if (y := get(u) if h else u) is not None and type_of(y)]  # type: ignore[arg-type]
            else:
                q, neg, k, v = data
                t = _truth(s, q, k, v)
                if h:
                    get = places.get
                    kept = [x for x, u in zip(rest, up, strict=True)
                            if (y := get(u)) is not None and y not in t] if neg else list(
                        compress(rest, map(t.__contains__, map(get, up))))  # None is in no t
                else:
                    kept = list((filterfalse if neg else filter)(t.__contains__, rest))
            if n >= 0 and len(kept) < len(rest):
                pruned.add(n)
            rest = kept
        yield from rest

    def _count_step(self) -> None:
        """One more step of the search (MAX_SEARCH)."""
        self._steps += 1
        if self._steps > MAX_SEARCH:
            raise _GaveUp

    def _exists(self, s: Situation, conds: tuple[Condition, ...], b: dict[str, str]) -> bool:
        """Whether some binding satisfies the conjunction (a NOT's). Only existence is
        asked, so a group of positive conditions that read only the knowledge runs its
        most selective one first (`NOT (located_in(<o>, <c>) AND is_a(<c>, CounterTop))`
        tries the countertops, not every object)."""
        twin = self._twins.get(id(conds))
        if twin is not None:  # no other thing of a type: read from a count per type
            v, t, w = (b.get(a.value) if a.kind == "var" else a.value for a in twin)
            if v is None and t is not None and w is not None:
                return _has_twin(s, t, w)
        key = (id(conds), frozenset(b))
        order = self._orders.get(key)
        if order is None:
            order = self._orders[key] = _selective_order(conds, set(b))
        if order is not conds and any(self._names_a_thing(s, c, b) for c in conds):
            order = conds  # is_a of a type named by an id: tried as written
        return any(True for _ in self._holds(s, order, b))

    def _holds(self, s: Situation, conds: tuple[Condition, ...],
               b: dict[str, str]) -> Iterator[dict[str, str]]:
        """Solutions of a conjunction (for NOT groups); negated items inside are
        negation as failure too."""
        self._count_step()
        if not conds:
            yield b
            return
        c, rest = conds[0], conds[1:]
        if c.negated:
            if not any(True for _ in self._ground(s, c, b)):
                yield from self._holds(s, rest, b)
            return
        for b2 in self._ground(s, c, b):
            yield from self._holds(s, rest, b2)

    def _names_a_thing(self, s: Situation, c: Condition, b: dict[str, str]) -> bool:
        if c.predicate != "is_a":
            return False
        t = self._values(s, c, b, PREDICATES["is_a"])[1]
        return t in s.env.receptacles or t in s.env.objects

    def _ground(self, s: Situation, c: Condition, b: dict[str, str]) -> Iterator[dict[str, str]]:
        """Every extension of bindings b under which condition c holds (ignoring NOT).

        The solutions depend only on the condition and the values of its own variables,
        and the knowledge does not change while one step is matched, so they are kept on
        the Situation: a thousand rules that share `holding(<k>)` ground it once per step.
        They are found as they are asked for, nearest first: a rule that binds the nearest
        of 10,000 apples tries one, not all. World-knowledge statements are not cached (an
        unknown one is reported per rule).
        """
        p = PREDICATES[c.predicate]
        if "S" in p.kinds:
            yield from self._ground_all(s, c, b, p)
            return
        names = [a.value if a.kind == "var" else "" for a in c.args]
        key = (self._key[id(c)], tuple(b.get(n, "") if n else "" for n in names))
        cache: dict = s.__dict__.setdefault("_ground_cache", {})
        sols = cache.get(key)
        if sols is None:
            new = [n for n in dict.fromkeys(names) if n and n not in b]
            sols = cache[key] = _Solutions(tuple((n, b2[n]) for n in new)
                                           for b2 in self._ground_all(s, c, b, p))
        for assign in sols:
            yield {**b, **dict(assign)} if assign else b

    def _values(self, s: Situation, c: Condition, b: dict[str, str], p) -> list[Any]:
        """c's arguments under bindings b (_UNBOUND where a variable is not bound)."""
        values: list[Any] = []
        for a, k in zip(c.args, p.kinds, strict=True):
            if a.kind == "var":
                values.append(b.get(a.value, _UNBOUND))
            elif a.kind == "string":
                values.append(self._fill_statement(s, a.value, b) if k == "S" else a.value)
            else:
                values.append(a.value)
        return values

    def _ground_all(self, s: Situation, c: Condition, b: dict[str, str],
                    p) -> Iterator[dict[str, str]]:
        values = self._values(s, c, b, p)
        free = [i for i, v in enumerate(values) if v is _UNBOUND]
        if not free:
            if self._test(p, s, tuple(values)):
                yield b
            return
        i = free[0]
        var = c.args[i].value
        kind = p.kinds[i]
        indexed = _indexed(s, p.name, i, values)
        if indexed is not None and len(free) == 1:
            for cand in indexed:  # each makes the condition true
                yield {**b, var: cand}
            return
        if indexed is not None:
            cands = indexed
        elif kind == "T":
            first = values[0]
            t = s.env.type_of(first) if first is not _UNBOUND else None
            cands = [t] if t else []
        elif kind == "R":
            cands = s.receptacles_by_distance
        elif kind == "O":
            cands = s.objects_by_distance
        else:
            cands = s.receptacles_by_distance + s.objects_by_distance
        for cand in cands:
            yield from self._ground_all(s, c, {**b, var: cand}, p)

    def _test(self, p, s: Situation, values: tuple[str, ...]) -> bool:
        try:
            return p.test(s, values)
        except UnknownStatement as e:
            if str(e) not in self.unknown_statements:
                self.unknown_statements.append(str(e))
            return False

    @staticmethod
    def _fill_statement(s: Situation, text: str, b: dict[str, str]) -> str:
        def sub(m: re.Match[str]) -> str:
            v = b.get(m.group(1), m.group(0))
            return s.env.type_of(v) or v
        return VAR_RE.sub(sub, text)

    def apply(self) -> str:
        """The action with the bindings of the last successful precondition."""
        def sub(m: re.Match[str]) -> str:
            v = self.bindings.get(m.group(1), m.group(0))
            if m.group(2) and self._env is not None:
                return self._env.type_of(v) or v
            return v
        return VAR_RE.sub(sub, self.rule.action)

    def source_text(self) -> str:
        return self.rule.to_text()


def _selective_order(conds: tuple[Condition, ...], bound: set[str]) -> tuple[Condition, ...]:
    """The conjunction's conditions, most selective first, where their order cannot change
    whether it holds: all positive, none reading a statement, every variable they bind
    only ever a thing (drawn from the known things whatever binds it), and none whose
    lookup is narrower than its test (`at`, `holding`; `is_a` of an id, checked where it
    is used). Otherwise as written."""
    local = {a for a in _var_args_all(conds) if a not in bound}
    if any(c.negated or not _pure(c) or c.predicate in ("at", "holding") for c in conds) or any(
            a.kind == "var" and a.value in local and PREDICATES[c.predicate].kinds[n] not in "ROE"
            for c in conds for n, a in enumerate(c.args)):
        return conds
    left, out, bound = list(conds), [], set(bound)
    while left:
        best = min(left, key=lambda c: _cost(c, bound))
        left.remove(best)
        out.append(best)
        bound.update(_var_args(best))
    return tuple(out)


def _var_args_all(conds: tuple[Condition, ...]) -> list[str]:
    return [a for c in conds for a in _var_args(c)]


def _cost(c: Condition, bound: set[str]) -> int:
    """How many candidates grounding c tries, roughly: 0 a test, 1 one lookup, 2 a type's
    or a place's things, 3 the receptacles, 4 every known thing."""
    kinds = PREDICATES[c.predicate].kinds
    free = [n for n, a in enumerate(c.args) if a.kind == "var" and a.value not in bound]
    if not free:
        return 0
    if c.predicate in ("holding", "at") or (c.predicate == "located_in" and free == [1]):
        return 1
    if c.predicate in ("is_a", "located_in") and free == [0]:
        return 2
    return 3 if all(kinds[n] == "R" for n in free) else 4


def _id_index(s: Situation) -> dict[str, str]:
    """Task values that name a known entity become that entity's id (case ignored)."""
    return s.env.ids_by_lower()


def compile_rules(text: str, source: str = "") -> list[RuleProduction]:
    """Parse and compile; every problem is a RuleError naming rule, line and problem."""
    return [RuleProduction(r, source) for r in parse_rules(text, source)]


def validate_motor_template(action: str) -> str | None:
    """Check a rendered motor action parses (used after binding)."""
    if not action.startswith(MOTOR_PREFIX):
        return None
    try:
        parse_action(action)
    except ActionParseError as e:
        return str(e)
    return None
