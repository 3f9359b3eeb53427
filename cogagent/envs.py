"""Open an environment adapter by name: the one table of the simulators there are.

    with open_env("kitchen") as env:      # the embedded kitchen (KitchenSim)
        obs = env.reset("test_kitchen", seed=0, options={"countertop_objects": 5})
    open_env("textworld")                 # TextWorld games; reset("path/to/game.z8")
    open_env("ai2thor")                   # AI2THOR (ThorEnv); reset("FloorPlan1", seed)

Each entry names its class by import path, so an optional simulator is imported only
when asked for. A new adapter is one `EnvEntry` in ENVS and a pass of
`sim.checker.check_env`.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

from .lazy import load_entry
from .sim.types import Environment


@dataclass(frozen=True)
class EnvEntry:
    """Where an adapter lives and what it needs that the core install lacks."""

    entry_point: str
    """`module:Class`, imported on first use."""
    needs: str | None = None
    """A module the adapter imports, checked before opening (None: always there)."""
    extra: str | None = None
    """The pip extra that brings `needs`."""


ENVS: dict[str, EnvEntry] = {
    "kitchen": EnvEntry("cogagent.sim.kitchen:KitchenSim"),
    "textworld": EnvEntry("cogagent.sim.textworld_env:TextWorldEnv", needs="textworld",
                          extra="textworld"),
    "ai2thor": EnvEntry("cogagent.sim.thor:ThorEnv"),  # says itself what it lacks
}
ENV_KINDS = tuple(ENVS)


class UnknownEnvError(ValueError):
    """No such environment kind; the message lists the ones there are."""


def open_env(kind: str = "kitchen", **kwargs: Any) -> Environment:
    """A fresh environment of `kind` (see ENVS); keyword arguments go to its constructor.
    Raises UnknownEnvError for an unknown kind, and ImportError (with the extra to
    install) when an optional simulator is missing."""
    entry = ENVS.get((kind or "kitchen").strip().lower())
    if entry is None:
        raise UnknownEnvError(f"unknown environment {kind!r}; choose one of "
                              f"{', '.join(ENV_KINDS)}")
    if entry.needs is not None:
        try:
            importlib.import_module(entry.needs)
        except ImportError:
            raise ImportError(f"the {kind} environment needs {entry.needs}: "
                              f"pip install 'cogagent[{entry.extra}]'") from None
    return load_entry(entry.entry_point)(**kwargs)
