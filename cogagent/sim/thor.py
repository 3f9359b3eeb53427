"""AI2THOR adapter: the Environment protocol over `ai2thor.controller.Controller`.

The agent must not be able to tell this from the embedded kitchen (`kitchen.py`): same
observation shape, same id style (`Apple_1a2b3c4d`), same perception rule (large
receptacles known from the start; contents and objects only when perceived) and the same
error style. AI2THOR does not enforce two of the paper's rules (one object held, a knife
to slice), so the adapter does, before it sends anything to the simulator. Everything else
AI2THOR decides, and its `errorMessage` is passed on.

ai2thor is an optional extra (`pip install 'cogagent[ai2thor]'`) and is imported lazily.
"""

from __future__ import annotations

import ctypes.util
import hashlib
import os
from collections.abc import Callable, Mapping
from typing import Any

from . import action_checks as checks
from . import catalog
from .actions import ActionParseError, MotorAction, format_action, parse_action
from .kitchen import _IN_TYPES
from .types import (
    GRIPPER,
    VISIBILITY_M,
    Environment,
    ObjectView,
    Observation,
    Position,
    ReceptacleView,
    ResetOptions,
    StepResult,
    distance,
)
from .world_state import WorldState

INSTALL_HINT = (
    "ThorEnv needs the ai2thor package (pip install 'cogagent[ai2thor]') and its Unity "
    "simulator build, which ai2thor downloads on first use into ~/.ai2thor/releases "
    "(needs internet), plus an X display or, headless, a Vulkan driver (apt-get install "
    "libvulkan1) for ai2thor's CloudRendering platform."
)

IGNORED_TYPES = frozenset({"Floor"})
"""AI2THOR objects the robot is never told about (it cannot act on them)."""

MAX_TELEPORT_TRIES = 5
"""Interactable poses tried, nearest first, before `move to` gives up."""

ControllerFactory = Callable[..., Any]


class ThorUnavailableError(RuntimeError):
    """ai2thor or its simulator build cannot run here."""


def cog_id(thor_id: str, object_type: str) -> str:
    """A stable id in the paper's style: `Apple|+00.50|+00.90|-01.20` -> `Apple_` + 8 hex.
    AI2THOR ids carry coordinates that mean nothing to the agent and clutter prompts."""
    return f"{object_type}_{hashlib.sha256(thor_id.encode()).hexdigest()[:8]}"


def simulator_cached() -> bool:
    """Whether ai2thor is installed, its build for this version is on disk, and a display
    or Vulkan can show it: i.e. ThorEnv can start without downloading anything."""
    try:
        import ai2thor.build
    except ImportError:
        return False
    commit = ai2thor.build.COMMIT_ID
    releases = os.path.join(os.path.expanduser("~"), ".ai2thor", "releases")
    if not commit:
        return False
    has_vulkan = ctypes.util.find_library("vulkan") is not None
    for platform, usable in (("CloudRendering", has_vulkan),
                             ("Linux64", bool(os.environ.get("DISPLAY")))):
        if usable and os.path.isdir(os.path.join(releases, f"thor-{platform}-{commit}")):
            return True
    return False


def _default_factory(**kwargs: Any) -> Any:
    """Start the real simulator; turn ai2thor's misleading failures (e.g. "Invalid
    commit_id" when the build cannot be downloaded) into ThorUnavailableError."""
    try:
        import ai2thor.platform
        from ai2thor.controller import Controller
    except ImportError as e:
        raise ThorUnavailableError(f"ai2thor is not installed. {INSTALL_HINT}") from e
    if "platform" not in kwargs and not os.environ.get("DISPLAY"):
        kwargs["platform"] = ai2thor.platform.CloudRendering
    try:
        return Controller(**kwargs)
    except ValueError as e:
        if "not contained in build" in str(e):  # a bad scene name, not a missing build
            raise
        raise _unavailable(e) from e
    except Exception as e:  # ai2thor raises bare Exception for missing builds/drivers
        raise _unavailable(e) from e


def _unavailable(e: Exception) -> ThorUnavailableError:
    return ThorUnavailableError(
        "AI2THOR's simulator cannot start here: its build is missing and could not be "
        f"downloaded, or it has no display/Vulkan to run on. {INSTALL_HINT} "
        f"(ai2thor said: {str(e).strip()})"
    )


def _pos(d: Mapping[str, float]) -> Position:
    return (float(d["x"]), float(d["y"]), float(d["z"]))


