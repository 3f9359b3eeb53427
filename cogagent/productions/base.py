"""The production interface (paper, Listing 1): precondition(...) -> (bool, reason) binds
variables; apply() returns the action string."""

from __future__ import annotations

import re
from bisect import bisect_left, bisect_right
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from itertools import chain, groupby
from typing import Any

from ..knowledge.environment import EnvironmentKnowledge
from ..knowledge.world import WorldKnowledge
from ..sim.actions import MOTOR_PREFIX, ActionParseError, MotorAction, parse_action
from ..sim.catalog import normalize_type
from ..sim.types import GRIPPER

DONE = "special action: 'done'"
QUIT = "special action: 'quit'"
SUBTASK_PREFIX = "attend to subtask: "

UNTRIED_UTILITY = 1.0
"""Utility of a rule never rewarded. The authors' released code used U = 1: a new rule is
tried before older ones, which the Bellman backup then ranks."""


@dataclass
class Situation:
    """What a precondition may look at: the paper's current task, current location,
    previous tasks, spatial/object knowledge, and world knowledge."""

    task: str
    env: EnvironmentKnowledge
    world: WorldKnowledge
    previous_tasks: list[tuple[str, bool]] = field(default_factory=list)
    possible: frozenset[MotorAction] | None = None
    """The motor actions the environment allows now (parsed); None: not known, every
    binding counts. A rule binds the nearest things whose action is one of them."""
    legal: list[str] | None = None
    """Or the environment's legal actions as it words them, parsed into `possible` when a
    motor action is first asked about: many decisions ask about none, and a big kitchen
    has ~5,000 (parsing them into a set took ~1.5 ms a decision)."""
    refused: Callable[[str], bool] | None = None
    """The options other than motor actions that may not be chosen now (the engine's:
    a subtask blacklisted or achieved already); None: every one may."""

    def can_take(self, action: str) -> bool:
        """Whether `action` may be chosen now: a motor action inside `possible` (compared
        parsed, so `put X on Y` is the environment's `put X in Y`), any other option that
        `refused` does not refuse. A rule binds the nearest things it may take."""
        if not action.startswith(MOTOR_PREFIX):
            return self.refused is None or not self.refused(action)
        if self.possible is None and self.legal is not None:
            self.possible = frozenset(map(parse_action, self.legal))
        if self.possible is None:
            return True
        try:
            return parse_action(action) in self.possible
        except ActionParseError:
            return False

    @property
    def location(self) -> str | None:
        return self.env.location

    @cached_property
    def receptacles_by_distance(self) -> list[str]:
        return sorted(self.env.receptacles,
                      key=lambda r: (round(self.env.distance_to(r), 3), r))

    @cached_property
    def objects_by_distance(self) -> list[str]:
        """Nearest first, ties in id order (an object is as far as its place)."""
        return self._nearest_first(self.env.at_place())

    def objects_of_type(self, normal: str) -> list[str]:
        """The known objects whose type normalises to `normal`, as objects_by_distance
        orders them (kept for the step)."""
        cache = self.__dict__.setdefault("_objects_of_type", {})
        got = cache.get(normal)
        if got is None:
            groups: dict[str | None, list[str]] = {}
            for t, by_place in self.env.typed_at_place().items():
                if normalize_type(t) == normal:
                    for place, ids in by_place.items():
                        groups[place] = sorted(groups[place] + ids) if place in groups else ids
            got = cache[normal] = self._nearest_first(groups)
        return got

    def _nearest_first(self, by_place: dict[str | None, list[str]]) -> list[str]:
        """The objects of `by_place` (each place's in id order) ordered by their place's
        distance, then id: one distance per place, not a sort of every object. (No id is
        both a receptacle's and an object's: no adapter's observation gives one.)"""
        env = self.env
        far = {place: (float("inf") if place is None else 0.0 if place == GRIPPER
                       else round(env.distance_to(place), 3)) for place in by_place}
        out: list[str] = []
        for _, tied in groupby(sorted(by_place, key=lambda p: (far[p], p or "")),
                               key=far.__getitem__):
            places = list(tied)
            if len(places) == 1:
                out += by_place[places[0]]
            else:  # presorted runs: a merge
                out += sorted(chain.from_iterable(by_place[p] for p in places))
        return out

    @cached_property
    def things_by_distance(self) -> list[str]:
        """Receptacles, then objects, each nearest first."""
        return self.receptacles_by_distance + self.objects_by_distance


MAX_FAMILY_SLOTS = 8
"""The most <slots> a task family may name: a task names a few things (the shipped
families at most two), and each slot is one more thing a rule binds per step."""


_NEWLINE = re.compile("\n")


class FamilyMatch:
    """What a FamilyPattern matched, read as a `re.Match` of the family's regex is."""

    def __init__(self, text: str, values: dict[str, str]):
        self.string = text
        self._values = values

    def group(self, *names: str | int) -> Any:
        got = tuple(self._one(n) for n in names or (0,))
        return got[0] if len(got) == 1 else got

    def _one(self, name: str | int) -> str:
        if name == 0:
            return self.string
        return self.groups()[name - 1] if isinstance(name, int) else self._values[name]

    def __getitem__(self, name: str | int) -> str:
        return self.group(name)

    def groups(self) -> tuple[str, ...]:
        return tuple(self._values.values())

    def groupdict(self) -> dict[str, str]:
        return dict(self._values)


