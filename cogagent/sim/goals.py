"""Goal checkers for the evaluation tasks. They read ground truth (WorldState) and are
used only to score an episode; the agent never sees them (paper, Experiments).

Each task family names its checker (`TaskFamily.goal`, a key of GOALS): a checker is
given the things the task's slots name, in the family's slot order, and the world at
the episode's start and end."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .catalog import KNIFE_TYPES, OBJECT_TYPES, RECEPTACLE_TYPES, normalize_type
from .families import task_family
from .types import GRIPPER
from .world_state import WorldState


@dataclass(frozen=True)
class GoalResult:
    success: bool
    achieved: int = 0
    """Units achieved (objects relocated for clearing; 1 or 0 otherwise)."""
    total: int = 1
    judged: bool = True
    """False where the world state cannot tell (exploring): then success means nothing."""


def _is(state: WorldState, ident: str, name: str) -> bool:
    """Of the type `name`, or the very thing a task names by its id."""
    return normalize_type(name) in (normalize_type(state.type_of(ident)),
                                    normalize_type(ident))


def _movable(state: WorldState, oid: str) -> bool:
    """Only what the robot could carry away counts for clearing (not a faucet, nor
    AI2THOR's toaster standing on a counter); unknown AI2THOR types count as movable."""
    otype = state.objects[oid][0]
    if otype in RECEPTACLE_TYPES:
        return False
    props = OBJECT_TYPES.get(otype)
    return props is None or props.pickupable


Things = tuple[str, ...]
"""What a task's slots name, in its family's slot order (find a/an apple: ("apple",))."""


def _found(things: Things, start: WorldState, end: WorldState) -> GoalResult:
    ok = any(_is(end, oid, things[0]) and (oid in end.visible or oid == end.gripper)
             for oid in end.objects)
    return GoalResult(ok, int(ok))


def _sliced(things: Things, start: WorldState, end: WorldState) -> GoalResult:
    ok = any(_is(end, oid, things[0]) and sliced
             for oid, (_, _, sliced) in end.objects.items())
    return GoalResult(ok, int(ok))


def _placed(things: Things, start: WorldState, end: WorldState) -> GoalResult:
    def placed(oid: str, parent: str) -> bool:
        # Directly in/on the named receptacle, or on something standing on it.
        return any((p in end.receptacles or p in end.objects) and _is(end, p, things[1])
                   for p in (parent, end.top(oid)))

    ok = any(_is(end, oid, things[0]) and end.top(oid) != GRIPPER and placed(oid, parent)
             for oid, (_, parent, _) in end.objects.items())
    return GoalResult(ok, int(ok))


def _on_counter(state: WorldState, oid: str) -> bool:
    return state.receptacles.get(state.top(oid)) == "CounterTop"


def _cleared(things: Things, start: WorldState, end: WorldState) -> GoalResult:
    started = [oid for oid in start.objects if _movable(start, oid) and _on_counter(start, oid)]
    moved = [oid for oid in started
             if oid in end.objects and not _on_counter(end, oid) and end.top(oid) != GRIPPER]
    return GoalResult(bool(started) and len(moved) == len(started), len(moved), len(started))


def _unjudged(things: Things, start: WorldState, end: WorldState) -> GoalResult:
    return GoalResult(False, 0, judged=False)


def _explored(things: Things, start: WorldState, end: WorldState) -> GoalResult:
    """The robot ended in front of the receptacle with its contents in view: open, or
    one that does not close. Unjudged where the environment does not report where the
    robot stands and what is open (TextWorld, AI2THOR here)."""
    if end.open is None:
        return _unjudged(things, start, end)
    here = end.location
    ok = here is not None and here in end.receptacles and _is(end, here, things[0]) and (
        here in end.open or not RECEPTACLE_TYPES.get(end.receptacles[here], False))
    return GoalResult(ok, int(ok))


def _anything(things: Things, state: WorldState) -> bool:
    return True


def _a_knife(things: Things, state: WorldState) -> bool:
    return any(any(_is(state, oid, k) for k in KNIFE_TYPES) for oid in state.objects)


def _the_receptacle(things: Things, state: WorldState) -> bool:
    return any(_is(state, x, things[1]) for x in (*state.receptacles, *state.objects))


@dataclass(frozen=True)
class Goal:
    """A goal checker, and what besides the task's object must exist for the task to be
    achievable at all (`possible`)."""

    check: Callable[[Things, WorldState, WorldState], GoalResult]
    possible: Callable[[Things, WorldState], bool] = _anything


GOALS: dict[str, Goal] = {
    "found": Goal(_found),
    "sliced": Goal(_sliced, _a_knife),
    "placed": Goal(_placed, _the_receptacle),
    "cleared": Goal(_cleared),
    "explored": Goal(_explored),
    "unjudged": Goal(_unjudged),
}
"""TaskFamily.goal -> its checker."""


def _goal(task: str) -> tuple[Goal, Things] | None:
    """The checker of the family `task` is of, and what the task's slots name."""
    t = task.strip().lower()
    f = task_family(t)
    if f is None or not f.goal:
        return None
    if f.goal not in GOALS:
        raise ValueError(f"task family {f.name!r} names the goal checker {f.goal!r}, "
                         f"which is none of {sorted(GOALS)}")
    m = f.regex.fullmatch(t)
    assert m is not None
    return GOALS[f.goal], m.groups()


def check_goal(task: str, start: WorldState, end: WorldState) -> GoalResult:
    """Did the episode that began in `start` and ended in `end` achieve `task`?"""
    if end.lost:
        # The environment itself ended the episode as lost (a TextWorld game): a failure.
        return GoalResult(False)
    found = _goal(task)
    if found is None:
        raise ValueError(f"no goal checker for task {task!r}")
    goal, things = found
    return goal.check(things, start, end)


def _object_named(task: str) -> str | None:
    """What the task's first object slot names (None: the task has no object slot)."""
    t = task.strip().lower()
    f = task_family(t)
    m = f.regex.fullmatch(t) if f is not None else None
    if f is None or m is None:
        return None
    return next((v for s, v in zip(f.slots, m.groups(), strict=True) if s.kind == "object"), None)


def object_exists(task: str, state: WorldState) -> bool:
    """Whether the object a find/slice task names exists in the kitchen at all."""
    name = _object_named(task)
    return name is None or any(_is(state, oid, name) for oid in state.objects)


def possible(task: str, state: WorldState) -> bool:
    """Whether the task can be achieved in this world at all; an impossible one is
    rightly ended with `quit` (the paper's absent find target). Find: the object exists;
    slice: it and a knife exist; pick and place: the object and the receptacle exist."""
    if not object_exists(task, state):
        return False
    found = _goal(task)
    return found is None or found[0].possible(found[1], state)


def score_episode(task: str, ended_by: str, start: WorldState | None,
                  end: WorldState | None, possible_hint: bool | None = None
                  ) -> dict[str, Any]:
    """The one success rule, shared by `cogagent run` and `cogagent eval`: success,
    units achieved and units in total, and how it was decided.

    An impossible task (`possible`, from the start state; `possible_hint` where there is
    none) succeeds exactly when it ends with `quit`. A possible find, slice or pick and
    place needs `done` and the goal checker's yes; the checker alone scores `clear the
    countertops`, per object relocated, however it ended. A task with no world-state
    goal (exploring) has success None."""
    can = possible(task, start) if start is not None else possible_hint
    if can is False:
        ok = ended_by == "quit"
        return {"success": ok, "achieved": int(ok), "units": 1, "possible": False,
                "scored_by": "impossible task: quit expected"}
    if start is None or end is None:
        return {"success": False, "achieved": 0, "units": 1, "possible": can,
                "scored_by": "no world state to check"}
    try:
        g = check_goal(task, start, end)
    except ValueError as e:
        return {"success": None, "achieved": 0, "units": 1, "possible": can,
                "scored_by": str(e)}
    if not g.judged:
        return {"success": None, "achieved": 0, "units": 1, "possible": can,
                "scored_by": "no goal checker for this task"}
    units = max(g.total, 1)
    t = task.strip().lower()
    family = task_family(t)
    claimed = family is not None and family.claimed
    if claimed and ended_by != "done":
        # The agent must claim the goal: a find that stops for want of a rule where the
        # object happens to be in view has found nothing.
        return {"success": False, "achieved": 0, "units": units, "possible": can,
                "scored_by": f"goal checker says {bool(g.success)}, but ended by "
                             f"{ended_by}, not done"}
    return {"success": bool(g.success), "achieved": min(int(g.achieved), units),
            "units": units, "possible": can, "scored_by": "goal checker"}
