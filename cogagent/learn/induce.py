"""The `induce` rule writer: rules built from decisions in code, not written by a model.

Soar learns rules from its own problem solving by chunking: the conditions come from
what the decision depended on. Here whoever decides (a model, or a rules teacher) is the
problem solver, and a rule is built from its decisions symbolically:

* The chosen option becomes the rule's action: the task's slots and the option's things
  become <variables> (an id is never written into a rule); decisions whose options have
  one shape (`move to _`, `attend to subtask: find a/an _`, `done`) are anti-unified, a
  type word that differs between them becoming `<v:type>` of a thing of that type.
* The candidate conditions are the facts of the predicate vocabulary about those things
  (and the thing held, the place the robot stands at, where each thing lies, whether some
  thing of a task's type is known, seen, sliced, ...) that hold in the decision's state,
  negated where they do not; over several decisions of one shape only the facts common
  to all of them remain (least general generalisation: drop what differs).
* The rule is the fewest of those conditions with which it is consistent with every
  decision of its family so far: it fires in each of its own decisions with the action
  chosen there (the single-state replay check, for each of them), and nowhere else with
  an action other than the one chosen there. Conditions are added one at a time, each the
  one that settles most of the decisions the rule still gets wrong (specialising on the
  counter-examples); a decision no rule of that shape can join consistently starts a
  rule of its own (a disjunction is several rules).
* Every new decision is also checked against the family's other induced rules; one that
  would now fire with another action is specialised, or removed when it cannot be.

The English line is generated from the conditions. Provenance says `induce`.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..atomic import write_json
from ..knowledge.world import WorldKnowledge
from ..productions.base import (
    DONE,
    MOTOR_PREFIX,
    QUIT,
    SUBTASK_PREFIX,
    Situation,
    family_regex,
    task_match,
)
from ..productions.memory import ProceduralMemory
from ..productions.predicates import PREDICATES
from ..productions.rule_lang import (
    VAR_RE,
    Rule,
    RuleError,
    RuleProduction,
    compile_rules,
)
from ..sim.catalog import normalize_type
from ..sim.types import GRIPPER
from .history import DecisionRecord
from .rulegen import same_up_to_type

MAX_CONDITIONS = 8
"""Conditions a rule may gain beyond the binders of its action's things."""
HOLE = "\x00"

UNARY_STATE = {"R": ("at", "explored", "fully_explored", "is_open", "is_empty", "visible"),
               "O": ("holding", "visible", "in_gripper_or_view", "location_known", "sliced",
                     "toggled_on", "is_open")}
UNARY_STATIC = {"R": ("openable",),
                "O": ("pickupable", "sliceable", "toggleable", "openable")}
EXIST_PROPS = ("in_gripper_or_view", "visible", "sliced", "holding", "location_known")


# ------------------------------------------------------------------ action shapes
@dataclass(frozen=True)
class Term:
    """One argument of a rule's action: a task `slot`, a `const` type word, a thing
    `var` (written <v>), or a thing whose type is written (`tvar`, <v:type>)."""

    kind: str
    value: str

    def text(self) -> str:
        if self.kind == "const":
            return self.value
        return f"<{self.value}{':type' if self.kind == 'tvar' else ''}>"


@dataclass(frozen=True)
class Shape:
    key: str
    """What decisions must share to be anti-unified: the option with its arguments cut
    out (`motor action: move to \\0`)."""
    values: tuple[str, ...]


