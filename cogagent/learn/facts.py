"""The candidate conditions of an induced rule: every fact of the predicate vocabulary
about a decision's things (the task's and the option's), what is held, where the robot
stands, where things lie, and whether a thing of a task's type is known, seen, sliced, in
both polarities, each with a preference rank; which of them a kind of rule keeps or never
takes (`kept`, `robot_centred`); and the English line of a rule."""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass

from ..productions.base import Situation
from ..productions.predicates import PREDICATES
from ..sim.catalog import normalize_type
from ..sim.families import slot_of
from ..sim.types import GRIPPER

UNARY_STATE = {"R": ("at", "explored", "fully_explored", "is_open", "is_empty", "visible"),
               "O": ("holding", "visible", "in_gripper_or_view", "location_known", "sliced",
                     "toggled_on", "is_open")}
UNARY_STATIC = {"R": ("openable",),
                "O": ("pickupable", "sliceable", "toggleable", "openable")}
EXIST_PROPS = (("at",), ("visible", "is_open"), ("in_gripper_or_view",), ("visible",),
               ("sliced",), ("holding",), ("location_known",))
"""What may hold of some thing of a type (`is_a(<q>, T) AND p(<q>)`, negated too). `at`
first: where the robot stands at a receptacle of the task's type it puts, not moves on
(with `visible` first the look-ahead's pick and place rules waited for no receptacle of
the target's type in view, and a closed fridge in view stopped them in TextWorld); then
an open one in reach, where the robot puts from where it stands (beside an open cabinet)
and a closed one in view is still to be explored."""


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


def thing_kind(sit: Situation, v: str) -> str:
    return "R" if v in sit.env.receptacles else "O"


def canon_type(word: str, sit: Situation) -> str:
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
                       vocab: Iterable[str], tools: Iterable[str] = (),
                       contents: bool = False) -> list[Feature]:
    """Every candidate condition about a decision's things, both polarities (the caller
    keeps those true in the state). `anchors`: variable -> id of the task's and the
    option's things; `words`: slots whose value is a type word (`<object>` = apple);
    `tools`: the types the family needs beside its slots' (clearing's countertops,
    slicing's knife), ranked as a slot's type is, not as any type of the kitchen's;
    `contents`: also whether a receptacle of the decision holds a thing of a slot's type
    (go back to where the apple lies)."""
    c = _Candidates(words, {normalize_type(t) for t in tools},
                    sorted({t for t in vocab if _ok_const(t)}))
    for v, ident in anchors.items():
        c.thing(v, ident, sit, anchors, contents)
    c.add(3, "gripper_empty()")
    c.add(3, "NOT gripper_empty()")
    c.robot(sit)
    c.kinds()
    return c.fs


class _Candidates:
    """candidate_features' list, in its order (ties in rank go to the earlier)."""

    def __init__(self, words: dict[str, str], needed: set[str], types: list[str]):
        self.words, self.needed, self.types = words, needed, types
        self.fs: list[Feature] = []

    def add(self, rank: int, *conds: str) -> None:
        self.fs.append(Feature(tuple(conds), rank))

    def rank_of(self, t: str, other: int) -> int:
        return 1 if normalize_type(t) in self.needed else other

    def thing(self, v: str, ident: str, sit: Situation, anchors: dict[str, str],
              contents: bool) -> None:
        """Facts of one of the decision's own things: its state, what it is, where."""
        env, add, k = sit.env, self.add, thing_kind(sit, ident)
        for p in UNARY_STATE[k]:
            add(0, f"{p}(<{v}>)")
            add(0, f"NOT {p}(<{v}>)")
        for p in UNARY_STATIC[k]:
            add(4, f"{p}(<{v}>)")
            add(4, f"NOT {p}(<{v}>)")
        for s in self.words:
            add(1, f"is_a(<{v}>, <{s}>)")
            add(1, f"NOT is_a(<{v}>, <{s}>)")
            if contents and k == "R":
                add(2, f"is_a(<q>, <{s}>)", f"located_in(<q>, <{v}>)")
                add(2, f"NOT (is_a(<q>, <{s}>) AND located_in(<q>, <{v}>))")
        t = env.type_of(ident)
        if t and _ok_const(t):
            add(self.rank_of(t, 6), f"is_a(<{v}>, {t})")
        if k == "O":
            loc = env.objects[ident].location
            if loc and loc != GRIPPER and env.type_of(loc):
                self.lies(v, env.type_of(loc))
            for v2 in anchors:
                if v2 != v:
                    add(2, f"located_in(<{v}>, <{v2}>)")
                    add(2, f"NOT located_in(<{v}>, <{v2}>)")

    def lies(self, v: str, place_type: str | None) -> None:
        """Where object <v> lies: the place's kind, whether the robot is there, its type."""
        add, where = self.add, f"located_in(<{v}>, <{v}_in>)"
        add(2, where)
        add(2, where, f"receptacle(<{v}_in>)")
        add(2, where, f"NOT receptacle(<{v}_in>)")
        add(2, where, f"at(<{v}_in>)")
        add(2, where, f"NOT at(<{v}_in>)")
        for s in self.words:
            add(2, where, f"is_a(<{v}_in>, <{s}>)")
            add(2, where, f"NOT is_a(<{v}_in>, <{s}>)")
        if place_type and _ok_const(place_type):
            add(self.rank_of(place_type, 6), where, f"is_a(<{v}_in>, {place_type})")
            add(self.rank_of(place_type, 6), where, f"NOT is_a(<{v}_in>, {place_type})")

    def typed(self, binder: str, v: str) -> None:
        """Of which type the thing `binder` finds is, or is not (the held thing, the
        place the robot is at)."""
        for s in self.words:
            self.add(3, binder, f"is_a(<{v}>, <{s}>)")
            self.add(3, binder, f"NOT is_a(<{v}>, <{s}>)")
        for t in self.types:
            self.add(self.rank_of(t, 5), binder, f"is_a(<{v}>, {t})")
            self.add(self.rank_of(t, 5), binder, f"NOT is_a(<{v}>, {t})")

    def robot(self, sit: Situation) -> None:
        """What the robot holds and the place it stands at."""
        env = sit.env
        if env.gripper and env.gripper in env.objects:
            self.typed("holding(<held>)", "held")
        if env.location and env.location in env.receptacles:
            here = "at(<here>)"
            for p in ("is_open", "openable", "explored", "fully_explored"):
                self.add(3, here, f"{p}(<here>)")
                self.add(3, here, f"NOT {p}(<here>)")
            self.typed(here, "here")

    def kinds(self) -> None:
        """Whether some thing of a slot's or a known type is so (EXIST_PROPS), lies in a
        thing of another, is left to explore."""
        add = self.add
        kinds = [(f"<{s}>", 1) for s in self.words] + [(t, self.rank_of(t, 5))
                                                      for t in self.types]
        for x, rank in kinds:
            add(rank, f"NOT is_a(<q>, {x})")
            add(rank, f"is_a(<q>, {x})")
            for props in EXIST_PROPS:
                holds = [f"{p}(<q>)" for p in props]
                add(rank, f"is_a(<q>, {x})", *holds)
                if len(props) == 1:
                    add(rank, f"is_a(<q>, {x})", f"NOT {props[0]}(<q>)")
                add(rank, f"NOT (is_a(<q>, {x}) AND {' AND '.join(holds)})")
            for y, _r in kinds:
                if y != x:
                    add(rank, f"is_a(<q>, {x})", "located_in(<q>, <u>)", f"is_a(<u>, {y})")
                    add(rank, f"NOT (is_a(<q>, {x}) AND located_in(<q>, <u>) AND "
                        f"is_a(<u>, {y}))")
        # what is left to explore: before facts about other things' places
        add(4, "NOT (receptacle(<q>) AND NOT explored(<q>))")
        add(4, "receptacle(<q>)", "NOT explored(<q>)")
        for t in self.types:
            add(4, f"NOT (receptacle(<q>) AND is_a(<q>, {t}) AND NOT explored(<q>))")
        for t in self.types:
            add(5, f"NOT (located_in(<q>, <u>) AND is_a(<u>, {t}) AND pickupable(<q>))")
            add(5, "located_in(<q>, <u>)", f"is_a(<u>, {t})", "pickupable(<q>)")


