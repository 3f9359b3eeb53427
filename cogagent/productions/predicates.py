"""The fixed predicate library of the rule language.

Predicates state facts about the agent's knowledge — the same interface the paper hands
the LLM (object types and attributes, where things are, what is explored, open or empty,
what the gripper holds, distances, previous tasks, world-knowledge statements). None of
them encodes a strategy: how to solve a task is the model's to say, in rules.

Argument kinds: R a known receptacle, O a known object, E either, T a type name or any
value, S a statement or task text (variables inside are filled in), B true/false.
An unbound variable in an R/O/E position is bound by trying known entities nearest
first; `is_a` can bind its type argument; every other argument must already be bound.
A predicate is false of anything but a known receptacle in an R position (`at` aside):
matching reads only the receptacles for it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..sim.catalog import normalize_type
from ..sim.types import GRIPPER, VISIBILITY_M
from .base import Situation

Test = Callable[[Situation, tuple[str, ...]], bool]


@dataclass(frozen=True)
class Predicate:
    name: str
    kinds: tuple[str, ...]
    test: Test
    doc: str
    holds_of: Callable[[Situation], set[str]] | None = None
    """For a one-argument predicate: every known thing it holds of, where that is read
    from the knowledge rather than tested thing by thing (~5,000 known in a big kitchen)."""

    @property
    def signature(self) -> str:
        names = {"R": "<receptacle>", "O": "<object>", "E": "<thing>", "T": "<type>",
                 "S": '"statement"', "B": "true|false"}
        return f"{self.name}({', '.join(names[k] for k in self.kinds)})"


def _rec(s: Situation, x: str):
    return s.env.receptacles.get(x)


def _obj(s: Situation, x: str):
    return s.env.objects.get(x)


def _is_a(s: Situation, a: tuple[str, ...]) -> bool:
    """Of the type, or the very thing: a subtask may name one thing by its id (put away
    this cup, not any cup), so that twins are not confused."""
    if a[0] == a[1]:
        return True
    t = s.env.type_of(a[0])
    return t is not None and normalize_type(t) == normalize_type(a[1])


def _visible(s: Situation, a: tuple[str, ...]) -> bool:
    o = _obj(s, a[0])
    if o is not None:
        return o.visible
    return a[0] in s.env.receptacles and s.env.distance_to(a[0]) <= VISIBILITY_M


def _location_known(s: Situation, a: tuple[str, ...]) -> bool:
    o = _obj(s, a[0])
    return bool(o and o.location)


def _in_gripper_or_view(s: Situation, a: tuple[str, ...]) -> bool:
    """Tested on every known thing when a rule keeps what is out of view (one lookup)."""
    o = _obj(s, a[0])
    return bool(o and (o.visible or o.location == GRIPPER))


def _all_in_gripper_or_view(s: Situation) -> set[str]:
    return s.env.visible_objects() | set(s.env.at_place().get(GRIPPER, ()))


def _is_open(s: Situation, a: tuple[str, ...]) -> bool:
    r = _rec(s, a[0])
    if r is not None:
        return bool(r.is_open) or not r.openable
    o = _obj(s, a[0])
    return o is not None and o.openable and o.is_open


def _openable(s: Situation, a: tuple[str, ...]) -> bool:
    r = _rec(s, a[0])
    o = _obj(s, a[0])
    return bool(r and r.openable) or bool(o and o.openable)


def _is_empty(s: Situation, a: tuple[str, ...]) -> bool:
    r = _rec(s, a[0])
    if r is not None:
        return r.explored > 0 and not r.contents
    o = _obj(s, a[0])
    return o is not None and o.receptacle and o.visible and not any(
        x.location == a[0] for x in s.env.objects.values())


def _explored(level: int) -> Test:
    def test(s: Situation, a: tuple[str, ...]) -> bool:
        r = _rec(s, a[0])
        return r is not None and r.explored >= level
    return test


def _attr(name: str) -> Test:
    def test(s: Situation, a: tuple[str, ...]) -> bool:
        o = _obj(s, a[0])
        return o is not None and bool(getattr(o, name))
    return test


def _located_in(s: Situation, a: tuple[str, ...]) -> bool:
    o = _obj(s, a[0])
    return o is not None and o.location == a[1]


def _previous_task(s: Situation, a: tuple[str, ...]) -> bool:
    want = a[1] == "true"
    key = normalize_type(a[0])
    return any(normalize_type(t) == key and r == want for t, r in s.previous_tasks)


def _fact(s: Situation, a: tuple[str, ...]) -> bool:
    answer = s.world.ask(a[0])
    if answer is None:
        raise UnknownStatement(a[0])
    return answer


class UnknownStatement(Exception):
    """A rule asked a world-knowledge statement that neither the knowledge nor the
    oracle can decide (the paper's 'got unknown statement')."""


PREDICATES: dict[str, Predicate] = {p.name: p for p in (
    Predicate("receptacle", ("R",), lambda s, a: a[0] in s.env.receptacles,
              "<receptacle> is a known large receptacle (cabinet, fridge, countertop, ...)"),
    Predicate("object", ("O",), lambda s, a: a[0] in s.env.objects,
              "<object> is an object the robot has seen"),
    Predicate("is_a", ("E", "T"), _is_a,
              "<thing> is of type <type> (case and spaces ignored: sinkbasin = SinkBasin)"),
    Predicate("at", ("R",), lambda s, a: s.env.location == a[0],
              "the robot is in front of <receptacle>"),
    Predicate("holding", ("O",), lambda s, a: s.env.gripper == a[0],
              "the robot's gripper holds <object>"),
    Predicate("gripper_empty", (), lambda s, a: s.env.gripper is None,
              "the robot's gripper is empty"),
    Predicate("located_in", ("O", "E"), _located_in,
              "<object> was last seen in/on <thing> (a receptacle or a container object)"),
    Predicate("location_known", ("O",), _location_known,
              "the robot knows where <object> is (including its own gripper)"),
    Predicate("in_gripper_or_view", ("O",), _in_gripper_or_view,
              "<object> is in the robot's field of view or gripper", _all_in_gripper_or_view),
    Predicate("visible", ("E",), _visible, "<thing> is in the robot's field of view now"),
    Predicate("near", ("E",), lambda s, a: s.env.distance_to(a[0]) <= VISIBILITY_M,
              "<thing> is within 1.6 meters of the robot"),
    Predicate("explored", ("R",), _explored(1),
              "the contents of <receptacle> have been seen"),
    Predicate("fully_explored", ("R",), _explored(2),
              "the contents of <receptacle> have been seen from in front of it"),
    Predicate("openable", ("E",), _openable, "<thing> can be opened and closed"),
    Predicate("is_open", ("E",), _is_open,
              "<thing> is open (a receptacle that cannot be closed counts as open)"),
    Predicate("is_empty", ("E",), _is_empty, "<thing> has been seen to hold nothing"),
    Predicate("pickupable", ("O",), _attr("pickupable"), "<object> can be picked up"),
    Predicate("sliceable", ("O",), _attr("sliceable"), "<object> can be sliced"),
    Predicate("sliced", ("O",), _attr("is_sliced"), "<object> has been sliced"),
    Predicate("toggleable", ("O",), _attr("toggleable"), "<object> can be turned on and off"),
    Predicate("toggled_on", ("O",), _attr("is_toggled"), "<object> is turned on"),
    Predicate("previous_task", ("S", "B"), _previous_task,
              'a previous task "task text" ended with success (true) or not (false)'),
    Predicate("fact", ("S",), _fact,
              'world knowledge: "statement" is true (asked once of the oracle if unknown; '
              "things in it are named by their type)"),
    Predicate("same", ("T", "T"), lambda s, a: normalize_type(a[0]) == normalize_type(a[1]),
              "the two values are the same (case and spaces ignored)"),
)}
"""The live predicate vocabulary; the rule grammar is generated from it."""

BINDS_TYPE = {("is_a", 1)}
"""(predicate, position) pairs whose T argument may be bound by the predicate."""
