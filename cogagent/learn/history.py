"""Every decision the learner was given: the state as the agent knew it, the options it
had and the option chosen. Rules are checked against these (a rule that would fire with
another action where a recorded decision chose differently is specialised or rejected),
and the induction rule writer builds its rules from them.

Persisted as `decisions.jsonl` in the bootstrap folder, one line per decision, appended
as it is made; a decision already on record (a killed episode run again) is not added
twice.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

from ..atomic import append_jsonl
from ..knowledge.environment import (
    EnvironmentKnowledge,
    knowledge_from_dict,
    knowledge_to_dict,
)
from ..knowledge.world import WorldKnowledge
from ..productions.base import MOTOR_PREFIX, Situation
from ..sim.actions import parse_action
from ..userfile import read_text


@dataclass
class DecisionRecord:
    family: str
    task: str
    action: str
    """The option chosen (always one of `options`)."""
    options: list[str]
    blacklisted: list[str]
    env: EnvironmentKnowledge
    previous: list[tuple[str, bool]] = field(default_factory=list)
    decided_by: str = ""
    step: int = 0
    """The step of its episode that took `action` (1-based), for marking failures."""
    failed: bool = False
    """The action failed in the environment: no evidence against a rule."""
    acceptable: list[str] = field(default_factory=list)
    """Every option the decider would have taken (a rules teacher may have several);
    empty: only `action`. A rule giving any of them agrees with this decision."""

    def accepts(self, action: str) -> bool:
        return action == self.action or action in self.acceptable

    @cached_property
    def key(self) -> str:
        """Identity for de-duplication: the same family, state, options and choice (none
        of which changes once recorded: kept, the induction asks it ~1,000 times a
        decision)."""
        text = json.dumps([self.family, self.task, self.action, sorted(self.options),
                           knowledge_to_dict(self.env), self.previous], sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    def situation(self, world: WorldKnowledge | None = None) -> Situation:
        """A fresh Situation of the recorded state, matching as the engine did there:
        only the motor options it had are possible."""
        possible = frozenset(parse_action(o) for o in self.options
                             if o.startswith(MOTOR_PREFIX))
        return Situation(self.task, self.env, world or WorldKnowledge(),
                         list(self.previous), possible=possible)

    def to_dict(self) -> dict[str, Any]:
        return {"family": self.family, "task": self.task, "action": self.action,
                "options": self.options, "blacklisted": self.blacklisted,
                "env": knowledge_to_dict(self.env), "previous": self.previous,
                "decided_by": self.decided_by, "step": self.step, "failed": self.failed,
                "acceptable": self.acceptable}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DecisionRecord:
        return cls(d["family"], d["task"], d["action"], list(d["options"]),
                   list(d["blacklisted"]), knowledge_from_dict(d["env"]),
                   [(str(t), bool(r)) for t, r in d.get("previous", [])],
                   str(d.get("decided_by", "")), int(d.get("step", 0)),
                   bool(d.get("failed", False)), [str(a) for a in d.get("acceptable", [])])


class HistoryError(ValueError):
    """A decisions file that cannot be read back; the message names file and line."""


class DecisionHistory:
    """The decisions so far, by family; `path=None` keeps them in memory only."""

    def __init__(self, path: str | Path | None = None):
        self.path = Path(path) if path is not None else None
        self.records: list[DecisionRecord] = []
        self._by_key: dict[str, DecisionRecord] = {}
        if self.path is not None and self.path.exists():
            self._load(self.path)

    def _load(self, path: Path) -> None:
        lines = read_text(path, "decisions file").splitlines()
        for n, line in enumerate(lines, 1):
            if not line.strip():
                continue
            try:
                d = json.loads(line)
                if isinstance(d, dict) and set(d) == {"failed_key"}:
                    self._mark(str(d["failed_key"]))
                    continue
                rec = DecisionRecord.from_dict(d)
            except (ValueError, KeyError, TypeError, AttributeError, RecursionError) as e:
                if n == len(lines):
                    break  # a line cut by a kill: the decision is made again on resume
                raise HistoryError(f"{path}:{n}: not a decision record ({e})") from None
            if rec.key not in self._by_key:
                self._by_key[rec.key] = rec
                self.records.append(rec)

    def add(self, rec: DecisionRecord) -> bool:
        """Record a decision; False (and nothing written) when it is already on record."""
        k = rec.key
        if k in self._by_key:
            return False
        self._by_key[k] = rec
        self.records.append(rec)
        if self.path is not None:
            append_jsonl(self.path, rec.to_dict())
        return True

    def mark_failed(self, rec: DecisionRecord) -> None:
        """The decision is no evidence: its action failed, the cycle check blacklisted it,
        or its episode missed its goal (recorded as its own line, so the decision's line
        is never rewritten). A decision made again in a state already on record marks the
        record."""
        stored = self._by_key.get(rec.key, rec)
        if stored.failed:
            rec.failed = True
            return
        stored.failed = rec.failed = True
        if self.path is not None:
            append_jsonl(self.path, {"failed_key": rec.key})

    def _mark(self, key: str) -> None:
        for r in self.records:
            if r.key == key:
                r.failed = True

    def of_family(self, family: str) -> list[DecisionRecord]:
        return [r for r in self.records if r.family == family]

    def __len__(self) -> int:
        return len(self.records)