def action_shape(action: str, sit: Situation, families: Iterable[str]) -> Shape:
    """Cut the things out of an option: ids of a motor action, slot values of a subtask
    (matched against the families it may belong to)."""
    if action in (DONE, QUIT):
        return Shape(action, ())
    if action.startswith(SUBTASK_PREFIX):
        sub = action[len(SUBTASK_PREFIX):].strip()
        for fam in sorted(families, key=len, reverse=True):
            slots = task_match(sub, family_regex(fam))
            if slots:
                names = VAR_RE.findall(fam)
                key = fam
                for n, _ in names:
                    key = key.replace(f"<{n}>", HOLE, 1)
                return Shape(SUBTASK_PREFIX + key, tuple(slots[n] for n, _ in names))
        return Shape(action, ())
    toks = action[len(MOTOR_PREFIX):].split()
    values = tuple(t for t in toks if sit.env.type_of(t) is not None)
    key = " ".join(HOLE if sit.env.type_of(t) is not None else t for t in toks)
    return Shape(MOTOR_PREFIX + key, values)


def render_action(key: str, terms: list[Term]) -> str:
    parts = key.split(HOLE)
    out = parts[0]
    for t, rest in zip(terms, parts[1:], strict=True):
        out += t.text() + rest
    return out


def _is_entity(sit: Situation, v: str) -> bool:
    return sit.env.type_of(v) is not None and v != GRIPPER


def initial_terms(shape: Shape, sit: Situation, slots: dict[str, str]) -> list[Term]:
    terms = []
    for i, v in enumerate(shape.values, 1):
        slot = next((s for s, sv in slots.items() if sv.lower() == v.lower()), None)
        if slot is not None:
            terms.append(Term("slot", slot))
        elif _is_entity(sit, v):
            terms.append(Term("var", f"a{i}"))
        else:
            terms.append(Term("const", v))
    return terms


def anti_unify(terms: list[Term], shape: Shape, sit: Situation,
               slots: dict[str, str]) -> list[Term] | None:
    """The least general terms covering both the rule's and this decision's option;
    None when no rule action can (an id where a type word was, another slot)."""
    out = []
    for i, (t, v) in enumerate(zip(terms, shape.values, strict=True), 1):
        entity = _is_entity(sit, v)
        if t.kind == "slot":
            if slots.get(t.value, "").lower() != v.lower():
                return None
            out.append(t)
        elif t.kind == "var":
            if not entity:
                return None
            out.append(t)
        elif t.kind == "const":
            if entity:
                return None
            out.append(t if v.lower() == t.value.lower() else Term("tvar", f"a{i}"))
        else:  # tvar
            if entity:
                return None
            out.append(t)
    return out


# ----------------------------------------------------------------- features
@dataclass(frozen=True)
class Feature:
    conds: tuple[str, ...]
    rank: int
    """Preference among equally useful conditions (lower first): the state of the
    decision's own things, then whether a thing of the task's type is known (seen,
    sliced, ...), where the things lie, the gripper and the place the robot is at, static
    properties, other types; naming a type of the kitchen's is the last resort (it
    generalises least)."""

    @property
    def key(self) -> str:
        return " AND ".join(self.conds)


def _kind(sit: Situation, v: str) -> str:
    return "R" if v in sit.env.receptacles else "O"


def _canon(word: str, sit: Situation) -> str:
    """A type word as the kitchen spells the type (`knife` -> `Knife`) where known."""
    n = normalize_type(word)
    for t in [*(r.type for r in sit.env.receptacles.values()),
              *(o.type for o in sit.env.objects.values())]:
        if normalize_type(t) == n:
            return t
    return word[:1].upper() + word[1:]


def _ok_const(t: str) -> bool:
    return bool(re.fullmatch(r"[A-Za-z][A-Za-z0-9]*", t))