class FamilyPattern:
    """A task family (`pick and place a/an <object> in/on a/an <receptacle>`) as a matcher
    of whole tasks, case-insensitive, binding each <slot> to the shortest text (of one
    line) that lets the rest match, leftmost slot first: what the regex
    `pick and place a/an (?P<object>.+?) in/on a/an (?P<receptacle>.+?)` finds, in time
    linear in the task's length. That regex backtracks through every way of cutting the
    task into slots: a family of 30 slots took 18 s on a task it did not fit."""

    def __init__(self, family: str):
        parts = re.split(r"(<[a-z_][a-z0-9_]*>)", family.strip())
        self.pattern = family
        self.slots = [p[1:-1] for p in parts[1::2]]
        if len(set(self.slots)) < len(self.slots):
            twice = next(s for s in self.slots if self.slots.count(s) > 1)
            raise ValueError(f"task family {family!r} names the slot <{twice}> twice")
        if len(self.slots) > MAX_FAMILY_SLOTS:
            raise ValueError(f"task family {family[:80]!r} names {len(self.slots)} slots; at "
                             f"most {MAX_FAMILY_SLOTS}")
        self._texts = parts[0::2]
        """The fixed text before, between and after the slots (len(slots) + 1 of them)."""
        self._finders = [re.compile(f"(?=({re.escape(t)}))", re.IGNORECASE)
                         for t in self._texts]
        self._whole = re.compile(re.escape(self._texts[0]), re.IGNORECASE)

    def fullmatch(self, task: str) -> FamilyMatch | None:
        if not self.slots:
            return FamilyMatch(task, {}) if self._whole.fullmatch(task) else None
        first, last = self._texts[0], self._texts[-1]
        if not self._whole.match(task) or len(task) < len(first) + len(last):
            return None
        n = len(task)
        newlines = [m.start() for m in _NEWLINE.finditer(task)] if "\n" in task else []
        # ends[i]: the places where slot i may end, its following text matching there and
        # the rest of the family matching after it, in order (computed from the last slot)
        ends: list[list[int]] = [[] for _ in self.slots]
        for i in range(len(self.slots) - 1, -1, -1):
            text = self._texts[i + 1]
            if i == len(self.slots) - 1:
                at = n - len(text)
                found = [at] if at >= 0 and self._finders[i + 1].match(task, at) else []
            else:
                found = [m.start() for m in self._finders[i + 1].finditer(task)
                         if self._starts(ends[i + 1], newlines, m.start() + len(text)) is not None]
            ends[i] = found
        pos, values = len(first), {}
        for i, slot in enumerate(self.slots):
            end = self._starts(ends[i], newlines, pos)
            if end is None:
                return None
            values[slot] = task[pos:end]
            pos = end + len(self._texts[i + 1])
        return FamilyMatch(task, values)

    @staticmethod
    def _starts(ends: list[int], newlines: list[int], start: int) -> int | None:
        """Where a slot starting at `start` ends first: the first of `ends` after it, with
        no line break between (`.` does not match one); None where there is none."""
        k = bisect_right(ends, start)
        if k == len(ends):
            return None
        j = bisect_left(newlines, start)
        return ends[k] if j == len(newlines) or newlines[j] >= ends[k] else None


@lru_cache(maxsize=4096)
def family_regex(family: str) -> FamilyPattern:
    """`find a/an <object>` -> a case-insensitive matcher binding `object`. A ValueError
    for a family naming one slot twice (`put <o> on <o>`: a slot binds one thing) or more
    than MAX_FAMILY_SLOTS."""
    return FamilyPattern(family)


def task_match(task: str, pattern: FamilyPattern) -> dict[str, str] | None:
    """What each <slot> of the family compiled as `pattern` is in `task`; None when the
    task is not of the family."""
    m = pattern.fullmatch(task.strip())
    return None if m is None else {k: v.strip() for k, v in m.groupdict().items()}


def task_variables(task: str, family: str) -> dict[str, str]:
    """What each of the family's <slots> is in `task` ({} when it is not of the family)."""
    return task_match(task, family_regex(family)) or {}


class Production:
    """Base class of every rule. Rules written by people may subclass it in Python;
    rules written by an LLM are RuleProductions compiled from the rule language."""

    name: str = ""
    family: str = ""
    description: str = ""

    def __init__(self) -> None:
        self.utility: float = UNTRIED_UTILITY
        self.count: int = 0
        self.provenance: dict[str, Any] = {"source": "python"}
        self.bindings: dict[str, str] = {}

    @cached_property
    def family_re(self) -> FamilyPattern:
        return family_regex(self.family)

    def match_task(self, task: str) -> dict[str, str] | None:
        return task_match(task, self.family_re)

    def precondition(self, situation: Situation) -> tuple[bool, str]:
        raise NotImplementedError

    def holds(self, situation: Situation) -> bool:
        """precondition(situation)[0], binding alike, for callers that do not read the
        reason (finding it may cost a rule-language rule a second search)."""
        return self.precondition(situation)[0]

    def apply(self) -> str:
        raise NotImplementedError

    def source_text(self) -> str:
        """The rule as a person reads it (the rule language, or the Python class)."""
        return self.description

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name} U={self.utility:.3f} N={self.count}>"
