"""One place where the learner calls the model: ledger, exchange log and token counts.

A reply that breaks its constraint after the backend's retries comes back as None (it is
logged and its tokens counted), so the learner can fall back instead of crashing; any
other backend failure (server down, prompt too long) propagates as a BackendError with
the backend's message.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ..backends import (
    Backend,
    Completion,
    Constraint,
    ConstraintViolation,
    GenerationParams,
    Message,
    TokenLedger,
)
from ..usage import Usage
from .log import RunLog


class ModelCaller:
    def __init__(self, backend: Backend, ledger: TokenLedger | None = None,
                 log: RunLog | None = None, params: GenerationParams | None = None):
        self.backend = backend
        self.ledger = ledger if ledger is not None else TokenLedger()
        self.log = log if log is not None else RunLog()
        self.params = params or backend.config.generation
        self.usage = Usage()
        self.watch: Any = None
        """A bootstrap's progress (learn.progress.Watch): told of each call as it runs."""

    def take_usage(self) -> Usage:
        """The usage since the last call of this method (one agent decision's cost)."""
        u, self.usage = self.usage, Usage()
        return u

    def __call__(self, purpose: str, task: str, messages: Sequence[Message],
                 constraint: Constraint | None, max_tokens: int) -> Completion | None:
        params = self.params.with_(max_tokens=max_tokens)
        if self.watch is not None:
            self.watch.call_start(purpose)
            # a backend that decodes locally counts tokens as they come (Backend.on_token)
            self.backend.on_token = self.watch.call_tokens
        try:
            c = self.ledger.call(self.backend, messages, constraint, params,
                                 purpose=purpose, task=task)
        except ConstraintViolation as e:
            self.usage += Usage.of(e.completion)
            self.log.exchange(purpose, task, messages, e.completion, ok=False, error=e.error)
            if self.watch is not None:
                self.watch.call_end(purpose, None)
            return None
        if self.watch is not None:
            self.watch.call_end(purpose, c)
        self.usage += Usage.of(c)
        self.log.exchange(purpose, task, messages, c)
        return c
