"""Action sources the agent consults when no rule applies or a cycle is found.

Both show the model what the current task means (the curriculum's descriptions; by
default the paper's families' ones), so the baseline and the learner see one prompt.

* LearningSource (bootstrapping): LLM action selection, then two-step rule generation;
  a validated rule goes into procedural memory, and the chosen action is taken either way.
* LearningSource(learn=False) (test time with --model): one immediate action, no learning.
* LearningSource(chooser=RulesTeacher(...).choose): a rules teacher decides instead of the
  model (no tokens) and, as the agent's supervisor, checks each action a rule chooses.
* rule_writer="induce": the rule is built from the decisions (learn.induce), no model
  call; with either writer every decision goes to the decision history, and a model's
  rule that disagrees with a recorded decision of its family is rejected.
* ActionOnlySource (the paper's baseline): the agent has no rules, so it asks at every
  step; when the chosen action fails in the environment it asks again, at most
  `retries` more times in a row, then the episode fails.
"""

from __future__ import annotations

from collections.abc import Callable
from copy import deepcopy
from dataclasses import replace

from ..engine.agent import Decision, DecisionRequest
from ..productions.base import DONE, QUIT
from .caller import ModelCaller
from .curriculum import load_descriptions
from .decide import choose_action, configured
from .history import DecisionHistory, DecisionRecord
from .induce import Inducer, check_history
from .log import RunLog
from .rulegen import DEFAULT_MAX_REVISIONS, curriculum_family, write_rule

RULE_WRITERS = ("llm", "induce")
"""Who writes a rule from a decision: the model (the paper's two steps) or induction
from the decisions (`induce`, no model call)."""


def _history(request: DecisionRequest) -> list[tuple[str, str]]:
    return [(r.action, r.purpose) for r in request.agent.history]


def _usage_decision(call: ModelCaller, **kwargs) -> Decision:
    return Decision(usage=call.take_usage(), **kwargs)


Chooser = Callable[[DecisionRequest], tuple[str, str, list[str]] | None]
"""A decider other than the model (a rules teacher): (option, why, every acceptable
option) or None for no answer."""


