"""The agent: perceive, match, select one option, act — with no LLM inside.

When no production applies, or a cycle is found, the agent asks its *action source*
(the learner's LLM, or any callable the caller supplies). With none it ends the episode
with `no_rule`.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from ..knowledge.environment import EnvironmentKnowledge
from ..knowledge.world import WorldKnowledge
from ..productions.base import DONE, MOTOR_PREFIX, QUIT, SUBTASK_PREFIX, Production, Situation
from ..productions.memory import ProceduralMemory
from ..sim.actions import VERB, strip_prefix
from ..sim.types import Environment
from ..usage import Usage
from .tasks import TaskStack
from .utility import GAMMA, reward_path

MOVE_PREFIX = VERB["move"].words + " "

DEFAULT_TEMPERATURE = 0.1
"""Softmax temperature T in P(P_i) ∝ exp(U(P_i)/T). The paper writes T = 1; the authors'
released code used 0.1, which with utilities in [0, 1] makes the better rule win most
of the time while still trying the others. We follow the code."""


@dataclass
class DecisionRequest:
    """What the agent hands its action source."""

    situation: Situation
    options: list[str]
    blacklisted: list[str]
    reason: str
    """'no_rule' (no production applies) or 'cycle' (the chosen option loops)."""
    agent: Agent
    left_out: list[str] = field(default_factory=list)
    """Filled subtasks left out of the options as revisits (Agent.revisits); the moves
    it leaves out are gone from `options` already."""


@dataclass
class Decision:
    action: str
    purpose: str = ""
    production: Production | None = None
    """A rule the source learned for this decision (the agent adds it to memory)."""
    usage: Usage = Usage()
    """What asking for this decision cost."""
    end: str = ""
    """Set by a source that gives up (e.g. 'failed'): the episode ends with this as
    ended_by and `purpose` as the detail; `action` is ignored."""


ActionSource = Callable[[DecisionRequest], Decision | None]
Supervisor = Callable[[DecisionRequest, str], Decision | None]
"""Asked, while learning, about the action a rule chose: None when it is acceptable, else
the decision to take instead (a rules teacher checks every firing for free)."""


@dataclass
class StepRecord:
    step: int
    stack: str
    production: str | None
    action: str
    success: bool
    error: str = ""
    purpose: str = ""
    llm: bool = False

    def to_dict(self) -> dict[str, Any]:
        return self.__dict__.copy()


@dataclass
class EpisodeResult:
    task: str
    ended_by: str
    """'done', 'quit', 'max_steps', 'no_rule', 'env_done', or what a source ended it with
    ('failed', 'no_reply')."""
    steps: int
    usage: Usage = Usage()
    decisions: int = 0
    """Steps the action source decided (a model's or a rules teacher's answers)."""
    seconds: float = 0.0
    trace: list[StepRecord] = field(default_factory=list)
    success: bool | None = None
    """The goal checker's verdict, filled in by the caller (the agent never sees it)."""
    detail: str = ""
    knowledge: EnvironmentKnowledge | None = field(default=None, repr=False, compare=False)
    """What the agent knew when the episode ended (the learner judges its goal rules on
    it); not part of the summary."""

    def summary(self) -> dict[str, Any]:
        return {"task": self.task, "success": self.success, "ended_by": self.ended_by,
                "steps": self.steps, **self.usage.to_record(),
                "seconds": round(self.seconds, 3), "detail": self.detail}

    def to_dict(self) -> dict[str, Any]:
        """The summary with every step (the Python API's result)."""
        return {**self.summary(), "decisions": self.decisions,
                "trace": [r.to_dict() for r in self.trace]}


