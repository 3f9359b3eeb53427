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
from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import Any

from ..knowledge.environment import EnvironmentKnowledge
from ..sim.actions import VERBS, ActionParseError, parse_action
from ..sim.catalog import normalize_type
from .base import DONE, MOTOR_PREFIX, QUIT, SUBTASK_PREFIX, Production, Situation, family_regex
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
    """Parse one or more rules. Raises RuleError naming the rule, line and problem."""
    rules: list[Rule] = []
    cur: dict[str, Any] | None = None

    def finish(line_no: int) -> None:
        nonlocal cur
        if cur is None:
            return
        if cur["action"] is None:
            raise RuleError(cur["name"], line_no, "missing THEN line", source)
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
    return rules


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


def _parse_condition(rule: str, no: int, text: str, source: str) -> Condition:
    g = re.fullmatch(r"NOT\s*\((.*)\)", text)
    if g and not COND_RE.fullmatch(text[3:].strip()):
        items = [_parse_condition(rule, no, t, source) for t in _split_group(g.group(1))]
        if any(c.group for c in items):
            raise RuleError(rule, no, "NOT (...) groups cannot be nested", source)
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
        raise RuleError(rule, no, f"unknown motor action {body[:50]!r} (forms: move to X, "
                        "open X, close X, pick up X, put X in/on Y, slice X, toggle on/off X)",
                        source)
    raise RuleError(rule, no, "THEN takes 'motor action: ...', 'attend to subtask: ...' or "
                    "special action: 'done' / 'quit'", source)


# ----------------------------------------------------------------- compiling
_UNBOUND = object()


def _indexed(s: Situation, predicate: str, i: int, values: list[Any]) -> list[str] | None:
    """The only things that can make argument i of the predicate true, looked up instead
    of tried one by one (None where no lookup applies), nearest first as the full lists
    are: `located_in(<o>, <l>)` tried every object against every thing, 10^8 tests a
    step in a kitchen of 10,000 objects."""
    env = s.env
    if predicate == "located_in" and i == 1:
        o = env.objects.get(values[0])
        loc = o.location if o is not None else None
        return [loc] if loc in env.receptacles or loc in env.objects else []
    if predicate == "located_in" and i == 0 and values[1] is not _UNBOUND:
        return _index(s, "_by_location", s.objects_by_distance,
                      lambda x: env.objects[x].location).get(values[1], [])
    if predicate == "is_a" and i == 0 and values[1] is not _UNBOUND:
        if values[1] in env.receptacles or values[1] in env.objects:
            return [values[1]]  # a task naming the very thing by its id (see _is_a)
        return _index(s, "_by_type", s.receptacles_by_distance + s.objects_by_distance,
                      lambda x: normalize_type(env.type_of(x) or "")).get(
            normalize_type(values[1]), [])
    if predicate == "holding":
        return [env.gripper] if env.gripper in env.objects else []
    if predicate == "at":
        return [env.location] if env.location in env.receptacles else []
    return None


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


def _index(s: Situation, name: str, things: list[str], key) -> dict[Any, list[str]]:
    """`things` grouped by key(thing), in their order; built once per step."""
    cache = s.__dict__.get(name)
    if cache is None:
        cache = {}
        for x in things:
            cache.setdefault(key(x), []).append(x)
        s.__dict__[name] = cache
    return cache
MAX_BINDINGS = 1000
"""Bindings tried per precondition for one whose action can be taken now (the nearest
first); a rule whose first thousand all cannot be taken does not apply."""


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
        for c in rule.conditions:
            if c.negated and not c.group:
                self._positive[id(c)] = (replace(c, negated=False),)
        groups = [g for cond in rule.conditions for g in cond.group]
        for c in [*rule.conditions, *groups, *(q for qs in self._positive.values() for q in qs)]:
            self._key[id(c)] = f"{c.predicate}({', '.join(_arg_text(a) for a in c.args)})"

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
        self.unknown_statements = []
        matches = situation.__dict__.setdefault("_task_match", {})
        if self.family not in matches:
            matches[self.family] = self.match_task(situation.task)
        task_vars = matches[self.family]
        if task_vars is None:
            return False, f"the current task is not '{self.family}'"
        ids = situation.__dict__.get("_id_index") or situation.__dict__.setdefault(
            "_id_index", _id_index(situation))
        start = {k: ids.get(v.lower(), v) for k, v in task_vars.items()}
        self._start = start
        furthest = [0]
        self._env = situation.env
        self.impossible = ""
        for n, b in enumerate(self._solve(situation, 0, start, furthest)):
            self.bindings = b
            if situation.can_take(action := self.apply()):
                return True, ""
            self.impossible = self.impossible or action
            if n + 1 >= MAX_BINDINGS:
                break
        if self.impossible:
            return False, f"it holds, but its action cannot be taken now: {self.impossible}"
        if self.unknown_statements:
            return False, f"got unknown statement: {self.unknown_statements[0]}"
        return False, self._reasons[furthest[0]]

    def holds_with(self, situation: Situation, bindings: dict[str, str]) -> bool:
        """Whether the conditions hold with some of their variables bound beforehand (the
        induce writer tests candidate conditions on a decision's own things)."""
        return next(self._solve(situation, 0, dict(bindings), [0]), None) is not None

    def can_give(self, situation: Situation, action: str, limit: int = 1000) -> bool:
        """Whether some binding under which the precondition holds (not only the first,
        which the engine fires) gives `action`; call after a successful precondition on
        the same situation. The first binding is kept."""
        first = self.bindings
        try:
            for n, b in enumerate(self._solve(situation, 0, self._start, [0])):
                self.bindings = b
                if self.apply() == action:
                    return True
                if n + 1 >= limit:
                    break
            return False
        finally:
            self.bindings = first

    def _solve(self, s: Situation, i: int, b: dict[str, str],
               furthest: list[int]) -> Iterator[dict[str, str]]:
        conds = self.rule.conditions
        if i == len(conds):
            yield b
            return
        furthest[0] = max(furthest[0], i)
        c = conds[i]
        if c.negated:
            if not any(True for _ in self._holds(s, c.group or self._positive[id(c)], b)):
                yield from self._solve(s, i + 1, b, furthest)
            return
        for b2 in self._ground(s, c, b):
            yield from self._solve(s, i + 1, b2, furthest)

    def _holds(self, s: Situation, conds: tuple[Condition, ...],
               b: dict[str, str]) -> Iterator[dict[str, str]]:
        """Solutions of a conjunction (for NOT groups); negated items inside are
        negation as failure too."""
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

    def _ground_all(self, s: Situation, c: Condition, b: dict[str, str],
                    p) -> Iterator[dict[str, str]]:
        values: list[Any] = []
        for a, k in zip(c.args, p.kinds, strict=True):
            if a.kind == "var":
                values.append(b.get(a.value, _UNBOUND))
            elif a.kind == "string":
                values.append(self._fill_statement(s, a.value, b) if k == "S" else a.value)
            else:
                values.append(a.value)
        free = [i for i, v in enumerate(values) if v is _UNBOUND]
        if not free:
            if self._test(p, s, tuple(values)):
                yield b
            return
        i = free[0]
        var = c.args[i].value
        kind = p.kinds[i]
        indexed = _indexed(s, p.name, i, values)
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


def _id_index(s: Situation) -> dict[str, str]:
    """Task values that name a known entity become that entity's id (case ignored)."""
    idx = {k.lower(): k for k in s.env.receptacles}
    idx.update({k.lower(): k for k in s.env.objects})
    return idx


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
