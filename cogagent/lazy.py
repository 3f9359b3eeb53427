"""The one lazy loader of `module:Name` entries: the environment table (`envs.ENVS`) and
the backend table (`backends.registry.BACKENDS`) name their classes this way, so that an
optional simulator or model library is imported only when it is asked for."""

from __future__ import annotations

import importlib
from typing import Any


def load_entry(entry_point: str, package: str | None = None) -> Any:
    """What `module:Name` names, its module imported now (a relative module, `.replay`,
    is resolved against `package`). ImportError where the module's library is missing."""
    module, _, name = entry_point.partition(":")
    return getattr(importlib.import_module(module, package), name)


__all__ = ["load_entry"]