class ThorEnv(Environment):
    """Implements the Environment protocol over an AI2THOR kitchen (`FloorPlan1`...).

    `controller_factory(**kwargs)` makes the controller; the default starts the real
    simulator, tests pass a fake that returns real `ai2thor.server.Event`s."""

    COPY_UNSUPPORTED = "its world is the state of AI2THOR's Unity process"

    def __init__(
        self,
        controller_factory: ControllerFactory | None = None,
        **controller_kwargs: Any,
    ) -> None:
        if controller_factory is None:
            try:
                import ai2thor.controller  # noqa: F401
            except ImportError as e:
                raise ThorUnavailableError(f"ai2thor is not installed. {INSTALL_HINT}") from e
            controller_factory = _default_factory
        self._factory = controller_factory
        self._kwargs: dict[str, Any] = {
            "visibilityDistance": VISIBILITY_M,
            "gridSize": 0.25,
            "width": 300,
            "height": 300,
            "renderDepthImage": False,
            "renderInstanceSegmentation": False,
            **controller_kwargs,
        }
        self.controller: Any = None
        self.scene: str | None = None
        self.location: str | None = None
        self.start_state: WorldState | None = None
        self.gripper: str | None = None
        self._meta: Mapping[str, Any] = {}
        self._objs: dict[str, Mapping[str, Any]] = {}
        self._recs: dict[str, Mapping[str, Any]] = {}
        self._smalls: dict[str, Mapping[str, Any]] = {}
        self._parent: dict[str, str] = {}
        self._to_thor: dict[str, str] = {}
        self._to_cog: dict[str, str] = {}
        self._sliced: dict[str, tuple[str, str]] = {}
        """Objects the robot sliced: cog id -> (type, parent), in case AI2THOR drops the
        whole object from its metadata once the slices exist."""

    # ----------------------------------------------------------------- episode
    def reset(self, scene: str, seed: int | None = None, *,
              options: ResetOptions | None = None) -> Observation:
        """Load an AI2THOR scene. With a seed, AI2THOR's InitialRandomSpawn shuffles the
        small objects (the paper shuffles initial locations per trial); no options."""
        self.reset_options(options)
        if self.controller is None:
            self.controller = self._factory(scene=scene, **self._kwargs)
            event = self.controller.last_event
        else:
            event = self.controller.reset(scene=scene)
        self._take(event)
        self.scene = scene
        self.location = None
        self._sliced = {}
        if seed is not None:
            event = self._send(
                "InitialRandomSpawn",
                randomSeed=seed,
                forceVisible=False,
                numPlacementAttempts=5,
                placeStationary=True,
            )
            if not event.metadata["lastActionSuccess"]:
                raise RuntimeError(
                    f"InitialRandomSpawn failed in {scene}: {event.metadata['errorMessage']}"
                )
        self.start_state = self.world_state()
        return self.observe()

    def close(self) -> None:
        """Stop the simulator process."""
        if self.controller is not None:
            self.controller.stop()
            self.controller = None

    # ------------------------------------------------------------- metadata
    def _send(self, action: str, **args: Any) -> Any:
        event = self.controller.step(action=action, **args)
        self._take(event)
        return event

    def _take(self, event: Any) -> None:
        """Keep the latest metadata and grow the two-way id map (never shrinks, so ids
        stay valid for objects that leave the scene, e.g. sliced ones)."""
        self._meta = event.metadata
        for o in self._meta["objects"]:
            tid = o["objectId"]
            if tid not in self._to_cog:
                cid = cog_id(tid, o["objectType"])
                self._to_cog[tid] = cid
                self._to_thor[cid] = tid
        self._objs = {
            self._to_cog[o["objectId"]]: o for o in self._meta["objects"]
        }
        self._recs = {
            cid: o for cid, o in self._objs.items() if o["objectType"] in catalog.RECEPTACLE_TYPES
        }
        self._smalls = {
            cid: o for cid, o in self._objs.items()
            if cid not in self._recs and o["objectType"] not in IGNORED_TYPES
            and (o["pickupable"] or o["openable"] or o["toggleable"] or o["sliceable"]
                 or o["receptacle"])
        }
        inv = self._meta.get("inventoryObjects") or []
        self.gripper = self._to_cog.get(inv[0]["objectId"]) if inv else None
        self._parent = {cid: self._parent_of(cid, o) for cid, o in self._smalls.items()}

    def _parent_of(self, cid: str, o: Mapping[str, Any]) -> str:
        """The innermost receptacle an object lies in/on (an apple on a plate on a
        countertop lies on the plate), or GRIPPER, or "" if on nothing known."""
        if cid == self.gripper or o.get("isPickedUp"):
            return GRIPPER
        parents = [self._to_cog[p] for p in (o.get("parentReceptacles") or [])
                   if p in self._to_cog]
        if not parents:  # older builds fill only the container's receptacleObjectIds
            tid = self._to_thor[cid]
            parents = [pid for pid, p in self._objs.items()
                       if tid in (p.get("receptacleObjectIds") or [])]
        for pid in parents:  # a small receptacle is nearer than the large one under it
            if pid in self._smalls:
                return pid
        return parents[0] if parents else ""

    # ------------------------------------------------------------- perception
    @property
    def position(self) -> Position:
        return _pos(self._meta["agent"]["position"])

    def _rec_visible(self, rid: str) -> bool:
        """Perceived: where the robot stands, or seen by AI2THOR within 1.6 m."""
        o = self._recs[rid]
        return rid == self.location or (bool(o["visible"]) and o["distance"] <= VISIBILITY_M)

    def _rec_accessible(self, rid: str) -> bool:
        o = self._recs[rid]
        return not o["openable"] or bool(o["isOpen"])

    def _top(self, cid: str) -> str:
        """The large receptacle (or GRIPPER, or "") an object ultimately lies in."""
        parent, seen = self._parent[cid], {cid}
        while parent in self._parent and parent not in seen:
            seen.add(parent)
            parent = self._parent[parent]
        return parent

    def _closed_above(self, cid: str) -> str | None:
        """The nearest closed container the object is shut in, if any."""
        parent, seen = self._parent[cid], {cid}
        while parent and parent not in seen:
            seen.add(parent)
            p = self._objs.get(parent)
            if p is None:
                return None
            if p["openable"] and not p["isOpen"]:
                return parent
            parent = self._parent.get(parent, "")
        return None

    def _obj_visible(self, cid: str) -> bool:
        """Held, or lying in/on a perceived receptacle with nothing closed around it; an
        object on no large receptacle (the floor) only if AI2THOR sees it within 1.6 m."""
        if cid not in self._smalls:
            return False
        top = self._top(cid)
        if top == GRIPPER:
            return True
        if self._closed_above(cid):
            return False
        if top in self._recs:
            return self._rec_visible(top)
        o = self._smalls[cid]
        return bool(o["visible"]) and o["distance"] <= VISIBILITY_M

    def _visible(self, ident: str) -> bool:
        return self._rec_visible(ident) if ident in self._recs else self._obj_visible(ident)

    def _contents(self, ident: str) -> tuple[str, ...]:
        return tuple(sorted(c for c, p in self._parent.items() if p == ident))

    def _is_sliced(self, cid: str) -> bool:
        o = self._objs.get(cid)
        return cid in self._sliced or bool(o and o["isSliced"])

    def observe(self) -> Observation:
        recs = []
        for rid in sorted(self._recs):
            o = self._recs[rid]
            vis = self._rec_visible(rid)
            openable = bool(o["openable"])
            recs.append(
                ReceptacleView(
                    id=rid,
                    type=o["objectType"],
                    position=_pos(o["position"]),
                    distance=round(float(o["distance"]), 2),
                    openable=openable,
                    visible=vis,
                    is_open=(bool(o["isOpen"]) if openable else None) if vis else None,
                    contents=self._contents(rid) if vis and self._rec_accessible(rid) else None,
                )
            )
        objs = []
        for cid in sorted(self._smalls):
            if not self._obj_visible(cid):
                continue
            o = self._smalls[cid]
            sliced = self._is_sliced(cid)
            objs.append(
                ObjectView(
                    id=cid,
                    type=o["objectType"],
                    parent=self._parent[cid],
                    pickupable=bool(o["pickupable"]) and not sliced,
                    receptacle=bool(o["receptacle"]),
                    openable=bool(o["openable"]),
                    is_open=bool(o["isOpen"]),
                    sliceable=bool(o["sliceable"]),
                    is_sliced=sliced,
                    toggleable=bool(o["toggleable"]),
                    is_toggled=bool(o["isToggled"]),
                    contents=self._contents(cid) if o["receptacle"] else (),
                )
            )
        return Observation(
            location=self.location,
            position=self.position,
            gripper=self.gripper,
            receptacles=tuple(recs),
            objects=tuple(objs),
        )

    # ---------------------------------------------------------------- actions
    def _resolve(self, ident: str | None) -> str | None:
        """Accept AI2THOR's own ids too, but always speak cogagent ids."""
        if ident is None:
            return None
        return self._to_cog.get(ident, ident)

    def _known(self, ident: str) -> bool:
        return ident in self._recs or ident in self._smalls

    def _not_visible(self, ident: str) -> str:
        if ident in self._smalls:
            closed = self._closed_above(ident)
            if closed and (closed not in self._recs or self._rec_visible(closed)):
                return f"{ident} is not visible: {closed} is closed"
        return f"{ident} is not visible from here (farther than {VISIBILITY_M} m)"

    def _check(self, a: MotorAction) -> str | None:
        """The reason the action fails before it reaches AI2THOR, or None. Mirrors
        KitchenSim's checks, including the two rules AI2THOR itself does not enforce
        (one object in the gripper, a knife to slice)."""
        if error := checks.unknown_id(a, self._known):
            return error
        t = a.target
        if a.verb == "move":
            return checks.move_error(a, self._recs, self.location)
        if not self._visible(t):
            return self._not_visible(t)
        o = self._objs[t]
        if a.verb in ("open", "close"):
            return checks.open_close_error(a, o["openable"], o["isOpen"])
        if t in self._recs:
            return checks.receptacle_error(a)
        if a.verb == "pickup":
            if error := checks.pickup_error(a, self.gripper):
                return error
            if not o["pickupable"] or self._is_sliced(t):
                return f"{t} is not pickupable"
            return None
        if a.verb == "put":
            r = a.receptacle or ""
            if error := checks.put_error(a, self.gripper):
                return error
            if not self._visible(r):
                return self._not_visible(r)
            ro = self._objs[r]
            if not ro["receptacle"]:
                return f"{r} is not a receptacle"
            if r == t or (r in self._smalls and self._top(r) == GRIPPER):
                return f"cannot put {t} into itself"
            if ro["openable"] and not ro["isOpen"]:
                return f"{r} is closed"
            return None
        if a.verb == "slice":
            if not o["sliceable"]:
                return f"{t} is not sliceable"
            if self._is_sliced(t):
                return f"{t} is already sliced"
            return checks.knife_error(a, self.gripper and self._objs[self.gripper]["objectType"])
        if a.verb in ("toggle_on", "toggle_off"):
            return checks.toggle_error(a, o["toggleable"], o["isToggled"])
        return f"unsupported action {a.verb}"

    def _translate(self, message: str) -> str:
        """AI2THOR's messages name its own ids; the agent only knows cogagent ids."""
        for tid in sorted(self._to_cog, key=len, reverse=True):
            if tid in message:
                message = message.replace(tid, self._to_cog[tid])
        return message

    def _failed(self, event: Any, what: str) -> str | None:
        if event.metadata["lastActionSuccess"]:
            return None
        message = event.metadata.get("errorMessage") or f"AI2THOR refused to {what}"
        return self._translate(str(message))

    def _move(self, rid: str) -> str | None:
        """Teleport to the interactable pose nearest the receptacle (then nearest the
        robot); AI2THOR has no `go to`, and a pose it offers is one it can act from."""
        tid = self._to_thor[rid]
        event = self._send("GetInteractablePoses", objectId=tid, standings=[True])
        if error := self._failed(event, f"find where {rid} can be reached from"):
            return error
        poses = list(event.metadata["actionReturn"] or [])
        if not poses:
            return f"{rid} cannot be reached: AI2THOR found no pose to interact with it from"
        target, here = _pos(self._recs[rid]["position"]), self.position
        poses.sort(key=lambda p: (distance(_pos(p), target), distance(_pos(p), here)))
        error = None
        for pose in poses[:MAX_TELEPORT_TRIES]:
            yaw = pose["rotation"]
            if isinstance(yaw, Mapping):  # some builds report the full rotation vector
                yaw = yaw["y"]
            event = self._send(
                "TeleportFull",
                position={"x": pose["x"], "y": pose["y"], "z": pose["z"]},
                rotation={"x": 0.0, "y": yaw, "z": 0.0},
                horizon=pose["horizon"],
                standing=pose.get("standing", True),
            )
            error = self._failed(event, f"move to {rid}")
            if error is None:
                self.location = rid
                return None
        return error

    def _apply(self, a: MotorAction) -> str | None:
        """Send the action to AI2THOR; its error, translated, or None on success."""
        t = a.target
        tid = self._to_thor[t]
        match a.verb:
            case "move":
                return self._move(t)
            case "open":
                event = self._send("OpenObject", objectId=tid, openness=1.0)
            case "close":
                event = self._send("CloseObject", objectId=tid)
            case "pickup":
                event = self._send("PickupObject", objectId=tid)
            case "put":
                # PutObject names the receptacle; the held object is implicit.
                event = self._send(
                    "PutObject", objectId=self._to_thor[a.receptacle or ""],
                    forceAction=False, placeStationary=True,
                )
            case "slice":
                parent = self._parent[t]
                event = self._send("SliceObject", objectId=tid)
                if event.metadata["lastActionSuccess"]:
                    self._sliced[t] = (catalog.type_of(t), parent)
            case "toggle_on":
                event = self._send("ToggleObjectOn", objectId=tid)
            case "toggle_off":
                event = self._send("ToggleObjectOff", objectId=tid)
            case _:
                return f"unsupported action {a.verb}"
        return self._failed(event, format_action(a))

    def step(self, action: str) -> StepResult:
        """Run one motor action; failures (ours or AI2THOR's) come back as a failed
        StepResult with the reason, never as an exception."""
        if self.controller is None:
            raise RuntimeError("call reset(scene) before step()")
        try:
            a = parse_action(action)
        except ActionParseError as e:
            return StepResult(self.observe(), False, str(e))
        a = MotorAction(a.verb, self._resolve(a.target) or "", self._resolve(a.receptacle))
        error = self._check(a)
        if error is None:
            try:
                error = self._apply(a)
            except ValueError as e:  # the controller raises on InvalidAction/-Argument
                error = self._translate(str(e))
                if getattr(self.controller, "last_event", None) is not None:
                    self._take(self.controller.last_event)
        return StepResult(self.observe(), error is None, error or "",
                          info={"thor_action": self._meta.get("lastAction")})

    def legal_actions(self) -> list[str]:
        """Every motor action that passes the adapter's checks now. Placements are also
        filtered by the catalog's table where it knows both types; AI2THOR has the last
        word on those."""
        if self.controller is None:
            return []
        cands = [MotorAction("move", r) for r in sorted(self._recs) if r != self.location]
        visible_recs = [r for r in sorted(self._recs) if self._rec_visible(r)]
        visible_objs = [o for o in sorted(self._smalls) if self._obj_visible(o)]
        for ident in visible_recs + visible_objs:
            cands += [MotorAction("open", ident), MotorAction("close", ident)]
        for oid in visible_objs:
            cands += [MotorAction("pickup", oid), MotorAction("slice", oid),
                      MotorAction("toggle_on", oid), MotorAction("toggle_off", oid)]
        if self.gripper:
            cands += [MotorAction("put", self.gripper, r) for r in visible_recs + visible_objs
                      if self._may_hold(r, self.gripper)]
        return [self._format(a) for a in cands if self._check(a) is None]

    def _may_hold(self, rid: str, oid: str) -> bool:
        rtype, otype = self._objs[rid]["objectType"], self._objs[oid]["objectType"]
        if rtype in catalog.ACCEPTS and otype in catalog.OBJECT_TYPES:
            return catalog.accepts(rtype, otype)
        return True

    def _format(self, a: MotorAction) -> str:
        if a.verb != "put":
            return format_action(a)
        rtype = self._objs[a.receptacle or ""]["objectType"]
        return format_action(a, "in" if rtype in _IN_TYPES else "on")

    # ------------------------------------------------------------ ground truth
    def world_state(self) -> WorldState:
        """Ground truth for goal checkers only; never handed to the agent."""
        objects = {cid: (o["objectType"], self._parent[cid], self._is_sliced(cid))
                   for cid, o in self._smalls.items()}
        for cid, (otype, parent) in self._sliced.items():
            objects.setdefault(cid, (otype, parent, True))
        receptacles = {rid: o["objectType"] for rid, o in self._recs.items()}
        for _, parent, _ in list(objects.values()):  # e.g. the floor: goal checkers look
            if parent and parent != GRIPPER and parent not in objects:  # parents up
                if parent in self._objs:
                    receptacles.setdefault(parent, self._objs[parent]["objectType"])
        return WorldState(
            receptacles=receptacles,
            objects=objects,
            gripper=self.gripper,
            visible=frozenset(c for c in self._smalls if self._obj_visible(c)),
        )



__all__ = ["ThorEnv", "ThorUnavailableError", "cog_id", "simulator_cached", "INSTALL_HINT"]
