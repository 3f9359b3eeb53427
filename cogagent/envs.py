"""Open an environment adapter by name: the one table of the simulators there are.

    with open_env("kitchen") as env:      # the embedded kitchen (KitchenSim)
        obs = env.reset("test_kitchen", seed=0, options={"countertop_objects": 5})
    open_env("textworld")                 # TextWorld games; reset("path/to/game.z8")
    open_env("ai2thor")                   # AI2THOR (ThorEnv); reset("FloorPlan1", seed)

Each entry names its class by import path, so an optional simulator is imported only
when asked for. A new adapter is one `EnvEntry` in ENVS and a pass of
`sim.checker.check_env`. A user's adapter needs no change here; it is named in one of
three ways, each as `cogagent bootstrap`, `run` and `eval` take `--env` (env_kind):

    register_env("fridge", EnvEntry("mypkg.fridge:FridgeWorld"))   # in this process
    [project.entry-points."cogagent.envs"]                           # an installed package
    fridge = "mypkg.fridge:FridgeWorld"
    open_env("mypkg.fridge:FridgeWorld")                             # the class itself
"""

from __future__ import annotations

import importlib
import re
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
"""The shipped kinds; `--env` takes these and a user's adapter (env_kind)."""
ENTRY_POINT_GROUP = "cogagent.envs"
"""The packaging entry-point group an installed package registers its adapters in."""
ENTRY_RE = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")


class UnknownEnvError(ValueError):
    """No such environment kind; the message lists the ones there are."""


def register_env(name: str, entry: EnvEntry) -> None:
    """Add an adapter under `name` (a plugin's, a test's); a name already taken is
    refused."""
    key = name.strip().lower()
    if key in ENVS:
        raise ValueError(f"environment {name!r} is already registered ({ENVS[key]})")
    ENVS[key] = entry


def _installed(name: str) -> EnvEntry | None:
    """An adapter an installed package registers as `name` in ENTRY_POINT_GROUP."""
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name.strip().lower() == name:
            return EnvEntry(ep.value)
    return None


def env_entry(kind: str) -> EnvEntry:
    """Where the adapter `kind` lives: a registered name (ENVS), an installed package's
    entry point (ENTRY_POINT_GROUP), or `module:Class` itself. UnknownEnvError for none."""
    text = (kind or "kitchen").strip()
    entry = ENVS.get(text.lower()) or _installed(text.lower())
    if entry is None and ENTRY_RE.match(text):
        entry = EnvEntry(text)
    if entry is None:
        raise UnknownEnvError(f"unknown environment {kind!r}; choose one of "
                              f"{', '.join(ENVS)}, a package's {ENTRY_POINT_GROUP} entry "
                              "point, or module:Class")
    return entry


def env_kind(text: str | None) -> str:
    """The kind `--env TEXT` names, as a checkpoint or results.json records it: a shipped
    or registered name in lower case, an entry point's name or `module:Class` as given
    (nothing imported yet). UnknownEnvError for none (the one-line message of every
    command's `--env`)."""
    text = (text or "kitchen").strip()
    env_entry(text)
    return text.lower() if text.lower() in ENVS else text


def default_scene(kind: str, kitchen: str = "test_kitchen") -> str:
    """What `reset` gets where no scene is given: the shipped kitchen `kitchen` for a
    shipped kind, "" for a user's adapter (its reset takes what it likes)."""
    return kitchen if kind in ENV_KINDS else ""


def env_class(kind: str) -> type[Environment]:
    """The adapter class of `kind`, imported now. UnknownEnvError for an unknown kind or
    a class that is no Environment; ImportError (with the extra to install, or the
    module's own error) when it cannot be imported."""
    entry = env_entry(kind)
    if entry.needs is not None:
        try:
            importlib.import_module(entry.needs)
        except ImportError:
            raise ImportError(f"the {kind} environment needs {entry.needs}: "
                              f"pip install 'cogagent[{entry.extra}]'") from None
    try:
        cls = load_entry(entry.entry_point)
    except ImportError as e:
        raise ImportError(f"cannot import the environment {entry.entry_point}: "
                          f"{type(e).__name__}: {e}") from None
    except AttributeError:
        raise UnknownEnvError(f"{entry.entry_point}: the module has no such class") from None
    if not (isinstance(cls, type) and issubclass(cls, Environment)):
        raise UnknownEnvError(f"{entry.entry_point} is not an environment adapter (a "
                              "subclass of cogagent.sim.types.Environment)")
    return cls


def open_env(kind: str = "kitchen", **kwargs: Any) -> Environment:
    """A fresh environment of `kind` (see env_entry); keyword arguments go to its
    constructor. Raises UnknownEnvError for an unknown kind, and ImportError (with the
    extra to install) when an optional simulator is missing."""
    return env_class(kind)(**kwargs)
