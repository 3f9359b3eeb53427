"""What an environment tells the agent: perceptions only, never ground truth."""

from __future__ import annotations

import math
import random
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any, TypeVar

from .world_state import WorldState

GRIPPER = "RobotGripper"
"""Pseudo-receptacle id for the robot's gripper, as in the paper's prompts."""

VISIBILITY_M = 1.6
"""The robot perceives object labels and attributes within this distance (paper, Setup)."""

Position = tuple[float, float, float]


def distance(a: Position, b: Position) -> float:
    """Floor-plane distance in metres (AI2THOR's y axis is height)."""
    return math.hypot(a[0] - b[0], a[2] - b[2])


_T = TypeVar("_T")


def copy_fields(obj: _T) -> _T:
    """A new object of obj's class with the same field values: a deep copy of a thing
    whose fields are strings, numbers, flags or None, made without deepcopy's walk (the
    look-ahead copies the kitchen and the knowledge at every node it tries)."""
    new = object.__new__(type(obj))
    new.__dict__.update(obj.__dict__)
    return new


@dataclass(frozen=True)
class ReceptacleView:
    """A large receptacle. Its name, type and position are known from the start;
    `is_open` and `contents` are None unless the robot perceives it now."""

    id: str
    type: str
    position: Position
    distance: float
    openable: bool
    visible: bool
    is_open: bool | None = None
    contents: tuple[str, ...] | None = None


@dataclass(frozen=True)
class ObjectView:
    """An object the robot perceives now (within 1.6 m and not shut away), or holds.
    It carries no distance: a view changes only when the object does, not when the robot
    moves (the distance of a thing is the knowledge's `distance_to`, from positions), so
    with ~5,000 things in view a move re-makes and re-reads none of them."""

    id: str
    type: str
    parent: str
    """Receptacle or object id it lies in/on, or GRIPPER."""
    pickupable: bool = False
    receptacle: bool = False
    openable: bool = False
    is_open: bool = False
    sliceable: bool = False
    is_sliced: bool = False
    toggleable: bool = False
    is_toggled: bool = False
    contents: tuple[str, ...] = ()

    def __deepcopy__(self, memo: dict) -> ObjectView:
        """Immutable, so a copy is itself: a look-ahead's copies of the kitchen and of the
        knowledge share the views they keep, and the knowledge still knows them."""
        return self


@dataclass(frozen=True)
class Observation:
    """One perception: where the robot is, what it holds, what it can see."""

    location: str | None
    """Id of the receptacle the robot stands in front of, or None at the start."""
    position: Position
    gripper: str | None
    receptacles: tuple[ReceptacleView, ...]
    objects: tuple[ObjectView, ...]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def receptacle(self, rid: str) -> ReceptacleView | None:
        return next((r for r in self.receptacles if r.id == rid), None)

    def object(self, oid: str) -> ObjectView | None:
        return next((o for o in self.objects if o.id == oid), None)


@dataclass(frozen=True)
class StepResult:
    observation: Observation
    success: bool
    error: str = ""
    done: bool = False
    """True when the environment itself ended the episode (e.g. a lost TextWorld game)."""
    info: dict[str, Any] = field(default_factory=dict)


ResetOptions = Mapping[str, Any]
"""Per-adapter start settings for `reset` (the kitchen's `countertop_objects`)."""


class CopyUnsupported(NotImplementedError):
    """The adapter's world lives in another process (TextWorld's Frotz, AI2THOR's Unity),
    so it cannot be copied; the message says which and why."""


class Environment:
    """The one contract every simulator adapter implements (embedded kitchen, AI2THOR,
    TextWorld), and their base class: it owns what they share (the reset options an
    adapter takes, the seed that fixes a world, `copy`, `close` and the context manager)
    so that no adapter checks those itself. `sim.checker.check_env` tests an adapter
    against it. The agent engine never knows which one it talks to, and only goal
    checkers read `start_state` and `world_state()`:

        with open_env("textworld") as env:
            obs = env.reset("game.z8", seed=0)
    """

    OPTIONS: tuple[str, ...] = ()
    """The reset options this adapter takes (`reset_options` refuses any other)."""
    COPY_UNSUPPORTED = ""
    """Why this adapter cannot be copied ("" where `copy` is implemented)."""

    start_state: WorldState | None = None
    """Ground truth as the last reset left it (None before the first)."""

    def reset(self, scene: str, seed: int | None = None, *,
              options: ResetOptions | None = None) -> Observation:
        """Start an episode in `scene`; the same scene, seed and options give the same
        world. An option the adapter does not know is a ValueError (`reset_options`)."""
        raise NotImplementedError

    def step(self, action: str) -> StepResult:
        raise NotImplementedError

    def legal_actions(self) -> list[str]:
        """The motor actions that are possible now, in the paper's wording
        (`open Fridge_683c888d`), judged from what the robot perceives."""
        raise NotImplementedError

    def world_state(self) -> WorldState:
        """Ground truth now, for goal checkers only."""
        raise NotImplementedError

    def reset_options(self, options: ResetOptions | None) -> dict[str, Any]:
        """`options` as a dict, or a ValueError naming one this adapter does not take."""
        return check_options(options, self.OPTIONS)

    @staticmethod
    def seeded(seed: int | None) -> random.Random:
        """The generator a seeded reset shuffles with; no seed still means a fixed world
        (seed 0)."""
        return random.Random(0 if seed is None else seed)

    @property
    def copyable(self) -> bool:
        """Whether this adapter declares `copy` (the look-ahead asks before it searches)."""
        return type(self).copy is not Environment.copy

    def copy(self) -> Environment:
        """An independent copy of the world as it is now (the look-ahead tries options on
        copies); CopyUnsupported where the world lives in another process."""
        raise CopyUnsupported(f"{type(self).__name__} cannot be copied: "
                              f"{self.COPY_UNSUPPORTED or 'it declares no copy()'}")

    def close(self) -> None:
        """Stop the adapter's simulator process, if it has one; safe to call twice."""

    def __enter__(self) -> Environment:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def check_options(options: ResetOptions | None, known: tuple[str, ...] = ()) -> dict[str, Any]:
    """`options` as a dict, or a ValueError naming the first one not in `known`."""
    opts = dict(options or {})
    bad = sorted(set(opts) - set(known))
    if bad:
        raise ValueError(f"unknown reset option {bad[0]!r}"
                         + (f"; this environment takes {', '.join(known)}" if known
                            else "; this environment takes none"))
    return opts
