"""Token ledger: every model call with its purpose, usage, time and estimated cost.

The ledger is how a run's LLM budget is reported (per task, per run, per backend), so it
records failed calls too: a ConstraintViolation still spent tokens. Written as JSONL
beside the run's logs, one line per call, appended as it happens so a crash loses nothing.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from ..usage import Usage
from ..userfile import read_text
from .base import Backend, Completion, ConstraintViolation, GenerationParams, Message
from .config import ModelConfig
from .constraints import Constraint

PURPOSES = ("action_selection", "rule_description", "rule_code", "revision", "critic",
            "oracle", "baseline_action", "check", "goal", "other")


@dataclass
class LedgerEntry:
    purpose: str
    model: str
    backend: str
    task: str
    run: str
    prompt_tokens: int
    completion_tokens: int
    cached_tokens: int | None
    seconds: float
    attempts: int
    ok: bool
    cost: float
    time: float


@dataclass(frozen=True)
class Totals(Usage):
    """A ledger's Usage (calls, prompt and completion tokens) with what else it adds up:
    cached tokens, seconds, estimated cost and failed calls."""

    cached_tokens: int = 0
    seconds: float = 0.0
    cost: float = 0.0
    failed: int = 0

    @classmethod
    def of_entries(cls, entries: Iterable[LedgerEntry]) -> Totals:
        calls = prompt = completion = cached = failed = 0
        seconds = cost = 0.0
        for e in entries:  # added in order, as the entries were recorded
            calls += 1
            prompt += e.prompt_tokens
            completion += e.completion_tokens
            cached += e.cached_tokens or 0
            seconds += e.seconds
            cost += e.cost
            failed += 0 if e.ok else 1
        return cls(calls, prompt, completion, cached, seconds, cost, failed)


class TokenLedger:
    """Collects LedgerEntry records; `path` (optional) receives them as JSONL."""

    def __init__(self, path: str | Path | None = None, run: str = ""):
        self.path = Path(path) if path else None
        self.run = run
        self.entries: list[LedgerEntry] = []
        if self.path:
            self.path.parent.mkdir(parents=True, exist_ok=True)

    def record(self, completion: Completion, purpose: str, task: str = "",
               config: ModelConfig | None = None, ok: bool = True) -> LedgerEntry:
        if purpose not in PURPOSES:
            raise ValueError(f"unknown ledger purpose {purpose!r}; use one of {PURPOSES}")
        cost = config.cost(completion.prompt_tokens, completion.completion_tokens) if config \
            else 0.0
        e = LedgerEntry(purpose=purpose, model=completion.model, backend=completion.backend,
                        task=task, run=self.run, prompt_tokens=completion.prompt_tokens,
                        completion_tokens=completion.completion_tokens,
                        cached_tokens=completion.cached_tokens,
                        seconds=round(completion.seconds, 4), attempts=completion.attempts,
                        ok=ok, cost=cost, time=time.time())
        self.entries.append(e)
        if self.path:
            with open(self.path, "a", encoding="utf-8") as f:
                f.write(json.dumps(asdict(e)) + "\n")
        return e

    def call(self, backend: Backend, messages: Sequence[Message | dict[str, str]],
             constraint: Constraint | None = None, params: GenerationParams | None = None,
             *, purpose: str, task: str = "") -> Completion:
        """backend.complete(...) and record it, failures included (then re-raise)."""
        if purpose not in PURPOSES:
            raise ValueError(f"unknown ledger purpose {purpose!r}; use one of {PURPOSES}")
        try:
            c = backend.complete(messages, constraint, params)
        except ConstraintViolation as e:
            self.record(e.completion, purpose, task, backend.config, ok=False)
            raise
        self.record(c, purpose, task, backend.config)
        return c

    def totals(self, by: str | None = None) -> dict[str, Totals] | Totals:
        """Overall Totals, or a dict of Totals grouped by 'task', 'run', 'backend',
        'model' or 'purpose'."""
        if by is None:
            return Totals.of_entries(self.entries)
        if by not in ("task", "run", "backend", "model", "purpose"):
            raise ValueError(f"cannot group ledger totals by {by!r}")
        groups: dict[str, list[LedgerEntry]] = {}
        for e in self.entries:
            groups.setdefault(getattr(e, by), []).append(e)
        return {k: Totals.of_entries(es) for k, es in groups.items()}

    def summary(self) -> dict[str, Any]:
        return {"total": asdict(self.totals()),  # type: ignore[arg-type]
                **{f"by_{k}": {n: asdict(t) for n, t in self.totals(k).items()}  # type: ignore[union-attr]
                   for k in ("task", "backend", "purpose")}}

    @classmethod
    def load(cls, path: str | Path) -> TokenLedger:
        led = cls()
        for line in read_text(path, "token ledger").splitlines():
            if line.strip():
                led.entries.append(LedgerEntry(**json.loads(line)))
        return led
