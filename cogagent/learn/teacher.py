"""A rules teacher: a rule set that answers the learner's decisions instead of a model.

It costs no tokens, so a bootstrap from it tests the learner's machinery (induction, the
history check, utilities) apart from any model's quality: whatever the learned rules get
wrong is the learner's doing. The teacher sees only what the agent knows (the same
Situation the agent matches its own rules on) and answers with one of the options the
agent had; where none of its rules applies it has no answer.
"""

from __future__ import annotations

import hashlib
import random
from dataclasses import replace
from pathlib import Path

from ..engine.agent import DecisionRequest, Supervisor
from ..productions.base import MOTOR_PREFIX, SUBTASK_PREFIX
from ..productions.memory import load_ruleset
from ..sim.actions import parse_action
from ..sim.families import family_regex
from .deciders import Answer, as_answer


class RulesTeacher:
    """A Decider (learn.deciders): free, and the checker of every rule's choice."""

    free = True
    chunks_contents = False

    def __init__(self, rules: str | Path):
        self.memory, self.world, _ends = load_ruleset(rules)
        self.name = f"teacher:{rules}"

    def decide(self, request: DecisionRequest) -> Answer | None:
        return as_answer(self.choose(request))

    def supervisor(self, learned: Supervisor) -> Supervisor:
        return learned

    def answers(self, request: DecisionRequest) -> list[tuple[str, str, float]]:
        """Every (action, the rule's English, utility) the teacher's matching rules would
        take, best utility first: the acceptable options of this decision."""
        sit = request.situation
        sit = replace(sit, world=self.world, possible=frozenset(
            parse_action(o) for o in request.options if o.startswith(MOTOR_PREFIX)))
        offered = [family_regex(o[len(SUBTASK_PREFIX):]) for o in request.options
                   if o.startswith(SUBTASK_PREFIX)]
        blocked = set(request.blacklisted)
        out: list[tuple[float, str, str, str]] = []
        for p, action in self.memory.applicable(sit):
            if action in blocked or not sit.can_take(action):
                continue
            if action.startswith(SUBTASK_PREFIX):
                sub = action[len(SUBTASK_PREFIX):].strip()
                if (sub.lower() == sit.task.strip().lower()
                        or request.agent.stack.blacklisted_subtask(sub)
                        or not any(r.fullmatch(sub) for r in offered)):
                    continue
            out.append((-p.utility, p.name, action, p.description))
        out.sort()
        seen: dict[str, tuple[str, float]] = {}
        for u, _n, action, why in out:
            seen.setdefault(action, (why, -u))
        return [(a, why, u) for a, (why, u) in seen.items()]

    def choose(self, request: DecisionRequest) -> tuple[str, str, list[str]] | None:
        """(action, why, every acceptable action): one of the best-utility matches, drawn
        as the engine's softmax would among equals, seeded by the state so that a rerun
        decides the same; None where no rule of the teacher's applies."""
        got = self.answers(request)
        if not got:
            return None
        best = [(a, why) for a, why, u in got if u == got[0][2]]
        seed = hashlib.sha256(repr((request.situation.task, request.agent.state(),
                                    len(request.agent.history))).encode()).digest()
        action, why = random.Random(seed).choice(best)
        return action, why, [a for a, _w, _u in got]