def candidate_features(anchors: dict[str, str], sit: Situation, words: dict[str, str],
                       vocab: Iterable[str]) -> list[Feature]:
    """Every candidate condition about a decision's things, both polarities (the caller
    keeps those true in the state). `anchors`: variable -> id of the task's and the
    option's things; `words`: slots whose value is a type word (`<object>` = apple)."""
    env = sit.env
    fs: list[Feature] = []

    def add(rank: int, *conds: str) -> None:
        fs.append(Feature(tuple(conds), rank))

    for v, ident in anchors.items():
        k = _kind(sit, ident)
        for p in UNARY_STATE[k]:
            add(0, f"{p}(<{v}>)")
            add(0, f"NOT {p}(<{v}>)")
        for p in UNARY_STATIC[k]:
            add(4, f"{p}(<{v}>)")
            add(4, f"NOT {p}(<{v}>)")
        for s in words:
            add(1, f"is_a(<{v}>, <{s}>)")
            add(1, f"NOT is_a(<{v}>, <{s}>)")
        t = env.type_of(ident)
        if t and _ok_const(t):
            add(6, f"is_a(<{v}>, {t})")
        if k == "O":
            loc = env.objects[ident].location
            if loc and loc != GRIPPER and env.type_of(loc):
                where = f"located_in(<{v}>, <{v}_in>)"
                add(2, where)
                add(2, where, f"receptacle(<{v}_in>)")
                add(2, where, f"NOT receptacle(<{v}_in>)")
                add(2, where, f"at(<{v}_in>)")
                add(2, where, f"NOT at(<{v}_in>)")
                for s in words:
                    add(2, where, f"is_a(<{v}_in>, <{s}>)")
                    add(2, where, f"NOT is_a(<{v}_in>, <{s}>)")
                lt = env.type_of(loc)
                if lt and _ok_const(lt):
                    add(6, where, f"is_a(<{v}_in>, {lt})")
                    add(6, where, f"NOT is_a(<{v}_in>, {lt})")
            for v2, _id2 in anchors.items():
                if v2 != v:
                    add(2, f"located_in(<{v}>, <{v2}>)")
                    add(2, f"NOT located_in(<{v}>, <{v2}>)")
    add(3, "gripper_empty()")
    add(3, "NOT gripper_empty()")
    types = sorted({t for t in vocab if _ok_const(t)})
    if env.gripper and env.gripper in env.objects:
        h = "holding(<held>)"
        for s in words:
            add(3, h, f"is_a(<held>, <{s}>)")
            add(3, h, f"NOT is_a(<held>, <{s}>)")
        for t in types:
            add(5, h, f"is_a(<held>, {t})")
            add(5, h, f"NOT is_a(<held>, {t})")
    if env.location and env.location in env.receptacles:
        here = "at(<here>)"
        for p in ("is_open", "openable", "explored", "fully_explored"):
            add(3, here, f"{p}(<here>)")
            add(3, here, f"NOT {p}(<here>)")
        for s in words:
            add(3, here, f"is_a(<here>, <{s}>)")
            add(3, here, f"NOT is_a(<here>, <{s}>)")
        for t in types:
            add(5, here, f"is_a(<here>, {t})")
            add(5, here, f"NOT is_a(<here>, {t})")
    kinds = [(f"<{s}>", 1) for s in words] + [(t, 5) for t in types]
    for x, rank in kinds:
        add(rank, f"NOT is_a(<q>, {x})")
        add(rank, f"is_a(<q>, {x})")
        for p in EXIST_PROPS:
            add(rank, f"is_a(<q>, {x})", f"{p}(<q>)")
            add(rank, f"is_a(<q>, {x})", f"NOT {p}(<q>)")
            add(rank, f"NOT (is_a(<q>, {x}) AND {p}(<q>))")
        for y, _r in kinds:
            if y != x:
                add(rank, f"is_a(<q>, {x})", "located_in(<q>, <u>)", f"is_a(<u>, {y})")
                add(rank, f"NOT (is_a(<q>, {x}) AND located_in(<q>, <u>) AND is_a(<u>, {y}))")
    add(5, "NOT (receptacle(<q>) AND NOT explored(<q>))")
    add(5, "receptacle(<q>)", "NOT explored(<q>)")
    for t in types:
        add(5, f"NOT (receptacle(<q>) AND is_a(<q>, {t}) AND NOT explored(<q>))")
        add(5, f"NOT (located_in(<q>, <u>) AND is_a(<u>, {t}) AND pickupable(<q>))")
        add(5, "located_in(<q>, <u>)", f"is_a(<u>, {t})", "pickupable(<q>)")
    return fs