def predicate_words(call: str, names: dict[str, str] | None = None) -> str | None:
    """One predicate call (`located_in(<o>, <r>)`) in its doc's words, each argument
    named as `names` says (else as written); None where it is no known predicate."""
    m = re.fullmatch(r"([a-z_]+)\((.*)\)", call)
    if not m or m.group(1) not in PREDICATES:
        return None
    doc = re.sub(r"\s*\(.*?\)", "", PREDICATES[m.group(1)].doc)
    for a in [x.strip() for x in m.group(2).split(",")] if m.group(2) else []:
        doc = re.sub(r"<(receptacle|object|thing|type)>", (names or {}).get(a, a), doc,
                     count=1)
    return doc


def english(conds: list[str], action: str) -> str:
    """A readable line from the conditions (what the rule checks, in the predicates'
    own words)."""
    def phrase(c: str) -> str:
        neg = c.startswith("NOT ")
        body = c[4:] if neg else c
        if body.startswith("("):
            inner = [phrase(x) for x in body[1:-1].split(" AND ")]
            return "there is no case where " + " and ".join(inner)
        words = predicate_words(body)
        return c if words is None else ("not: " if neg else "") + words
    parts = [phrase(c) for c in conds]
    return ("IF " + " AND ".join(parts) + " " if parts else "") + f"THEN choose {action}."


SEEN = ("visible", "in_gripper_or_view", "holding", "near")
KEPT_OF = {"object": ("holding(<q>)", "in_gripper_or_view(<q>)", "location_known(<q>)",
                      "sliced(<q>)"),
           "receptacle": ("at(<q>)", "visible(<q>) AND is_open(<q>)")}
"""Beside the state of a decision's own things (rank 0), what Inducer.specific keeps of a
decision: whether the gripper is empty, and for each type the task names whether a thing
of it is known and, for an object, held, in view, known where, sliced; for a receptacle,
stood at, open in view (the task's progress as the robot knows it)."""


def kept(f: Feature, family: str) -> bool:
    """A condition Inducer.specific keeps until a decision of the rule's shape differs."""
    if f.rank == 0 or f.key in ("gripper_empty()", "NOT gripper_empty()"):
        return True
    for slot in re.findall(r"<([a-z_][a-z0-9_]*)>", family):
        of = f"is_a(<q>, <{slot}>)"
        forms = {of, f"NOT {of}"}
        for prop in KEPT_OF.get(slot_of(family, slot).kind, ()):
            forms |= {f"{of} AND {prop}", f"NOT ({of} AND {prop})"}
        if f.key in forms:
            return True
    return False


def robot_centred(f: Feature) -> bool:
    """A condition about the robot's place, gripper or view of things other than the
    task's: never part of an ending rule (see Inducer.fit)."""
    text = f.key
    if "<here>" in text or "<held>" in text or "gripper_empty" in text:
        return True
    # whether some thing of another type is known, seen or held: what the robot has
    # come across so far, not the state of the task
    return f.rank >= 5 and (any(f"{p}(" in text for p in SEEN)
                            or re.match(r"(NOT \(?)?is_a\(<q>", text) is not None)
