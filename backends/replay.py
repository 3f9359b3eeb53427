"""Recorded completions: a recording wrapper for any backend, and a replay backend.

Replay serves a logged run back byte for byte, for tests and for reproducing a run
without a model. A request is keyed by (model, messages, constraint, params); a miss is a
loud error naming the key, never a silent fallback to some other reply.
"""

from __future__ import annotations

import hashlib
import json
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..userfile import UserFileError, read_text
from .base import (
    Backend,
    BackendError,
    Completion,
    GenerationParams,
    Message,
    as_messages,
)
from .config import ModelConfig
from .constraints import Constraint, constraint_key


class ReplayMiss(BackendError):
    """No recorded completion for this request."""

    def __init__(self, message: str, key: str):
        super().__init__(message)
        self.key = key


def request_key(model: str, messages: Sequence[Message], constraint: Constraint | None,
                params: GenerationParams) -> tuple[str, dict[str, Any]]:
    """SHA-256 of the canonical JSON of the request, and that request."""
    req = {"model": model, "messages": [m.to_dict() for m in messages],
           "constraint": constraint_key(constraint), "params": params.to_dict()}
    blob = json.dumps(req, sort_keys=True, ensure_ascii=False, separators=(",", ":"))
    return hashlib.sha256(blob.encode("utf-8")).hexdigest(), req


def score_key(model: str, messages: Sequence[Message], prefix: str,
              candidates: Sequence[str]) -> tuple[str, dict[str, Any]]:
    """The key of a scoring request (backend.score), like request_key's."""
    req = {"model": model, "messages": [m.to_dict() for m in messages], "score": True,
           "prefix": prefix, "candidates": list(candidates)}
    blob = json.dumps(req, sort_keys=True, ensure_ascii=False, separators=(",", ":"))
    return hashlib.sha256(blob.encode("utf-8")).hexdigest(), req


class RecordingBackend(Backend):
    """Wraps a backend and appends every validated request/reply to a JSONL file.

    Records the raw attempts inside the validation loop, so a replay re-runs the same
    validation and retries and ends in the same place, errors included. Anything else
    (load_seconds, tokenize, ...) is the inner backend's.
    """

    def __init__(self, inner: Backend, path: str | Path):
        self.inner = inner
        super().__init__(inner.config)
        self.name = inner.name
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()

    def __getattr__(self, item: str) -> Any:
        return getattr(self.inner, item)

    @property
    def load_seconds(self) -> float:  # type: ignore[override]
        return self.inner.load_seconds

    def close(self) -> None:
        self.inner.close()

    @property
    def on_token(self) -> Any:
        return self.inner.on_token

    @on_token.setter
    def on_token(self, watch: Any) -> None:
        self.inner.on_token = watch

    @property
    def can_score(self) -> bool:
        return self.inner.can_score

    def _record(self, key: str, req: dict[str, Any], c: Completion) -> Completion:
        line = json.dumps({"key": key, "request": req, "completion": c.to_dict()},
                          ensure_ascii=False) + "\n"
        try:
            with self._lock, open(self.path, "a", encoding="utf-8") as f:
                f.write(line)
        except OSError as e:  # a full disk, /dev/full, a folder: said with the file
            raise BackendError(f"cannot write the recording {self.path}: "
                               f"{e.strerror or e}") from None
        return c

    def generate_once(self, messages: list[Message], constraint: Constraint | None,
                      params: GenerationParams) -> Completion:
        c = self.inner.generate_once(messages, constraint, params)
        return self._record(*request_key(self.config.id, messages, constraint, params), c)

    def score(self, messages: Sequence[Message], prefix: str,
              candidates: Sequence[str]) -> Completion:
        """The inner backend's score(), recorded like a completion."""
        c = self.inner.score(messages, prefix, candidates)
        return self._record(*score_key(self.config.id, as_messages(messages), prefix,
                                       candidates), c)


class ReplayBackend(Backend):
    """Serves completions recorded by RecordingBackend (JSONL; later records win), and
    recorded score() calls (a miss is a ReplayMiss, as for completions)."""

    name = "replay"

    def __init__(self, config: ModelConfig, path: str | Path | None = None,
                 model: str | None = None):
        super().__init__(config)
        p = path or config.options.get("path")
        if not p:
            raise BackendError(f"replay model {config.id!r} needs options.path (a JSONL "
                               f"recording)")
        self.path = Path(p)
        if not self.path.is_absolute() and config.weights is None and not self.path.exists():
            self.path = Path(config.source).parent / self.path
        # The model id the recording was made with (keys include it).
        self.model = model or config.options.get("model") or config.id
        if not self.path.exists():
            raise BackendError(f"replay recording {self.path} does not exist; record one "
                               f"with load_backend(ID, record_to=PATH)")
        self.records: dict[str, dict[str, Any]] = {}
        try:
            text = read_text(self.path, "replay recording")
        except UserFileError as e:  # a folder, a FIFO, /dev/zero, too big, not UTF-8
            raise BackendError(str(e)) from None
        for n, line in enumerate(text.splitlines(), 1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except (ValueError, RecursionError) as e:
                raise BackendError(f"{self.path}:{n}: bad replay record: not JSON: {e}"
                                   ) from None
            if (not isinstance(rec, dict) or not isinstance(rec.get("key"), str)
                    or not isinstance(rec.get("completion"), dict)):
                raise BackendError(f"{self.path}:{n}: bad replay record: not an object with "
                                   '"key" and "completion", as --record writes')
            try:
                Completion.from_dict(rec["completion"])
            except ValueError as e:
                raise BackendError(f"{self.path}:{n}: bad replay record: its completion's "
                                   f"{e}") from None
            self.records[rec["key"]] = rec["completion"]

    def generate_once(self, messages: list[Message], constraint: Constraint | None,
                      params: GenerationParams) -> Completion:
        key, req = request_key(self.model, messages, constraint, params)
        if key not in self.records:
            last = req["messages"][-1]["content"]
            raise ReplayMiss(
                f"replay miss: no recorded completion for key {key} in {self.path} "
                f"(model={self.model!r}, {len(messages)} messages, last starts "
                f"{last[:80]!r}, constraint={req['constraint'] and req['constraint']['kind']}, "
                f"params={req['params']}); re-record with record_to=", key)
        c = Completion.from_dict(self.records[key])
        c.extra = {**c.extra, "replayed": True}
        return c

    def score(self, messages: Sequence[Message], prefix: str,
              candidates: Sequence[str]) -> Completion:
        key, req = score_key(self.model, as_messages(messages), prefix, candidates)
        if key not in self.records:
            raise ReplayMiss(f"replay miss: no recorded score() for key {key} in "
                             f"{self.path} (model={self.model!r}, prefix={prefix!r}, "
                             f"{len(candidates)} candidates, first {candidates[0]!r})", key)
        c = Completion.from_dict(self.records[key])
        c.extra = {**c.extra, "replayed": True}
        return c