class LearningSource:
    """Decisions from the model (or `chooser`, e.g. a rules teacher) and, when learning,
    a rule from each decision by `rule_writer`. With a `history`, every decision is
    recorded, and a rule the model wrote is kept only if it agrees with the family's
    recorded decisions (induced rules are built to)."""

    def __init__(self, call: ModelCaller | None, families: list[str], *, learn: bool = True,
                 end_conditions: dict[str, str] | None = None, scale: float = 1.0,
                 max_revisions: int = DEFAULT_MAX_REVISIONS, log: RunLog | None = None,
                 descriptions: dict[str, str] | None = None, rule_writer: str = "llm",
                 chooser: Chooser | None = None, chooser_name: str = "",
                 history: DecisionHistory | None = None, inducer: Inducer | None = None):
        if rule_writer not in RULE_WRITERS:
            raise ValueError(f"unknown rule writer {rule_writer!r}; choose one of "
                             f"{', '.join(RULE_WRITERS)}")
        if call is None and (chooser is None or (learn and rule_writer == "llm")):
            raise ValueError("without a model, decisions need a teacher and rules the "
                             "induce writer")
        self.call = call
        self.families = families
        self.descriptions = load_descriptions() if descriptions is None else descriptions
        self.learn = learn
        self.end_conditions = end_conditions if end_conditions is not None else {}
        self.scale = scale
        self.max_revisions = max_revisions
        self.log = log if log is not None else (call.log if call is not None else RunLog())
        self.rule_writer = rule_writer
        self.chooser = chooser
        self.chooser_name = chooser_name or (call.backend.config.id if call is not None
                                             else "teacher")
        self.history = history if history is not None else DecisionHistory()
        self.inducer = inducer
        self.endings: set[str] = set()
        """Families whose done and quit come from their goal rules (learn.ending): the
        model is not offered done or quit for their tasks."""
        self.outcomes: list[str] = []
        self._made: list[tuple[object, DecisionRecord]] = []
        """This episode's recorded decisions, with the agent that asked (its history says
        whether each action then failed)."""

    def _decision(self, **kwargs) -> Decision:
        if self.call is None:
            return Decision(**kwargs)
        return _usage_decision(self.call, **kwargs)

    def __call__(self, request: DecisionRequest,
                 answer: tuple[str, str, list[str]] | None = None) -> Decision | None:
        """Decide (`answer`: the chooser's, already asked) and learn from the decision."""
        self._mark_failures(request)
        messages = None
        acceptable: list[str] = []
        if self.chooser is not None:
            got = answer or self.chooser(request)
            if got is None:
                return None
            option, purpose, acceptable = got
        else:
            assert self.call is not None
            if curriculum_family(request.situation.task, self.families) in self.endings:
                request = replace(request, options=[o for o in request.options
                                                    if o not in (DONE, QUIT)])
            choice = choose_action(self.call, request, _history(request), self.end_conditions,
                                   self.descriptions, configured(self.call), scale=self.scale)
            if choice is None:
                return self._decision(action="", end="no_reply",
                                      purpose="the model's action selection broke its "
                                      "format on every attempt")
            option, purpose, messages = choice.option, choice.purpose, choice.messages
        production = None
        if self.learn:
            production = self._learn(request, option, messages, acceptable)
        return self._decision(action=option, purpose=purpose, production=production)

    def supervise(self, request: DecisionRequest, action: str) -> Decision | None:
        """The teacher's check of the action a rule chose (an agent Supervisor): None when
        it is one the teacher would take, else the teacher's decision, learned from like
        any other (the rule that chose wrongly is specialised or removed)."""
        assert self.chooser is not None
        got = self.chooser(request)
        if got is None or action in got[2]:
            return None
        return self(request, got)

    def episode_ended(self, reached: bool | None) -> None:
        """After an episode: where the training kitchen's goal checker says its goal was
        not reached, the episode's decisions are no evidence (marked as failed ones are),
        and the induced rules only they supported are removed. Rules are chunked from
        problem solving that worked, as Soar chunks a subgoal's result."""
        made, self._made = self._made, []
        if reached is not False or not made:
            return
        for _agent, rec in made:
            self.history.mark_failed(rec)
        if self.inducer is None:
            return
        for ev in self.inducer.forget({rec.key for _a, rec in made}):
            self.outcomes.append(ev.kind)
            self.log.event(f"rule_{ev.kind}", family=ev.family, rule_name=ev.rule,
                           detail=ev.detail)

    def _mark_failures(self, request: DecisionRequest) -> None:
        """A decision whose action then failed in the environment, or that the cycle check
        later blacklisted in the state it was made in, is no evidence against a rule (the
        robot knew less than the environment; the choice looped)."""
        hist = request.agent.history
        mine = [(a, r) for a, r in self._made if a is request.agent]
        for _agent, rec in mine:
            if rec.step <= len(hist) and not hist[rec.step - 1].success:
                self.history.mark_failed(rec)
            elif request.blacklisted and rec.action in request.blacklisted \
                    and rec.env.state_key() == request.agent.state():
                self.history.mark_failed(rec)
        self._made = mine  # an earlier episode's decisions are settled

    def _record(self, request: DecisionRequest, option: str, family: str,
                acceptable: list[str]) -> DecisionRecord:
        sit = request.situation
        rec = DecisionRecord(family, sit.task, option, list(request.options),
                             list(request.blacklisted), deepcopy(sit.env),
                             list(sit.previous_tasks), self.chooser_name,
                             len(request.agent.history) + 1, acceptable=acceptable)
        self.history.add(rec)  # False where this state's decision is already on record
        self._made.append((request.agent, rec))  # judged with this episode all the same
        return rec

    def _learn(self, request: DecisionRequest, option: str, messages,
               acceptable: list[str]):
        sit = request.situation
        family = curriculum_family(sit.task, self.families)
        rec = self._record(request, option, family, acceptable)
        if self.rule_writer == "induce":
            assert self.inducer is not None
            for ev in self.inducer.learn(rec, self.history.records,
                                         {"decided_by": self.chooser_name,
                                          "reason": request.reason}):
                self.outcomes.append(ev.kind)
                self.log.event(f"rule_{ev.kind}", task=sit.task, family=family,
                               action=option, rule_name=ev.rule, detail=ev.detail,
                               rule=ev.text or None)
            return None
        assert self.call is not None and messages is not None
        outcome = write_rule(self.call, messages, sit, option, family,
                             sorted(set(self.families) | set(request.agent.memory
                                                              .families())),
                             request.agent.memory, scale=self.scale,
                             max_revisions=self.max_revisions,
                             provenance={"reason": request.reason},
                             legal=request.options)
        if outcome.status == "learned" and outcome.production is not None:
            against = check_history(outcome.production, self.history.records, rec)
            if against is not None:
                outcome.status = "rejected"
                outcome.errors.append(f"fires with {outcome.production.apply()!r} where "
                                      f"{against.action!r} was chosen ({against.task!r}, "
                                      f"step {against.step})")
        self.outcomes.append(outcome.status)
        self.log.event(f"rule_{outcome.status}", task=sit.task, family=family,
                       action=option, english=outcome.english, errors=outcome.errors,
                       rule=outcome.production.source_text() if outcome.production
                       else None)
        return outcome.production if outcome.status == "learned" else None


class ActionOnlySource:
    def __init__(self, call: ModelCaller, *, retries: int = 2, scale: float = 1.0,
                 descriptions: dict[str, str] | None = None):
        self.call = call
        self.descriptions = load_descriptions() if descriptions is None else descriptions
        self.retries = retries
        self.scale = scale
        self.failures = 0

    def __call__(self, request: DecisionRequest) -> Decision:
        hist = request.agent.history
        self.failures = self.failures + 1 if hist and not hist[-1].success else 0
        if self.failures > self.retries:
            return _usage_decision(self.call, action="", end="failed",
                                   purpose=f"the chosen action failed {self.failures} times "
                                   f"in a row: {hist[-1].error}")
        choice = choose_action(self.call, request, _history(request), {}, self.descriptions,
                               configured(self.call), scale=self.scale,
                               purpose="baseline_action")
        if choice is None:
            return _usage_decision(self.call, action="", end="no_reply",
                                   purpose="the model's reply broke its format on every "
                                   "attempt")
        return _usage_decision(self.call, action=choice.option, purpose=choice.purpose)
