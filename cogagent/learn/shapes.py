"""Options as the shapes of rule actions: the things cut out of an option (ids of a
motor action, the slot values of a subtask), written back as rule terms, and two
decisions' terms anti-unified (Plotkin's least general generalisation of the action)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from ..productions.base import (
    DONE,
    MOTOR_PREFIX,
    QUIT,
    SUBTASK_PREFIX,
    Situation,
)
from ..productions.rule_lang import VAR_RE
from ..sim.actions import same_motor_action
from ..sim.catalog import normalize_type
from ..sim.families import family_regex, task_match
from ..sim.types import GRIPPER

HOLE = "\x00"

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


def is_thing(sit: Situation, v: str) -> bool:
    return sit.env.type_of(v) is not None and v != GRIPPER


def nearest_of_type(sit: Situation, word: str, objects_only: bool = False) -> str | None:
    """The nearest known thing (or object) whose type the word names; None: none is
    known."""
    n = normalize_type(word)
    things = sit.objects_by_distance if objects_only else sorted(
        [*sit.env.receptacles, *sit.env.objects],
        key=lambda x: (round(sit.env.distance_to(x), 3), x))
    return next((x for x in things if normalize_type(sit.env.type_of(x) or "") == n), None)


def object_of_type(sit: Situation, word: str) -> str | None:
    return nearest_of_type(sit, word, objects_only=True)


def initial_terms(shape: Shape, sit: Situation, slots: dict[str, str]) -> list[Term]:
    """The action terms of a rule made from one decision. A subtask's type word that
    names a known object's type becomes that object, by id: `pick and place a/an <a1>`
    puts away this cup, not whichever cup is nearest (twins)."""
    terms = []
    for i, v in enumerate(shape.values, 1):
        slot = next((s for s, sv in slots.items() if sv.lower() == v.lower()), None)
        if slot is not None:
            terms.append(Term("slot", slot))
        elif is_thing(sit, v) or object_of_type(sit, v):
            terms.append(Term("var", f"a{i}"))
        else:
            terms.append(Term("const", v))
    return terms


def refines(got: str, want: str, sit: Situation) -> bool:
    """Whether option `got` is `want` with a type word replaced by a thing of that type
    (`pick and place a/an Cup_1 ...` for `pick and place a/an cup ...`)."""
    a, b = got.split(), want.split()
    return len(a) == len(b) and all(
        x.lower() == y.lower() or (is_thing(sit, x) and not is_thing(sit, y) and
                                   normalize_type(sit.env.type_of(x) or "")
                                   == normalize_type(y))
        for x, y in zip(a, b, strict=True))


def anti_unify(terms: list[Term], shape: Shape, sit: Situation,
               slots: dict[str, str]) -> list[Term] | None:
    """The least general terms covering both the rule's and this decision's option;
    None when no rule action can (an id where a type word was, another slot)."""
    out = []
    for i, (t, v) in enumerate(zip(terms, shape.values, strict=True), 1):
        entity = is_thing(sit, v)
        if t.kind == "slot":
            if slots.get(t.value, "").lower() != v.lower():
                return None
            out.append(t)
        elif t.kind == "var":
            if not entity and object_of_type(sit, v) is None:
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


def same_action(a: str, b: str) -> bool:
    """One option: equal, or the same motor action however worded (`put X in Y` is the
    environment's `put X on Y`; a `put ... in` rule that fires where `put ... on` was
    chosen agrees with it, and kept `sliceable(<a1>)` when that counted as a
    counter-example)."""
    if a == b:
        return True
    return (a.startswith(MOTOR_PREFIX) and b.startswith(MOTOR_PREFIX)
            and same_motor_action(a, b))