# ------------------------------------------------------------------ the rules
@dataclass
class InducedRule:
    name: str
    family: str
    key: str
    terms: list[Term]
    support: list[str]
    """Keys of the decisions whose option this rule must give."""
    features: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "family": self.family, "key": self.key,
                "terms": [[t.kind, t.value] for t in self.terms], "support": self.support,
                "features": self.features}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> InducedRule:
        return cls(str(d["name"]), str(d["family"]), str(d["key"]),
                   [Term(str(k), str(v)) for k, v in d["terms"]],
                   [str(s) for s in d["support"]], [str(f) for f in d["features"]])


@dataclass
class Event:
    kind: str
    """'learned', 'generalised', 'specialised', 'removed', 'rejected'."""
    rule: str
    family: str
    detail: str = ""
    text: str = ""


def _rename(conds: tuple[str, ...], n: int) -> tuple[str, ...]:
    """Give a feature's own (existential) variables names no other feature uses."""
    return tuple(re.sub(r"<(q|u)>", lambda m: f"<{m.group(1)}{n}>", c) for c in conds)


def english(conds: list[str], action: str) -> str:
    """A readable line from the conditions (what the rule checks, in the predicates'
    own words)."""
    def phrase(c: str) -> str:
        neg = c.startswith("NOT ")
        body = c[4:] if neg else c
        if body.startswith("("):
            inner = [phrase(x) for x in body[1:-1].split(" AND ")]
            return "there is no case where " + " and ".join(inner)
        m = re.fullmatch(r"([a-z_]+)\((.*)\)", body)
        if not m:
            return c
        pred = PREDICATES[m.group(1)]
        args = [a.strip() for a in m.group(2).split(",")] if m.group(2) else []
        doc = re.sub(r"\s*\(.*?\)", "", pred.doc)
        for a in args:
            doc = re.sub(r"<(receptacle|object|thing|type)>", a, doc, count=1)
        return ("not: " if neg else "") + doc
    parts = [phrase(c) for c in conds]
    return ("IF " + " AND ".join(parts) + " " if parts else "") + f"THEN choose {action}."


