"""Who writes a rule from a decision: the third of the learner's seams.

A RuleWriter takes one recorded decision (already in the history) into procedural memory
through learn.edits, and returns the rule the decision's step is credited to (None: no
rule yet). Two kinds, one class each:
* InductionWriter: chunking from the decisions (learn.induce), no model call.
* ModelWriter: the paper's two steps, the model writing the rule (learn.rulegen); a rule
  that disagrees with a recorded decision of its family is rejected.
"""

from __future__ import annotations

from dataclasses import KW_ONLY, dataclass
from pathlib import Path
from typing import ClassVar, Protocol, runtime_checkable

from ..engine.agent import DecisionRequest
from ..productions.base import Production
from ..productions.memory import ProceduralMemory
from .caller import ModelCaller
from .deciders import Answer, Decider
from .edits import MemoryEdits
from .history import DecisionHistory, DecisionRecord
from .induce import DETOURS, NOT_REACHED, Inducer, check_history
from .log import RunLog
from .rulegen import DEFAULT_MAX_REVISIONS, write_rule

RULE_WRITERS = ("llm", "induce")
"""Who writes a rule from a decision: the model (the paper's two steps) or induction
from the decisions (`induce`, no model call)."""


@runtime_checkable
class RuleWriter(Protocol):
    name: str
    needs_model: bool

    def write(self, request: DecisionRequest, rec: DecisionRecord, answer: Answer
              ) -> tuple[list[str], Production | None]:
        """(the kinds of what it did: learned, generalised, rejected, ...; the rule the
        step is credited to, or None)."""

    def forget(self, keys: set[str], detours: bool = False, refit: bool = False
               ) -> list[tuple[str, str, str, str]]:
        """Drop decisions from the rules' support (`detours`: they were detours of an
        episode that reached its goal; else its episode did not; `refit`: a rule left
        with fewer is fitted again to them): (kind, rule, family, why) of each change."""


class InductionWriter:
    name = "induce"
    needs_model = False

    def __init__(self, inducer: Inducer, history: DecisionHistory, log: RunLog):
        self.inducer = inducer
        self.history = history
        self.log = log

    def write(self, request: DecisionRequest, rec: DecisionRecord, answer: Answer
              ) -> tuple[list[str], None]:
        kinds = []
        for ev in self.inducer.learn(rec, self.history.records,
                                     {"decided_by": rec.decided_by,
                                      "reason": request.reason}):
            kinds.append(ev.kind)
            self.log.event(f"rule_{ev.kind}", task=rec.task, family=rec.family,
                           action=rec.action, rule_name=ev.rule, detail=ev.detail,
                           rule=ev.text or None)
        return kinds, None  # the rule fires from the next matching state on

    def forget(self, keys: set[str], detours: bool = False, refit: bool = False
               ) -> list[tuple[str, str, str, str]]:
        return [(ev.kind, ev.rule, ev.family, ev.detail) for ev in self.inducer.forget(
            keys, DETOURS if detours else NOT_REACHED,
            self.history.records if refit else None)]


def induction_writer(decider: Decider, memory: ProceduralMemory, families: list[str],
                     folder: Path, history: DecisionHistory, log: RunLog,
                     edits: MemoryEdits, typed: bool = True, typed_places: bool = False
                     ) -> InductionWriter:
    """Chunking over `folder`'s induced.json, as `decider`'s decisions need it (for the
    model, nothing checks rules as they fire: `specific`, the most specific rule; `typed`,
    Inducer.typed); the bootstrap and learning while working (learn.working) write
    rules with this one."""
    inducer = Inducer(memory, families, folder / "induced.json",
                      own_first=decider.chunks_contents, specific=not decider.free,
                      typed=typed and not decider.free, typed_places=typed_places,
                      edits=edits)
    return InductionWriter(inducer, history, log)


@dataclass(eq=False)
class ModelWriter:
    """The model writes the rule (the paper's two steps), checked against the history."""

    name: ClassVar[str] = "llm"
    needs_model: ClassVar[bool] = True

    call: ModelCaller
    families: list[str]
    history: DecisionHistory
    log: RunLog
    _: KW_ONLY
    scale: float = 1.0
    max_revisions: int = DEFAULT_MAX_REVISIONS

    def write(self, request: DecisionRequest, rec: DecisionRecord, answer: Answer
              ) -> tuple[list[str], Production | None]:
        if answer.messages is None:
            raise ValueError("the llm rule writer continues the model's exchange; this "
                             "decision was not the model's")
        sit, memory = request.situation, request.agent.memory
        outcome = write_rule(self.call, list(answer.messages), sit, rec.action, rec.family,
                             sorted(set(self.families) | set(memory.families())), memory,
                             scale=self.scale, max_revisions=self.max_revisions,
                             provenance={"reason": request.reason}, legal=request.options)
        if outcome.status == "learned" and outcome.production is not None:
            against = check_history(outcome.production, self.history.records, rec)
            if against is not None:
                outcome.status = "rejected"
                outcome.errors.append(f"fires with {outcome.production.apply()!r} where "
                                      f"{against.action!r} was chosen ({against.task!r}, "
                                      f"step {against.step})")
        self.log.event(f"rule_{outcome.status}", task=sit.task, family=rec.family,
                       action=rec.action, english=outcome.english, errors=outcome.errors,
                       rule=outcome.production.source_text() if outcome.production
                       else None)
        if outcome.status != "learned" or outcome.production is None:
            return [outcome.status], None
        p = outcome.production  # into the memory the agent runs on
        MemoryEdits(memory).add(p, p.provenance)
        return [outcome.status], p

    def forget(self, keys: set[str], detours: bool = False, refit: bool = False
               ) -> list[tuple[str, str, str, str]]:
        return []  # the model's rules stand on their own decision


__all__ = ["InductionWriter", "ModelWriter", "RULE_WRITERS", "RuleWriter",
           "induction_writer"]
