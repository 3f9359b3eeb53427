"""Action sources the agent consults when no rule applies or a cycle is found.

Both show the model what the current task means (the curriculum's descriptions; by
default the paper's families' ones), so the baseline and the learner see one prompt.

* LearningSource(decider, writer): a Decider (learn.deciders: the model, a rules teacher,
  the look-ahead teacher) answers; with a RuleWriter (learn.writers: induction, the
  model's two steps) every decision is recorded in the decision history and written into
  a rule; the chosen action is taken either way. With no writer (test time with
  --model): one immediate action, no learning.
* ActionOnlySource (the paper's baseline): the agent has no rules, so it asks at every
  step; when the chosen action fails in the environment it asks again, at most
  `retries` more times in a row, then the episode fails.
"""

from __future__ import annotations

from copy import deepcopy

from ..engine.agent import Agent, Decision, DecisionRequest
from .caller import ModelCaller
from .conversation import Conversation
from .curriculum import load_descriptions
from .decide import choose_action, configured
from .deciders import Answer, Decider, step_history
from .history import DecisionHistory, DecisionRecord
from .log import RunLog
from .rulegen import curriculum_family
from .writers import RuleWriter


def _usage_decision(call: ModelCaller, **kwargs) -> Decision:
    return Decision(usage=call.take_usage(), **kwargs)


class LearningSource:
    """Decisions from `decider` and, with a `writer`, a rule from each by it. `call`: the
    model asked by either (its usage is each decision's cost); `history`: every decision
    recorded (a rule the model wrote is kept only if it agrees with its family's)."""

    def __init__(self, decider: Decider, writer: RuleWriter | None = None, *,
                 call: ModelCaller | None = None, families: list[str] | None = None,
                 history: DecisionHistory | None = None, log: RunLog | None = None,
                 drop_detours: bool = True, refit: bool = False):
        self.decider = decider
        self.drop_detours = drop_detours
        self.refit = refit
        """The writer fits a rule that lost decisions again to those left."""
        self.writer = writer
        self.call = call
        self.families = families if families is not None else getattr(decider, "families",
                                                                         [])
        self.log = log if log is not None else (call.log if call is not None else RunLog())
        self.history = history if history is not None else DecisionHistory()
        self.outcomes: list[str] = []
        self._made: list[tuple[Agent, DecisionRecord]] = []
        """This episode's recorded decisions, with the agent that asked (its history says
        whether each action then failed)."""

    @property
    def learn(self) -> bool:
        return self.writer is not None

    def _decision(self, **kwargs) -> Decision:
        if self.call is None:
            return Decision(**kwargs)
        return _usage_decision(self.call, **kwargs)

    def __call__(self, request: DecisionRequest, answer: Answer | None = None
                 ) -> Decision | None:
        """Decide (`answer`: the decider's, already asked) and learn from the decision."""
        self._mark_failures(request)
        answer = answer or self.decider.decide(request)
        if answer is None:
            return None
        if answer.end:
            return self._decision(action="", end=answer.end, purpose=answer.purpose)
        production = None
        if self.writer is not None:
            rec = self._record(request, answer)
            kinds, production = self.writer.write(request, rec, answer)
            self.outcomes.extend(kinds)
        return self._decision(action=answer.option, purpose=answer.purpose,
                              production=production)

    def supervisor(self):
        """The agent's Supervisor while learning, or None: the decider's check of each
        rule's choice (a teacher's), learning from where it differs (`supervise`)."""
        return self.decider.supervisor(self.supervise) if self.decider.free else None

    def supervise(self, request: DecisionRequest, action: str) -> Decision | None:
        """The decider's check of the action a rule chose: None when it is one the
        decider would take, else the decider's decision, learned from like any other (the
        rule that chose wrongly is specialised or removed)."""
        got = self.decider.decide(request)
        if got is None or got.end or action in got.acceptable:
            return None
        return self(request, got)

    def episode_ended(self, reached: bool | None) -> None:
        """After an episode: where its reward says the goal was not reached (False; None:
        no verdict), the episode's decisions are no evidence (marked as failed ones are),
        and the induced rules only they supported are removed. Rules are chunked from
        problem solving that worked, as Soar chunks a subgoal's result. Where it was
        reached, so are the decisions the episode showed were detours (Agent.detours: off
        the shortest way of a task that ended done, as a thing put down and picked up
        again where it lay; or a move that showed nothing new, straight on to another
        place): the utilities reward only that way, and the rules learn only from it."""
        made, self._made = self._made, []
        if not made:
            return
        if reached is False:
            wasted = made
        elif not self.drop_detours:
            return
        else:
            wasted = [(a, rec) for a, rec in made
                      if (rec.env.state_key(), rec.action) in a.detours]
        if not wasted:
            return
        for _agent, rec in wasted:
            self.history.mark_failed(rec)
        if self.writer is None:
            return
        for kind, rule, family, detail in self.writer.forget({rec.key for _a, rec in wasted},
                                                             detours=reached is not False,
                                                             refit=self.refit):
            self.outcomes.append(kind)
            self.log.event(f"rule_{kind}", family=family, rule_name=rule, detail=detail)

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

    def _record(self, request: DecisionRequest, answer: Answer) -> DecisionRecord:
        sit = request.situation
        rec = DecisionRecord(curriculum_family(sit.task, self.families), sit.task,
                             answer.option, list(request.options), list(request.blacklisted),
                             deepcopy(sit.env), list(sit.previous_tasks),
                             answer.by or self.decider.name,
                             len(request.agent.history) + 1,
                             acceptable=list(answer.acceptable))
        self.history.add(rec)  # False where this state's decision is already on record
        self._made.append((request.agent, rec))  # judged with this episode all the same
        return rec


class ActionOnlySource:
    def __init__(self, call: ModelCaller, *, retries: int = 2, scale: float = 1.0,
                 descriptions: dict[str, str] | None = None):
        self.call = call
        self.descriptions = load_descriptions() if descriptions is None else descriptions
        self.retries = retries
        self.scale = scale
        self.failures = 0
        self.conversation = Conversation()
        """Its episode's conversation with the model, where [decide] asks for one."""

    def __call__(self, request: DecisionRequest) -> Decision:
        hist = request.agent.history
        self.failures = self.failures + 1 if hist and not hist[-1].success else 0
        if self.failures > self.retries:
            return _usage_decision(self.call, action="", end="failed",
                                   purpose=f"the chosen action failed {self.failures} times "
                                   f"in a row: {hist[-1].error}")
        choice = choose_action(self.call, request, step_history(request), {},
                               self.descriptions,
                               configured(self.call), scale=self.scale,
                               purpose="baseline_action", conversation=self.conversation)
        if choice is None:
            return _usage_decision(self.call, action="", end="no_reply",
                                   purpose="the model's reply broke its format on every "
                                   "attempt")
        return _usage_decision(self.call, action=choice.option, purpose=choice.purpose)
