"""The one table of backends: what each is called, where its class lives, what it needs.

Config validation (`config.parse_config`), the lazy import and its missing-extra error
(`load_backend`), and whether a model can run here (`config.availability`, which
`cogagent models` prints) all read an entry here. A new backend is a `Backend` subclass
and one `register(name, BackendEntry(...))` (or a line in BACKENDS for a shipped one).
Nothing here imports a backend's library.
"""

from __future__ import annotations

import importlib.util
import os
import socket
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING
from urllib.parse import urlparse

from ..lazy import load_entry
from .base import Backend, ConfigError

if TYPE_CHECKING:
    from .config import ModelConfig

Verdict = tuple[bool, str]
"""Whether a model can run here, and the detail `cogagent models` shows."""


@dataclass(frozen=True)
class BackendEntry:
    """One backend: its class by import path, imported on first use, and what it needs."""

    entry_point: str
    """`module:Class`; the class subclasses `Backend` and takes the ModelConfig."""
    extra: str | None = None
    """The pip extra that installs `modules` (None: the core install has them)."""
    modules: tuple[str, ...] = ()
    """Python modules it imports, checked with find_spec (which imports nothing)."""
    weights: bool = False
    """Whether a model config must have a [weights] table (resolved before it runs)."""
    check: Callable[[ModelConfig], Verdict | None] | None = None
    """Anything else it needs, checked cheaply: a verdict, or None to go on to the weights."""

    def missing(self, what: str, sep: str = ": ") -> str:
        """`what` is missing, and the pip command that brings it (where an extra does)."""
        return f"{what}{sep}pip install 'cogagent[{self.extra}]'" if self.extra else what

    def missing_modules(self) -> list[str]:
        return [m for m in self.modules if importlib.util.find_spec(m) is None]

    def load(self) -> type[Backend]:
        """The backend class, imported now (ImportError when its library is missing)."""
        return load_entry(self.entry_point, __package__)


def _gguf_loader(cfg: ModelConfig) -> Verdict | None:
    """transformers loads a GGUF file (not a model directory) only with gguf and accelerate."""
    w = cfg.weights
    if w is None or w.hf_dir or not str(w.file or w.path or w.filename or "").lower(
            ).endswith(".gguf"):
        return None
    missing = [m for m in ("gguf", "accelerate") if importlib.util.find_spec(m) is None]
    return (False, BACKENDS["transformers"].missing(f"missing Python module(s) {missing}")
            ) if missing else None


def _listening(base: str) -> bool:
    u = urlparse(base)
    try:
        with socket.create_connection((u.hostname or "127.0.0.1", u.port or 80), 0.3):
            return True
    except OSError:
        return False


def _servers(cfg: ModelConfig) -> Verdict:
    """The API key is set and, for a local server, something listens at a base URL."""
    key_env = cfg.options.get("api_key_env")
    if key_env and not os.environ.get(key_env):
        return False, f"environment variable {key_env} is not set"
    bases = cfg.options.get("base_urls") or [cfg.options.get("base_url")]
    if bases[0] and cfg.options.get("local", False):
        down = [b for b in bases if not _listening(b)]
        if len(down) == len(bases):
            return False, f"no server listening at {' or '.join(bases)}"
        if down:
            return True, (f"endpoints {', '.join(b for b in bases if b not in down)} "
                          f"(not listening: {', '.join(down)})")
    return True, (f"endpoint{'s' * (len(bases) > 1)} "
                  f"{', '.join(b or 'https://api.openai.com/v1' for b in bases)}")


BACKENDS: dict[str, BackendEntry] = {
    "llama_cpp": BackendEntry(".llama_cpp:LlamaCppBackend", "llama",
                              ("llama_cpp", "llguidance"), weights=True),
    "transformers": BackendEntry(".transformers_backend:TransformersBackend", "transformers",
                                 ("transformers", "torch", "llguidance"), weights=True,
                                 check=_gguf_loader),
    "openai": BackendEntry(".openai_backend:OpenAIBackend", "openai", ("openai",),
                           check=_servers),
    "replay": BackendEntry(".replay:ReplayBackend"),
    "baseline": BackendEntry(".baseline:BaselineBackend"),
}


def register(name: str, entry: BackendEntry) -> None:
    """Add a backend (a plugin's, a test's); a name already taken is refused."""
    if name in BACKENDS:
        raise ConfigError(f"backend {name!r} is already registered ({BACKENDS[name]})")
    BACKENDS[name] = entry


def backend_entry(name: str) -> BackendEntry:
    if name not in BACKENDS:
        raise ConfigError(f"backend {name!r} is not one of {tuple(BACKENDS)}")
    return BACKENDS[name]
