"""The task families the agent is taught and scored on, in one table.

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
from dataclasses import dataclass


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


__all__ = ["FAMILY", "TASK_FAMILIES", "Slot", "TaskFamily", "family_of", "register_family",
           "slot_kind", "slot_of", "task_family"]
