"""The task families the agent is taught and scored on, in one table, and the one matcher
of tasks to families (`family_regex`, `family_match`: rules, the curriculum, the
prompts and the teacher ask it; `task_family` asks the table).

Goal checkers (`sim.goals`), the curriculum's fills (`learn.curriculum`), the options a
model is offered (`learn.selection`), the compact decision prompt (`learn.decide`) and
the evaluation protocol and its reports all read this table. A new family is one
TaskFamily entry, its goal checker named by `goal` (a function of `sim.goals.GOALS`):

    TaskFamily("locate", "locate a/an <object>", re.compile(r"locate (?:a/an|a|an) (.+)"),
               (Slot("object"),), goal="found", evaluated=False)

(in TASK_FAMILIES, or `register_family(...)` from outside the package).
"""

from __future__ import annotations

import re
from bisect import bisect_left, bisect_right
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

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


def family_match(task: str, families: Iterable[str]) -> tuple[str, FamilyMatch] | None:
    """The first of `families` (patterns) that `task` is an instance of, with what it
    matched; None where none fits. Every "which of these families" question asks this."""
    for family in families:
        m = family_regex(family).fullmatch(task)
        if m is not None:
            return family, m
    return None


def first_family(task: str, families: Iterable[str]) -> str | None:
    """The first of `families` that `task` is an instance of (None where none fits)."""
    found = family_match(task, families)
    return None if found is None else found[0]


@dataclass(frozen=True)
class Slot:
    """A family's <slot>: what fills it and how the curriculum names it."""

    name: str
    kind: str = "object"
    """"object" or "receptacle"."""
    by_id: bool = False
    """Filled with one thing's id (explore a/an Cabinet_1941c8ae), not a lower-case type."""
    want: str = "pickupable"
    """The catalog property an object slot's type must have (sliceable for slicing)."""


@dataclass(frozen=True)
class TaskFamily:
    name: str
    """Short name, as the evaluation's files and tables say it: find."""
    pattern: str
    """The family as rules and the curriculum write it: find a/an <object>."""
    regex: re.Pattern[str]
    """Matches an instance (lower case), one group per slot, in order."""
    slots: tuple[Slot, ...] = ()
    evaluated: bool = True
    """Part of the evaluation protocol (reported in this table's order)."""
    claimed: bool = True
    """The agent must end with `done` for the goal to count (clearing is counted per
    object however it ends)."""
    goal: str = ""
    """The goal checker that scores it: a key of `sim.goals.GOALS` (named, not imported,
    so that the checkers stay beside the simulator); "": learned but never scored."""
    tools: tuple[str, ...] = ()
    """Types its tasks need beside the things their slots name (a knife to slice, the
    countertops to clear): the compact decision prompt shows them with the task's own."""
    start_options: tuple[tuple[str, int], ...] = ()
    """Reset options the curriculum poses it with (clearing: things on the countertops)."""

    def fill(self, **values: str) -> str:
        """The task of this family with each <slot> named in `values` filled in:
        `FAMILY["find"].fill(object="apple")` is `find a/an apple`."""
        task = self.pattern
        for slot, value in values.items():
            task = task.replace(f"<{slot}>", value)
        return task


TASK_FAMILIES = (
    TaskFamily("find", "find a/an <object>", re.compile(r"find (?:a/an|a|an) (.+)"),
               (Slot("object"),), goal="found"),
    TaskFamily("slice", "slice a/an <object>", re.compile(r"slice (?:a/an|a|an) (.+)"),
               (Slot("object", want="sliceable"),), goal="sliced", tools=("knife",)),
    TaskFamily("place", "pick and place a/an <object> in/on a/an <receptacle>",
               re.compile(r"pick and place (?:a/an|a|an) (.+?) in/on (?:a/an|a|an) (.+)"),
               (Slot("object"), Slot("receptacle", "receptacle")), goal="placed"),
    TaskFamily("clear", "clear the countertops",
               re.compile(r"(?:clear the countertops?|put things on the countertops? away)"),
               claimed=False, goal="cleared", tools=("countertop",),
               start_options=(("countertop_objects", 5),)),
    TaskFamily("explore", "explore a/an <receptacle>",
               re.compile(r"explore (?:a/an |a |an )?(.+)"),
               (Slot("receptacle", "receptacle", by_id=True),), evaluated=False,
               goal="explored"),
)
FAMILY = {f.name: f for f in TASK_FAMILIES}


def register_family(family: TaskFamily) -> TaskFamily:
    """Add a family to the table (a family defined outside the package: a plug-in, a
    test). Everything that reads the table at call time sees it; the protocol's
    `FAMILIES` is read once, at import, so an evaluated family belongs in TASK_FAMILIES."""
    global TASK_FAMILIES
    if family.name in FAMILY:
        raise ValueError(f"there is a task family {family.name!r} already")
    TASK_FAMILIES = (*TASK_FAMILIES, family)
    FAMILY[family.name] = family
    return family


def task_family(task: str) -> TaskFamily | None:
    """The family a task (or a family pattern such as `slice a/an <object>`) is of."""
    t = task.strip().lower()
    return next((f for f in TASK_FAMILIES if f.regex.fullmatch(t)), None)


def family_of(task: str) -> str:
    """The short family name of a task instance (its first word where no family fits)."""
    f = task_family(task)
    if f is not None:
        return f.name
    t = task.strip().lower()
    return t.split()[0] if t else "?"


def slot_kind(slot: str) -> str:
    """What a <slot> of any family holds, by its name: receptacle-like names
    (<receptacle>, <recept2>, <location>) hold receptacles, the rest objects."""
    return "receptacle" if "recept" in slot or "location" in slot else "object"


def slot_of(family: str, slot: str) -> Slot:
    """How `slot` of `family` is filled: from the table, else by its name's kind."""
    f = task_family(family)
    found = next((s for s in f.slots if s.name == slot), None) if f else None
    return found or Slot(slot, slot_kind(slot))


__all__ = ["FAMILY", "MAX_FAMILY_SLOTS", "TASK_FAMILIES", "FamilyMatch", "FamilyPattern", "Slot",
           "TaskFamily", "family_match", "family_of", "family_regex", "first_family",
           "register_family", "slot_kind", "slot_of", "task_family", "task_match",
           "task_variables"]