class Agent:
    def __init__(
        self,
        memory: ProceduralMemory,
        world: WorldKnowledge | None = None,
        *,
        source: ActionSource | None = None,
        supervisor: Supervisor | None = None,
        seed: int = 0,
        temperature: float = DEFAULT_TEMPERATURE,
        learn_utilities: bool = True,
        gamma: float = GAMMA,
        end_conditions: dict[str, str] | None = None,
        on_step: Callable[[StepRecord], None] | None = None,
        avoid_revisits: bool = True,
    ):
        self.memory = memory
        self.world = world or WorldKnowledge()
        self.source = source
        self.supervisor = supervisor
        self.rng = random.Random(seed)
        self.temperature = temperature
        self.learn_utilities = learn_utilities
        self.gamma = gamma
        self.end_conditions = end_conditions or {}
        self.on_step = on_step
        self.avoid_revisits = avoid_revisits
        """Leave out moves back into a state the task has been in (revisits)."""
        self.detours: set[tuple[tuple, str]] = set()
        """(state, action) of the steps of a task that ended done which were off the
        shortest way from its start to its end, or moves for nothing
        (TransitionGraph.detours): the learner takes no evidence from them."""
        self.env_knowledge = EnvironmentKnowledge()
        self.stack = TaskStack()
        self.history: list[StepRecord] = []

    # ---------------------------------------------------------------- helpers
    def situation(self) -> Situation:
        return Situation(self.stack.top.task, self.env_knowledge, self.world,
                         list(self.stack.previous))

    def state(self) -> tuple:
        return self.env_knowledge.state_key()

    def options(self, env: Environment) -> list[str]:
        """The paper's [Possible Options]: legal motor actions, a subtask for every
        family learned so far (with its end condition), done and quit."""
        opts = [MOTOR_PREFIX + a for a in env.legal_actions()]
        for fam in sorted(set(self.memory.families()) | set(self.end_conditions)):
            if not self.stack.blacklisted_subtask(fam):
                opts.append(SUBTASK_PREFIX + fam)
        return opts + [DONE, QUIT]

    def select(self, applicable: list[tuple[Production, str]]) -> tuple[Production, str]:
        """Softmax over utilities, P ∝ exp(U/T), from the seeded generator; except that a
        goal rule's `done` that applies (an accepted goal condition, provenance source
        "goal") is taken: the task is achieved, and no step rule was checked against the
        states where it is (a look-ahead bootstrap ends the task there), so a step rule
        that also fires (pick the placed thing up again) is no alternative to it."""
        achieved = [(p, a) for p, a in applicable
                    if a == DONE and p.provenance.get("source") == "goal"]
        if achieved:
            return achieved[0]
        top = max(p.utility for p, _ in applicable)
        weights = [math.exp((p.utility - top) / self.temperature) for p, _ in applicable]
        return self.rng.choices(applicable, weights=weights, k=1)[0]

    # ------------------------------------------------------------------- run
    def run(self, env: Environment, task: str, *, max_steps: int = 100,
            observation=None) -> EpisodeResult:
        """Run one episode of `task` from the environment's current observation."""
        t0 = time.monotonic()
        if observation is not None:
            self.env_knowledge.update(observation)
        self.stack = TaskStack()
        self.stack.push(task.strip(), self.state())
        result = EpisodeResult(task=task.strip(), ended_by="max_steps", steps=0)
        while self.stack and result.steps < max_steps:
            if not self._step(env, result):
                break
        result.seconds = time.monotonic() - t0
        result.trace = list(self.history)
        result.knowledge = self.env_knowledge
        return result

    def _step(self, env: Environment, result: EpisodeResult) -> bool:
        frame = self.stack.top
        state = self.state()
        sit = self.situation()
        blocked = frame.blacklist.get(state, set())
        revisits = self.revisits(env, state)
        avoid = blocked | revisits
        applicable = self.applicable(env, sit, avoid)
        production: Production | None = None
        purpose = ""
        llm = False
        if blocked or not applicable:
            reason = "cycle" if blocked else "no_rule"
            decision = None
            if self.source is not None:
                opts = [o for o in self.options(env) if o not in avoid]
                decision = self.source(DecisionRequest(
                    sit, opts, sorted(blocked), reason, self,
                    sorted(o for o in revisits if o.startswith(SUBTASK_PREFIX))))
            if decision is not None:
                result.decisions += 1
                result.usage += decision.usage
                llm = decision.usage.calls > 0
                if decision.end:
                    result.ended_by, result.detail = decision.end, decision.purpose
                    return False
                action, purpose, production = decision.action, decision.purpose, \
                    decision.production
                if production is not None and production.name not in self.memory.productions:
                    self.memory.add(production)
                    self.memory.save_rule(production)
            elif applicable:
                production, action = self.select(applicable)
            else:
                result.ended_by = "no_rule"
                result.detail = (f"no applicable production for task '{frame.task}'"
                                 + (" (every option here loops)" if blocked else "")
                                 + self._no_family(frame.task))
                return False
        else:
            production, action = self.select(applicable)
            purpose = production.description
            if self.supervisor is not None:
                opts = self.options(env)
                decision = self.supervisor(DecisionRequest(sit, opts, [], "check", self),
                                           action)
                if decision is not None and decision.action:
                    result.decisions += 1
                    result.usage += decision.usage
                    llm = decision.usage.calls > 0
                    production, action, purpose = None, decision.action, decision.purpose
        return self._execute(env, result, state, production, action, purpose, llm)

    def revisits(self, env: Environment, state: tuple) -> set[str]:
        """The options that would bring the agent back to a state this task has already
        been in. A move: `move to X` where the task's graph holds this very knowledge with
        the robot in front of X. Nothing the agent could learn there is new (it absorbed
        what X shows when it stood there with this knowledge), and no shortest path passes
        a state twice, so such a move is left out of the options as the cycle check's
        blacklist is, before the loop rather than after it: for rules and model alike.
        A subtask: one that ended in this task with the knowledge the agent has now (it
        learned nothing since): run again, it would end as it did, the robot having only
        walked (a learned find rule in clearing found the kettle, the knife, the kettle
        again). Their outcome is the agent's to predict, from its own knowledge."""
        if not self.avoid_revisits:
            return set()
        graph = self.stack.top.graph
        here, rest = state[0], state[1:]
        moves = {MOTOR_PREFIX + a for a in env.legal_actions()
                 if a.startswith(MOVE_PREFIX) and (dst := a[len(MOVE_PREFIX):]) != here
                 and (dst, *rest) in graph.edges}
        return moves | {action for _, action, dst in graph.steps
                        if action.startswith(SUBTASK_PREFIX) and isinstance(dst, tuple)
                        and dst[1:] == rest}

    def applicable(self, env: Environment, sit: Situation, blocked: set[str]
                   ) -> list[tuple[Production, str]]:
        """The rules that may fire now, with their actions. A motor action must be one of
        the options possible now, the ones the model would choose from: the environment's
        legal actions less those the cycle check blacklisted here. A rule-language rule
        binds the nearest things whose action is possible; any other rule whose action is
        not possible is dropped (it would only fail in the environment, and that step
        would then be a cycle). Subtasks must not be blacklisted, refused, revisits
        (`blocked`) or achieved already (`achieved`): a rule binds the next thing."""
        legal = env.legal_actions()
        if blocked:
            legal = [a for a in legal if MOTOR_PREFIX + a not in blocked]
        sit.legal, sit.possible = legal, None  # parsed if a rule's motor action is asked about
        sit.refused = lambda a: a in blocked or self._refused_subtask(a, sit)
        return [(p, a) for p, a in self.memory.applicable(sit)
                if a not in blocked and sit.can_take(a)]  # can_take asks sit.refused

    def _no_family(self, task: str) -> str:
        """Where no rule at all serves the task, what the rules do serve (a rules folder
        learned for other tasks, a task misspelled)."""
        if self.memory.candidates(task):
            return ""
        families = self.memory.families()
        return ("; no rule is for this kind of task (the rules' task families: "
                + "; ".join(families) + ")" if families else "; there are no rules")

    def _refused_subtask(self, action: str, sit: Situation | None = None) -> bool:
        """A subtask the task stack refuses, or (given `sit`) one already achieved."""
        if not action.startswith(SUBTASK_PREFIX):
            return False
        sub = action[len(SUBTASK_PREFIX):].strip()
        return self.stack.blacklisted_subtask(sub) or (
            sit is not None and self.achieved(sub, sit))

    def achieved(self, task: str, sit: Situation) -> bool:
        """Whether the agent's goal rules say `task` is achieved in `sit` (memory.achieved):
        attending to it would end at once, so no rule attends to it (the agent knows it
        is a no-op; the cycle check would only see it afterwards, where nothing else
        changed)."""
        return self.memory.achieved(task, sit)

    def _execute(self, env: Environment, result: EpisodeResult, state: tuple,
                 production: Production | None, action: str, purpose: str, llm: bool) -> bool:
        frame = self.stack.top
        pname = production.name if production else None
        result.steps += 1
        record = StepRecord(result.steps, self.stack.render(), pname, action, True,
                            purpose=purpose, llm=llm)
        keep_going = True
        if action in (DONE, QUIT):
            ok = action == DONE
            finished = self.stack.pop(ok)
            if ok:
                self.detours |= finished.graph.detours(state, MOTOR_PREFIX + MOVE_PREFIX)
            if ok and self.learn_utilities:
                self._reward(finished, state, production)
            if self.stack:
                parent = self.stack.top
                assert finished.pushed_by is not None
                pstate, pprod, paction = finished.pushed_by
                self._transition(parent, pstate, pprod, paction)
            else:
                result.ended_by = "done" if ok else "quit"
                keep_going = False
        elif action.startswith(SUBTASK_PREFIX):
            sub = action[len(SUBTASK_PREFIX):].strip()
            if self.stack.blacklisted_subtask(sub):
                record.success, record.error = False, f"subtask '{sub}' is blacklisted"
                self._transition(frame, state, pname, action)
            else:
                self.stack.push(sub, self.state(), pushed_by=(state, pname, action))
        else:
            step = env.step(strip_prefix(action))
            self.env_knowledge.update(step.observation)
            record.success, record.error = step.success, step.error
            self._transition(frame, state, pname, action)
            if step.done:
                result.ended_by = "env_done"
                result.detail = step.error or "the environment ended the episode"
                keep_going = False
        self.history.append(record)
        if self.on_step:
            self.on_step(record)
        return keep_going

    def _transition(self, frame, state: tuple, pname: str | None, action: str) -> None:
        """Record an edge in the task's graph; on a cycle, blacklist the options that
        were taken from the state we are back in."""
        new_state = self.state()
        if frame.graph.add(state, pname, action, new_state):
            frame.blacklist.setdefault(new_state, set()).update(
                frame.graph.actions_from(new_state))

    def _reward(self, frame, final_state: tuple, done_production: Production | None) -> None:
        names = frame.graph.shortest_path(final_state) or []
        prods = [self.memory.productions.get(n) if n else None for n in names]
        reward_path(prods, done_production, self.gamma)
        self.memory.save_utilities()
