"""Action sources the agent consults when no rule applies or a cycle is found.

Both show the model what the current task means (the curriculum's descriptions; by
default the paper's families' ones), so the baseline and the learner see one prompt.

* LearningSource (bootstrapping): LLM action selection, then two-step rule generation;
  a validated rule goes into procedural memory, and the chosen action is taken either way.
* LearningSource(learn=False) (test time with --model): one immediate action, no learning.
* ActionOnlySource (the paper's baseline): the agent has no rules, so it asks at every
  step; when the chosen action fails in the environment it asks again, at most
  `retries` more times in a row, then the episode fails.
"""

from __future__ import annotations

from ..engine.agent import Decision, DecisionRequest
from .caller import ModelCaller
from .curriculum import load_descriptions
from .log import RunLog
from .rulegen import DEFAULT_MAX_REVISIONS, family_of, write_rule
from .selection import select_action


def _history(request: DecisionRequest) -> list[tuple[str, str]]:
    return [(r.action, r.purpose) for r in request.agent.history]


def _usage_decision(call: ModelCaller, **kwargs) -> Decision:
    u = call.take_usage()
    return Decision(llm_calls=u.calls, prompt_tokens=u.prompt_tokens,
                    completion_tokens=u.completion_tokens, **kwargs)


class LearningSource:
    def __init__(self, call: ModelCaller, families: list[str], *, learn: bool = True,
                 end_conditions: dict[str, str] | None = None, scale: float = 1.0,
                 max_revisions: int = DEFAULT_MAX_REVISIONS, log: RunLog | None = None,
                 descriptions: dict[str, str] | None = None):
        self.call = call
        self.families = families
        self.descriptions = load_descriptions() if descriptions is None else descriptions
        self.learn = learn
        self.end_conditions = end_conditions if end_conditions is not None else {}
        self.scale = scale
        self.max_revisions = max_revisions
        self.log = log if log is not None else call.log
        self.outcomes: list[str] = []

    def __call__(self, request: DecisionRequest) -> Decision:
        choice = select_action(self.call, request, _history(request), self.end_conditions,
                               self.descriptions, scale=self.scale)
        if choice is None:
            return _usage_decision(self.call, action="", end="no_reply",
                                   purpose="the model's action selection broke its format "
                                   "on every attempt")
        production = None
        if self.learn:
            sit = request.situation
            family = family_of(sit.task, self.families)
            outcome = write_rule(self.call, choice.messages, sit, choice.option, family,
                                 sorted(set(self.families) | set(request.agent.memory
                                                                  .families())),
                                 request.agent.memory, scale=self.scale,
                                 max_revisions=self.max_revisions,
                                 provenance={"reason": request.reason},
                                 legal=request.options)
            self.outcomes.append(outcome.status)
            self.log.event(f"rule_{outcome.status}", task=sit.task, family=family,
                           action=choice.option, english=outcome.english,
                           errors=outcome.errors,
                           rule=outcome.production.source_text() if outcome.production
                           else None)
            if outcome.status == "learned":
                production = outcome.production
        return _usage_decision(self.call, action=choice.option, purpose=choice.purpose,
                               production=production)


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
        choice = select_action(self.call, request, _history(request), {},
                               self.descriptions, scale=self.scale, purpose="baseline_action")
        if choice is None:
            return _usage_decision(self.call, action="", end="no_reply",
                                   purpose="the model's reply broke its format on every "
                                   "attempt")
        return _usage_decision(self.call, action=choice.option, purpose=choice.purpose)
