"""Who decides a step the rules do not: the first of the learner's three seams.

A Decider answers a DecisionRequest with an Answer (or None: no answer here). Three
kinds, one class each:
* ModelDecider: the model, asked the configured way (learn.decide); the paper's way.
* RulesTeacher (learn.teacher): a rule set answers; no tokens.
* LookAhead (learn.lookahead): a search in copies of the training kitchen, which sees
  its hidden state; no tokens.
A teacher tests the learner's machinery; a set it taught says so (its provenance names
the decider), and is never called bootstrapped from a model.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Protocol, runtime_checkable

from ..backends import Message
from ..engine.agent import DecisionRequest, Supervisor
from ..productions.base import DONE, QUIT
from .caller import ModelCaller
from .conversation import Conversation
from .decide import choose_action, configured
from .foresight import AGENT, reaching_moves
from .rulegen import curriculum_family
from .views import Achieved


@dataclass(frozen=True)
class Answer:
    """A decider's answer: the option and why; `acceptable`, every option it would take
    here as well (what the history check counts as agreeing); `messages`, the exchange
    that asked the model (the llm rule writer continues it); `end`, set where the decider
    gives up (the episode ends with it, `purpose` the detail)."""

    option: str
    purpose: str = ""
    acceptable: tuple[str, ...] = ()
    messages: tuple[Message, ...] | None = None
    end: str = ""
    by: str = ""
    """Who decided, where not the decider itself (learn.foresight.AGENT)."""


@runtime_checkable
class Decider(Protocol):
    name: str
    """Who decided, as a rule's provenance and the decision history name it."""
    free: bool
    """Whether it costs no tokens (a teacher): every attempt of a family is then run, and
    each rule's choice is checked against it (`supervisor`)."""
    chunks_contents: bool
    """Whether its decisions follow from what closed receptacles hold (the look-ahead
    sees it): induced rules may then say what a receptacle holds (Inducer.own_first)."""

    def decide(self, request: DecisionRequest) -> Answer | None:
        """The answer to `request`, or None where this decider has none."""

    def supervisor(self, learned: Supervisor) -> Supervisor | None:
        """The check of each rule's choice while learning (`learned` learns from a
        correction), or None for no check."""


def step_history(request: DecisionRequest) -> list[tuple[str, str]]:
    """The episode's steps so far as the prompts show them: (action, why)."""
    return [(r.action, r.purpose) for r in request.agent.history]


def as_answer(got: tuple[str, str, list[str]] | None) -> Answer | None:
    """A teacher's (option, why, acceptable) as an Answer."""
    return None if got is None else Answer(got[0], got[1], tuple(got[2]))


class ModelDecider:
    """The model decides, asked as its config's [decide] says. `ending_families`: the
    families whose done and quit come from their goal rules (learn.ending); for their
    tasks the model is not offered done or quit. `achieved`: those goal rules read of a
    subtask (learn.views.Achieved), to leave the subtasks achieved already unlisted, and
    of the task, so that a move after which it holds by what the robot knows is taken
    without asking (learn.foresight; `foresight`)."""

    free = False
    chunks_contents = False

    def __init__(self, call: ModelCaller, families: list[str], *,
                 end_conditions: dict[str, str] | None = None,
                 descriptions: dict[str, str], scale: float = 1.0,
                 ending_families: Callable[[], set[str]] = set,
                 achieved: Achieved | None = None, foresight: bool = False):
        self.call = call
        self.families = families
        self.end_conditions = end_conditions if end_conditions is not None else {}
        self.descriptions = descriptions
        self.scale = scale
        self.ending_families = ending_families
        self.achieved = achieved
        self.foresight = foresight
        self.name = call.backend.config.id
        self.conversation = Conversation()
        """Its episode's conversation with the model, where [decide] asks for one."""

    def decide(self, request: DecisionRequest) -> Answer:
        if curriculum_family(request.situation.task, self.families) in self.ending_families():
            request = replace(request, options=[o for o in request.options
                                                if o not in (DONE, QUIT)])
        if self.foresight and self.achieved is not None:
            moves = reaching_moves(request, self.achieved)
            if moves:
                return Answer(moves[0], "after this move the task's goal holds by what the "
                              "robot knows", tuple(moves), by=AGENT)
        choice = choose_action(self.call, request, step_history(request), self.end_conditions,
                               self.descriptions, configured(self.call), scale=self.scale,
                               achieved=self.achieved, conversation=self.conversation)
        if choice is None:
            return Answer("", "the model's action selection broke its format on every "
                          "attempt", end="no_reply")
        return Answer(choice.option, choice.purpose, messages=tuple(choice.messages))

    def supervisor(self, learned: Supervisor) -> None:
        return None  # checking every firing would cost a model call a step


__all__ = ["Answer", "Decider", "ModelDecider", "as_answer", "step_history"]
