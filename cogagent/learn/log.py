"""JSONL logs of a learning run: every LLM exchange (prompt, reply, tokens, seconds,
purpose) and every step. Appended line by line, so a killed run keeps what it did."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..atomic import append_jsonl
from ..backends import Completion, Message


class RunLog:
    """Where a learner writes its exchanges and steps; `root=None` keeps them in memory."""

    def __init__(self, root: str | Path | None = None):
        self.root = Path(root) if root is not None else None
        self.exchanges: list[dict[str, Any]] = []
        self.listeners: list[Callable[[str, dict[str, Any]], None]] = []
        """Called with each event (a bootstrap's progress shows rules learned, discarded)."""

    def exchange(self, purpose: str, task: str, messages: Sequence[Message],
                 completion: Completion | None, *, ok: bool = True, error: str = "",
                 raw: str = "") -> None:
        rec = {"purpose": purpose, "task": task,
               "messages": [m.to_dict() for m in messages],
               "reply": completion.text if completion is not None else raw,
               "ok": ok, "error": error}
        if completion is not None:
            rec.update(prompt_tokens=completion.prompt_tokens,
                       completion_tokens=completion.completion_tokens,
                       cached_tokens=completion.cached_tokens,
                       seconds=round(completion.seconds, 3), attempts=completion.attempts)
        self.exchanges.append(rec)
        if self.root is not None:
            append_jsonl(self.root / "llm.jsonl", rec)

    def event(self, kind: str, **fields: Any) -> None:
        """A learning event (rule learned, revised, discarded, removed, ...)."""
        for listen in self.listeners:
            listen(kind, fields)
        if self.root is not None:
            append_jsonl(self.root / "events.jsonl", {"event": kind, **fields})

    def step(self, record: dict[str, Any]) -> None:
        if self.root is not None:
            append_jsonl(self.root / "steps.jsonl", record)