class Inducer:
    """Builds and keeps the induced rules of a bootstrap, from its decision history."""

    def __init__(self, memory: ProceduralMemory, families: list[str],
                 state_path: str | Path | None = None):
        self.memory = memory
        self.families = families
        self.state_path = Path(state_path) if state_path is not None else None
        self.rules: dict[str, InducedRule] = {}
        self.vocab: dict[str, set[str]] = {}
        self.world = WorldKnowledge()
        self._sits: dict[str, Situation] = {}
        self._feats: dict[tuple, dict[str, Feature] | None] = {}
        if self.state_path is not None and self.state_path.exists():
            data = json.loads(self.state_path.read_text(encoding="utf-8"))
            self.rules = {d["name"]: InducedRule.from_dict(d) for d in data["rules"]
                          if d["name"] in memory.productions}
            self.vocab = {f: set(v) for f, v in data.get("vocab", {}).items()}

    def save(self) -> None:
        if self.state_path is not None:
            write_json(self.state_path, {
                "rules": [r.to_dict() for r in self.rules.values()],
                "vocab": {f: sorted(v) for f, v in self.vocab.items()}})

    # ---------------------------------------------------------------- helpers
    def _sit(self, d: DecisionRecord) -> Situation:
        s = self._sits.get(d.key)
        if s is None:
            s = self._sits[d.key] = d.situation(self.world)
        return s

    def _slots(self, d: DecisionRecord) -> dict[str, str]:
        return task_match(d.task, family_regex(d.family)) or {}

    def _shape(self, d: DecisionRecord) -> Shape:
        return action_shape(d.action, self._sit(d), set(self.families)
                            | set(self.memory.families()))

    def _anchors(self, rule: InducedRule, d: DecisionRecord) -> dict[str, str] | None:
        """Variable -> id for the rule's things in decision d (None: it has none)."""
        sit = self._sit(d)
        ids = {k.lower(): k for k in [*sit.env.receptacles, *sit.env.objects]}
        out = {}
        for slot, value in self._slots(d).items():
            if value.lower() in ids:
                out[slot] = ids[value.lower()]
        shape = self._shape(d)
        if shape.key != rule.key:
            return None
        for t, v in zip(rule.terms, shape.values, strict=True):
            if t.kind == "var":
                out[t.value] = v
            elif t.kind == "tvar":
                n = normalize_type(v)
                near = sorted((x for x in [*sit.env.receptacles, *sit.env.objects]
                               if normalize_type(sit.env.type_of(x) or "") == n),
                              key=lambda x: (round(sit.env.distance_to(x), 3), x))
                if not near:
                    return None
                out[t.value] = near[0]
        return out

    def _features(self, rule: InducedRule, d: DecisionRecord) -> dict[str, Feature] | None:
        """The candidate conditions that hold in decision d with the rule's things bound
        as chosen there (None: the rule's action cannot be bound in d)."""
        vocab = tuple(sorted(self.vocab.get(rule.family, ())))
        ck = (d.key, rule.key, tuple(rule.terms), vocab)
        if ck in self._feats:
            return self._feats[ck]
        anchors = self._anchors(rule, d)
        out: dict[str, Feature] | None = None
        if anchors is not None:
            sit = self._sit(d)
            slots = self._slots(d)
            words = {s: v for s, v in slots.items() if s not in anchors}
            theta = {**slots, **anchors}
            env = sit.env
            if env.gripper and env.gripper in env.objects:
                theta["held"] = env.gripper
            if env.location:
                theta["here"] = env.location
            for v, ident in anchors.items():
                o = env.objects.get(ident)
                if o is not None and o.location and o.location != GRIPPER:
                    theta[f"{v}_in"] = o.location
            out = {}
            for f in candidate_features(anchors, sit, words, vocab):
                if self._holds(rule.family, f, sit, theta):
                    out[f.key] = f
        self._feats[ck] = out
        return out

    _probes: dict[tuple[str, str], RuleProduction | None] = {}

    def _holds(self, family: str, f: Feature, sit: Situation, theta: dict[str, str]) -> bool:
        pk = (family, f.key)
        probe = Inducer._probes.get(pk, 0)
        if probe == 0:
            try:
                probe = self._compile(family, list(f.conds), DONE, "probe")
            except RuleError:
                probe = None
            Inducer._probes[pk] = probe
        if probe is None:
            return False
        return next(probe._solve(sit, 0, dict(theta), [0]), None) is not None

    def _compile(self, family: str, conds: list[str], action: str, name: str
                 ) -> RuleProduction:
        text = (f'RULE {name}\nFAMILY "{family}"\n'
                + "".join(("IF " if i == 0 else "AND ") + c + "\n"
                          for i, c in enumerate(conds))
                + f"THEN {action}\n")
        return compile_rules(text, source="induce")[0]

    def _lgg(self, rule: InducedRule, history: dict[str, DecisionRecord]
             ) -> list[Feature] | None:
        common: dict[str, Feature] | None = None
        for k in rule.support:
            fs = self._features(rule, history[k])
            if fs is None:
                return None
            common = dict(fs) if common is None else {
                key: f for key, f in common.items() if key in fs}
        assert common is not None
        return sorted(common.values(), key=lambda f: f.rank)

    def _binders(self, rule: InducedRule, history: dict[str, DecisionRecord]
                 ) -> list[str] | None:
        out = []
        for t in rule.terms:
            if t.kind not in ("var", "tvar"):
                continue
            kinds = set()
            for k in rule.support:
                d = history[k]
                a = self._anchors(rule, d)
                if a is None:
                    return None
                kinds.add(_kind(self._sit(d), a[t.value]))
            if len(kinds) != 1:
                return None
            out.append(("receptacle" if kinds == {"R"} else "object") + f"(<{t.value}>)")
        return out

    def compose(self, rule: InducedRule, feats: list[Feature], binders: list[str]
                ) -> RuleProduction | None:
        conds: list[str] = list(binders)
        for n, f in enumerate(feats, 1):
            for c in _rename(f.conds, n):
                if c not in conds:
                    conds.append(c)
        conds.sort(key=lambda c: c.startswith("NOT "))
        action = render_action(rule.key, rule.terms)
        text = english(conds, action).replace('"', "'")
        try:
            p = self._compile(rule.family, conds, action, rule.name)
        except RuleError:
            return None
        return RuleProduction(Rule(p.rule.name, p.rule.family, text, p.rule.conditions,
                                   p.rule.action), "induce")

    def consistent(self, p: RuleProduction, d: DecisionRecord, own: bool) -> bool:
        """Whether rule p agrees with decision d: in its own decisions it fires with the
        option chosen (or the same on another thing of that type that it would also
        take); elsewhere it does not fire, or fires with the option chosen there."""
        sit = self._sit(d)
        ok, _ = p.precondition(sit)
        if not ok:
            return not own
        got = p.apply()
        if not own and got in d.blacklisted:
            return True
        if d.accepts(got):
            return True
        return any(same_up_to_type(got, a, sit) and p.can_give(sit, a)
                   for a in [d.action, *d.acceptable])

    def _wrong(self, p: RuleProduction, rule: InducedRule,
               decisions: list[DecisionRecord]) -> list[DecisionRecord]:
        own = set(rule.support)
        return [d for d in decisions if not (d.failed and d.key not in own)
                and not self.consistent(p, d, d.key in own)]

    def fit(self, rule: InducedRule, start: list[str], history: dict[str, DecisionRecord],
            decisions: list[DecisionRecord]) -> tuple[list[str], RuleProduction] | None:
        """The fewest candidate conditions (beyond `start`) with which the rule agrees
        with every decision; None when no choice of them does."""
        cands = self._lgg(rule, history)
        binders = self._binders(rule, history)
        if cands is None or binders is None:
            return None
        by_key = {f.key: f for f in cands}
        chosen = [by_key[k] for k in start if k in by_key]
        for _ in range(MAX_CONDITIONS + 1):
            p = self.compose(rule, chosen, binders)
            if p is None:
                return None
            wrong = self._wrong(p, rule, decisions)
            if not wrong and (chosen or binders):
                return self._prune(rule, chosen, binders, decisions, p)
            pool = wrong or [history[k] for k in rule.support]
            best, best_score = None, -1
            for f in cands:
                if f in chosen:
                    continue
                q = self.compose(rule, [*chosen, f], binders)
                if q is None:
                    continue
                own = set(rule.support)
                score = sum(self.consistent(q, d, d.key in own) for d in pool)
                if score > best_score:
                    best, best_score = f, score
            if best is None or (wrong and best_score == 0) or len(chosen) >= MAX_CONDITIONS:
                return None
            chosen.append(best)
        return None

    def _prune(self, rule: InducedRule, chosen: list[Feature], binders: list[str],
               decisions: list[DecisionRecord], p: RuleProduction
               ) -> tuple[list[str], RuleProduction]:
        """Drop every condition the rule still agrees with all decisions without (the
        earliest chosen first: those were picked when little was known)."""
        for f in list(chosen):
            if len(chosen) == 1 and not binders:
                break
            rest = [g for g in chosen if g is not f]
            q = self.compose(rule, rest, binders)
            if q is not None and not self._wrong(q, rule, decisions):
                chosen, p = rest, q
        return [f.key for f in chosen], p

    # --------------------------------------------------------------- learning
    def learn(self, d: DecisionRecord, history: list[DecisionRecord],
              provenance: dict[str, Any] | None = None) -> list[Event]:
        """Take decision d (already in `history`) into the family's rules."""
        fam = d.family
        sit = self._sit(d)
        shape = self._shape(d)
        slots = self._slots(d)
        voc = self.vocab.setdefault(fam, set())
        for v in shape.values:
            if not _is_entity(sit, v) and v not in slots.values():
                voc.add(_canon(v, sit))
            elif _is_entity(sit, v):
                voc.add(sit.env.type_of(v) or "")
        voc.discard("")
        decisions = [r for r in history if r.family == fam]
        by_key = {r.key: r for r in decisions}
        events: list[Event] = []
        placed = None
        for r in [r for r in self.rules.values() if r.family == fam and r.key == shape.key]:
            terms = anti_unify(r.terms, shape, sit, slots)
            if terms is None:
                continue
            cand = InducedRule(r.name, fam, r.key, terms, [*r.support, d.key], [])
            got = self.fit(cand, r.features, by_key, decisions)
            if got is not None:
                cand.features = got[0]
                self._put(cand, got[1], provenance)
                events.append(Event("generalised", r.name, fam,
                                    f"{len(cand.support)} decisions", got[1].source_text()))
                placed = r.name
                break
        if placed is None:
            base = re.sub(r"[^a-z0-9]+", "_", (fam.split()[0] + "_" + render_action(
                shape.key, initial_terms(shape, sit, slots)).split(": ", 1)[-1]).lower())
            name = self.memory.unique_name(base.strip("_")[:40])
            rule = InducedRule(name, fam, shape.key, initial_terms(shape, sit, slots),
                               [d.key])
            got = self.fit(rule, [], by_key, decisions)
            if got is None:
                events.append(Event("rejected", name, fam,
                                    f"no conjunction of the facts of {d.action!r} agrees "
                                    "with the family's decisions"))
            else:
                rule.features = got[0]
                self._put(rule, got[1], provenance)
                events.append(Event("learned", name, fam, "", got[1].source_text()))
                placed = name
        for r in [r for r in self.rules.values() if r.family == fam and r.name != placed]:
            p = self.memory.productions.get(r.name)
            if not isinstance(p, RuleProduction) or self.consistent(p, d, d.key in r.support):
                continue
            got = self.fit(r, r.features, by_key, decisions)
            if got is not None:
                r.features = got[0]
                self._put(r, got[1], None)
                events.append(Event("specialised", r.name, fam,
                                    f"counter-example: chose {d.action!r}",
                                    got[1].source_text()))
            else:
                self.memory.remove(r.name)
                del self.rules[r.name]
                events.append(Event("removed", r.name, fam,
                                    f"counter-example: chose {d.action!r} in {d.task!r}"))
        self.save()
        return events

    def _put(self, rule: InducedRule, p: RuleProduction, provenance: dict | None) -> None:
        old = self.memory.productions.get(rule.name)
        if old is not None:
            p.utility, p.count = old.utility, old.count
            prov = dict(old.provenance)
            self.memory.remove(rule.name)
        else:
            prov = {"source": "induce", **(provenance or {})}
        prov["decisions"] = len(rule.support)
        p.provenance = prov
        self.memory.add(p)
        self.memory.save_rule(p)
        self.rules[rule.name] = rule


def check_history(p: RuleProduction, history: list[DecisionRecord], own: DecisionRecord,
                  world: WorldKnowledge | None = None) -> DecisionRecord | None:
    """For a rule written by any writer from decision `own`: the first recorded decision
    of its family where it would fire with another option than the one chosen there (a
    choice that did not fail), or None when it agrees with them all."""
    ind = Inducer(ProceduralMemory(), [])
    ind.world = world or WorldKnowledge()
    for d in history:
        if d.family != own.family or d.key == own.key or d.failed:
            continue
        if not ind.consistent(p, d, False):
            return d
    return None


__all__ = ["Event", "Inducer", "InducedRule", "Term", "action_shape", "anti_unify",
           "check_history", "english"]
