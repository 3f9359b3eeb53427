"""Model backends: one request/Completion protocol over llama.cpp, transformers,
OpenAI-compatible APIs and replay.

Importing this package imports no heavy library: `load_backend` imports the backend
module the model config names (its entry in `registry.BACKENDS`), and only then
llama_cpp / torch / openai.

    from cogagent.backends import load_backend, SectionReply, Message
    b = load_backend("smollm2-135m")
    c = b.complete([Message("user", "...")], SectionReply(...))
    c.parsed.option
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from .base import (
    Backend,
    BackendError,
    BackendTimeout,
    BackendUnavailable,
    Completion,
    ConfigError,
    ConstraintViolation,
    ContextLengthError,
    GenerationParams,
    Message,
)
from .config import ModelConfig, availability, get_config, shipped_configs
from .constraints import Choice, Constraint, Grammar, SectionParse, SectionReply, TriState
from .ledger import PURPOSES, TokenLedger
from .registry import BACKENDS, BackendEntry, backend_entry, register

DEFAULT_MODEL = "smollm2-135m"
"""The default for tests and plumbing: fast, and useless for decisions."""
BOOTSTRAP_MODEL = "qwen2.5-coder-1.5b"
"""The default for `cogagent bootstrap`: of the models that run here, the one whose rules
validate at all (measured; see benchmarks/RESULTS.md, "Choosing the bootstrap model")."""

__all__ = [
    "BACKENDS", "BOOTSTRAP_MODEL", "Backend", "BackendEntry", "BackendError",
    "BackendTimeout", "BackendUnavailable", "Choice", "Completion", "ConfigError",
    "Constraint", "ConstraintViolation", "ContextLengthError", "DEFAULT_MODEL",
    "GenerationParams", "Grammar", "Message", "ModelConfig", "PURPOSES", "SectionParse",
    "SectionReply", "TokenLedger", "TriState", "availability", "get_config", "load_backend",
    "register", "replay_backend", "shipped_configs",
]


def load_backend(model_id_or_path: str | Path | ModelConfig = DEFAULT_MODEL,
                 record_to: str | Path | None = None) -> Backend:
    """Load a model by shipped id, TOML path or ModelConfig; record to JSONL if asked."""
    cfg = (model_id_or_path if isinstance(model_id_or_path, ModelConfig)
           else get_config(model_id_or_path))
    entry = backend_entry(cfg.backend)
    t0 = time.perf_counter()
    try:
        backend = entry.load()(cfg)
    except BackendError:
        raise
    except (ValueError, RuntimeError, OSError) as e:  # llama.cpp on a file that is no model
        raise BackendUnavailable(f"model {cfg.id!r} ({cfg.source}) cannot be loaded: "
                                 f"{type(e).__name__}: {e}") from None
    except ImportError as e:
        raise BackendUnavailable(entry.missing(
            f"model {cfg.id!r} needs backend {cfg.backend!r}, whose library is missing ({e})",
            "; ")) from None
    if not backend.load_seconds:
        backend.load_seconds = time.perf_counter() - t0
    if record_to is not None:
        from .replay import RecordingBackend
        return RecordingBackend(backend, record_to)
    return backend


def replay_backend(path: str | Path, model: str,
                   decide: dict[str, Any] | None = None,
                   context_length: int | None = None) -> Backend:
    """Serve the recording at `path`, made with model id `model`. The learner asks it as
    the recording was made: `decide` ([decide], how it asks for an option), by default
    the config's of `model` where that names a known config (a run recorded through a
    config replays through it), else the paper's way; and `context_length` (where a
    conversation starts again, learn.conversation), by default that config's."""
    from .config import get_config, parse_config
    from .replay import ReplayBackend

    try:
        known = get_config(model)
    except BackendError:  # not a config's id: a scripted or renamed recording
        known = None
    if decide is None:
        decide = known.decide if known is not None else {}
    if context_length is None and known is not None:
        context_length = known.context_length
    cfg = parse_config({"id": f"replay:{model}", "backend": "replay", "decide": decide,
                        "options": {"path": str(path), "model": model},
                        **({"context_length": context_length} if context_length else {})},
                       f"replay({path})")
    return ReplayBackend(cfg)
