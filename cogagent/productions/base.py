"""The production interface (paper, Listing 1): precondition(...) -> (bool, reason) binds
variables; apply() returns the action string."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from itertools import chain, groupby
from typing import Any

from ..knowledge.environment import EnvironmentKnowledge
from ..knowledge.world import WorldKnowledge
from ..sim.actions import MOTOR_PREFIX, ActionParseError, MotorAction, parse_action
from ..sim.catalog import normalize_type

# The rules' family matcher lives with the task families, so one module matches tasks to
# families; these names stay importable from here.
from ..sim.families import (
    FamilyPattern,
    family_regex,
    task_match,
)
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
