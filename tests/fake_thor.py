"""A fake AI2THOR controller for testing ThorEnv without the Unity build.

It answers `step(action=..., **args)` like `ai2thor.controller.Controller` does, with real
`ai2thor.server.Event` objects built from metadata dicts that carry every key of ai2thor
5.0's metadata schema (`ai2thor/tests/data/metadata-schema.json` in the ai2thor repository);
ai2thor's own tests fake the server the same way. The kitchen is small and FloorPlan-like;
only the semantics ThorEnv relies on are modelled: receptacleObjectIds/parentReceptacles,
isOpen, isSliced, isToggled, visible, distance, inventoryObjects, lastActionSuccess and
errorMessage, and errors raised as ValueError for invalid actions/arguments, as the real
controller does.
"""

from __future__ import annotations

import copy
import math
import random
from typing import Any

from ai2thor.server import Event

OBJECT_KEYS = (
    "ObjectTemperature", "axisAlignedBoundingBox", "breakable", "canBeUsedUp", "isColdSource",
    "isHeatSource", "canFillWithLiquid", "cookable", "dirtyable", "distance", "isBroken",
    "isCooked", "isDirty", "isFilledWithLiquid", "isMoving", "isOpen", "isPickedUp",
    "fillLiquid", "isSliced", "isToggled", "isUsedUp", "mass", "moveable", "name", "objectId",
    "objectOrientedBoundingBox", "objectType", "obstructed", "openable", "parentReceptacles",
    "pickupable", "position", "receptacle", "receptacleObjectIds", "rotation",
    "salientMaterials", "sliceable", "toggleable", "visible",
)
"""The required keys of an object in ai2thor 5.0's metadata schema."""

METADATA_KEYS = (
    "actionFloatReturn", "actionFloatsReturn", "actionIntReturn", "actionReturn",
    "actionStringsReturn", "actionVector3sReturn", "agent", "agentId", "cameraOrthSize",
    "cameraPosition", "collided", "collidedObjects", "colorBounds", "colors", "currentTime",
    "distances", "errorCode", "errorMessage", "flatSurfacesOnGrid", "fov", "heldObjectPose",
    "inventoryObjects", "isOpenableGrid", "isSceneAtRest", "lastAction", "lastActionSuccess",
    "normals", "objectIdsInBox", "objects", "sceneBounds", "sceneName", "screenHeight",
    "screenWidth", "segmentedObjectIds", "thirdPartyCameras", "visibleRange",
)
"""The required top-level keys of ai2thor 5.0's metadata schema."""

AGENT_Y = 0.9009991
SLICES = {"Apple": 3, "Tomato": 3, "Bread": 3, "Lettuce": 3, "Potato": 3, "Egg": 1}
PLACEMENT = {"StoveBurner": {"Pan", "Pot", "Kettle"}, "Toaster": {"BreadSliced"}}
"""AI2THOR refuses these placements ("No valid positions to place object found")."""


def _tid(otype: str, x: float, y: float, z: float) -> str:
    return f"{otype}|{x:+06.2f}|{y:+06.2f}|{z:+06.2f}"


def _v(x: float, y: float, z: float) -> dict[str, float]:
    return {"x": x, "y": y, "z": z}


def make_object(otype: str, pos: tuple[float, float, float], **props: Any) -> dict[str, Any]:
    """An object metadata dict with every key ai2thor 5.0 reports."""
    x, y, z = pos
    o: dict[str, Any] = {
        "name": f"{otype}_{abs(hash((otype, pos))) % 10**8:08d}",
        "position": _v(x, y, z),
        "rotation": _v(0.0, 0.0, 0.0),
        "visible": False,
        "obstructed": False,
        "receptacle": False,
        "toggleable": False,
        "isToggled": False,
        "breakable": False,
        "isBroken": False,
        "canFillWithLiquid": False,
        "fillLiquid": None,
        "isFilledWithLiquid": False,
        "dirtyable": False,
        "isDirty": False,
        "canBeUsedUp": False,
        "isUsedUp": False,
        "cookable": False,
        "isCooked": False,
        "ObjectTemperature": "RoomTemp",
        "isHeatSource": False,
        "isColdSource": False,
        "sliceable": False,
        "isSliced": False,
        "openable": False,
        "isOpen": False,
        "pickupable": False,
        "isPickedUp": False,
        "moveable": False,
        "mass": 0.0,
        "salientMaterials": None,
        "receptacleObjectIds": None,
        "distance": 0.0,
        "objectType": otype,
        "objectId": _tid(otype, x, y, z),
        "parentReceptacles": None,
        "isMoving": False,
        "axisAlignedBoundingBox": {
            "cornerPoints": [[x, y, z]] * 8, "center": _v(x, y, z), "size": _v(0.1, 0.1, 0.1),
        },
        "objectOrientedBoundingBox": None,
    }
    o.update(props)
    return o


def _rec(otype: str, pos: tuple[float, float, float], openable: bool = False) -> dict[str, Any]:
    return make_object(otype, pos, receptacle=True, openable=openable, receptacleObjectIds=[])


def _small(otype: str, pos: tuple[float, float, float], **props: Any) -> dict[str, Any]:
    return make_object(otype, pos, pickupable=True, moveable=False, mass=0.2,
                       salientMaterials=["Food"], **props)


def kitchen() -> tuple[list[dict[str, Any]], dict[str, str]]:
    """FloorPlan-like kitchen: (objects, {small object id: receptacle id it lies in})."""
    c1 = _rec("CounterTop", (-1.0, 0.95, 1.0))
    c2 = _rec("CounterTop", (1.5, 0.95, -1.5))
    fridge = _rec("Fridge", (-2.0, 0.0, -1.5), openable=True)
    drawer = _rec("Drawer", (1.5, 0.8, -1.2), openable=True)
    cabinet = _rec("Cabinet", (-1.0, 2.0, 1.3), openable=True)
    sink = _rec("SinkBasin", (2.5, 0.9, 1.0))
    stove = _rec("StoveBurner", (0.0, 0.95, 2.5))
    floor = _rec("Floor", (0.0, 0.0, 0.0))
    faucet = make_object("Faucet", (2.5, 1.1, 1.2), toggleable=True)
    window = make_object("Window", (0.0, 1.5, -3.0))
    apple = _small("Apple", (-2.0, 0.5, -1.5), sliceable=True)
    knife = _small("Knife", (1.5, 0.8, -1.2))
    mug = _small("Mug", (-1.0, 1.0, 1.0), receptacle=True, receptacleObjectIds=[])
    plate = _small("Plate", (-0.8, 1.0, 1.0), receptacle=True, receptacleObjectIds=[])
    tomato = _small("Tomato", (-0.8, 1.05, 1.0), sliceable=True)
    bread = _small("Bread", (1.4, 1.0, -1.5), sliceable=True)
    pan = _small("Pan", (0.0, 1.0, 2.5), receptacle=True, receptacleObjectIds=[])
    salt = _small("SaltShaker", (-1.0, 2.0, 1.3))
    sponge = _small("DishSponge", (0.5, 0.0, 0.5))
    objects = [c1, c2, fridge, drawer, cabinet, sink, stove, floor, faucet, window,
               apple, knife, mug, plate, tomato, bread, pan, salt, sponge]
    placed = {
        apple["objectId"]: fridge["objectId"],
        knife["objectId"]: drawer["objectId"],
        mug["objectId"]: c1["objectId"],
        plate["objectId"]: c1["objectId"],
        tomato["objectId"]: plate["objectId"],
        bread["objectId"]: c2["objectId"],
        pan["objectId"]: stove["objectId"],
        salt["objectId"]: cabinet["objectId"],
        sponge["objectId"]: floor["objectId"],
    }
    return objects, placed


class _Refused(Exception):
    """Raised by a handler that cannot act: `step` returns its failed event."""

    def __init__(self, event: Event) -> None:
        super().__init__(event.metadata["errorMessage"])
        self.event = event


class FakeController:
    """Stands in for `ai2thor.controller.Controller` (what ThorEnv calls of it)."""

    def __init__(self, scene: str = "FloorPlan1", visibilityDistance: float = 1.5,
                 keep_sliced_original: bool = True, **init: Any) -> None:
        self.init = dict(init, scene=scene, visibilityDistance=visibilityDistance)
        self.visibility = visibilityDistance
        self.keep_sliced_original = keep_sliced_original
        self.calls: list[tuple[str, dict[str, Any]]] = []
        self.blocked: set[tuple[float, float]] = set()
        """Floor positions where TeleportFull fails (as if something were in the way)."""
        self.occluded: set[str] = set()
        """Object ids the camera cannot see (hidden behind something)."""
        self.stopped = False
        self.last_event = self.reset(scene)

    # ----------------------------------------------------------------- world
    def reset(self, scene: str | None = None, **_: Any) -> Event:
        self.scene = scene or self.init["scene"]
        objs, placed = kitchen()
        self.objects: dict[str, dict[str, Any]] = {o["objectId"]: o for o in objs}
        self.parent: dict[str, str] = dict(placed)
        self.held: str | None = None
        self.agent = {"x": 0.3, "y": AGENT_Y, "z": 0.0}
        self.rotation = 0.0
        self.horizon = 0.0
        self.last_event = self._event("Initialize", True)
        return self.last_event

    def stop(self) -> None:
        self.stopped = True

    def _chain(self, oid: str) -> list[str]:
        """Receptacles around an object, innermost first."""
        out, p = [], self.parent.get(oid)
        while p is not None and p not in out:
            out.append(p)
            p = self.parent.get(p)
        return out

    def _distance(self, o: dict[str, Any]) -> float:
        p = o["position"]
        return math.hypot(p["x"] - self.agent["x"], p["z"] - self.agent["z"])

    def _visible(self, oid: str) -> bool:
        if oid == self.held:
            return True
        o = self.objects[oid]
        if oid in self.occluded or self._distance(o) > self.visibility:
            return False
        return not any(self.objects[p]["openable"] and not self.objects[p]["isOpen"]
                       for p in self._chain(oid))

    def _event(self, action: str, success: bool, error: str = "", code: str | None = None,
               ret: Any = None) -> Event:
        objects = []
        for oid, o in self.objects.items():
            o = copy.deepcopy(o)
            o["distance"] = round(self._distance(o), 4)
            o["visible"] = self._visible(oid)
            o["isPickedUp"] = oid == self.held
            chain = self._chain(oid)
            o["parentReceptacles"] = chain or None
            if o["receptacle"]:
                o["receptacleObjectIds"] = [c for c in self.objects if oid in self._chain(c)]
            objects.append(o)
        inv = [{"objectId": self.held, "objectType": self.objects[self.held]["objectType"]}] \
            if self.held else []
        zero = _v(0.0, 0.0, 0.0)
        metadata: dict[str, Any] = {
            "objects": objects,
            "isSceneAtRest": True,
            "agent": {
                "name": "agent", "position": dict(self.agent),
                "rotation": _v(0.0, self.rotation, 0.0), "cameraHorizon": self.horizon,
                "isStanding": True, "inHighFrictionArea": False,
            },
            "heldObjectPose": {"position": zero, "rotation": zero, "localPosition": zero,
                               "localRotation": zero},
            "fov": 90.0,
            "cameraPosition": _v(self.agent["x"], self.agent["y"] + 0.675, self.agent["z"]),
            "cameraOrthSize": 1.5,
            "thirdPartyCameras": [],
            "collided": False,
            "collidedObjects": [],
            "inventoryObjects": inv,
            "sceneName": self.scene,
            "lastAction": action,
            "errorMessage": error,
            "errorCode": code,
            "lastActionSuccess": success,
            "screenWidth": 300,
            "screenHeight": 300,
            "agentId": 0,
            "colors": None,
            "colorBounds": None,
            "flatSurfacesOnGrid": [],
            "distances": [],
            "normals": [],
            "isOpenableGrid": [],
            "segmentedObjectIds": [],
            "objectIdsInBox": [],
            "actionIntReturn": 0,
            "actionFloatReturn": 0.0,
            "actionStringsReturn": [],
            "actionFloatsReturn": [],
            "actionVector3sReturn": [],
            "visibleRange": None,
            "actionReturn": ret,
            "currentTime": 0.0,
            "sceneBounds": {"cornerPoints": [[-3.0, 0.0, -3.0], [3.0, 3.0, 3.0]],
                            "center": _v(0.0, 1.5, 0.0), "size": _v(6.0, 3.0, 6.0)},
        }
        return Event(metadata)

    # --------------------------------------------------------------- actions
    def step(self, action: str | dict[str, Any] | None = None, **args: Any) -> Event:
        if isinstance(action, dict):
            args = {**action, **args}
            action = args.pop("action")
        assert isinstance(action, str)
        self.calls.append((action, dict(args)))
        handler = getattr(self, f"_do_{action}", None)
        if handler is None:
            event = self._event(action, False, f"Invalid action: {action}", "InvalidAction")
        else:
            try:
                event = handler(**args)
            except _Refused as refused:
                event = refused.event
        self.last_event = event
        code = event.metadata["errorCode"]
        if not event.metadata["lastActionSuccess"] and code in (
            "InvalidAction", "MissingArguments", "AmbiguousAction", "InvalidArgument"
        ):
            raise ValueError(event.metadata["errorMessage"])  # as Controller.step does
        return event

    def _fail(self, action: str, error: str) -> Event:
        return self._event(action, False, error)

    def _target(self, action: str, objectId: str | None) -> dict[str, Any]:
        """The object an action names; if there is none it can act on, _Refused with the
        failed event AI2THOR returns."""
        if objectId is None:
            raise _Refused(self._event(action, False, f"{action} requires objectId",
                                       "MissingArguments"))
        if objectId not in self.objects:
            raise _Refused(self._fail(action, f"Object ID {objectId} appears to be invalid."))
        if not self._visible(objectId):
            raise _Refused(self._fail(
                action, f"{objectId} is not interactable and (perhaps it is occluded by something)."
            ))
        return self.objects[objectId]

    def _do_GetInteractablePoses(self, objectId: str, standings: list[bool] | None = None,
                                 **_: Any) -> Event:
        if objectId not in self.objects:
            return self._fail("GetInteractablePoses",
                              f"Object ID {objectId} appears to be invalid.")
        p = self.objects[objectId]["position"]
        poses = [
            {"x": p["x"] + dx, "y": AGENT_Y, "z": p["z"], "rotation": rot, "horizon": 30.0,
             "standing": True}
            for dx, rot in ((1.25, 270.0), (-0.75, 90.0), (0.75, 270.0))
        ]
        return self._event("GetInteractablePoses", True, ret=poses)

    def _do_TeleportFull(self, position: dict[str, float] | None = None,
                         rotation: dict[str, float] | None = None, horizon: float | None = None,
                         standing: bool | None = None, forceAction: bool = False,
                         **extra: Any) -> Event:
        if extra:
            return self._event("TeleportFull", False, f"Unexpected arguments {sorted(extra)}",
                               "InvalidArgument")
        if (position is None or rotation is None or horizon is None or standing is None
                or not {"x", "y", "z"} <= set(position) or "y" not in rotation):
            return self._event("TeleportFull", False,
                               "TeleportFull requires position, rotation, horizon, standing",
                               "MissingArguments")
        if (round(position["x"], 2), round(position["z"], 2)) in self.blocked:
            return self._fail("TeleportFull", "Teleport failed: agent would collide")
        self.agent = {"x": position["x"], "y": position["y"], "z": position["z"]}
        self.rotation, self.horizon = rotation["y"], horizon
        return self._event("TeleportFull", True)

    def _do_OpenObject(self, objectId: str | None = None, openness: float = 1.0,
                       forceAction: bool = False) -> Event:
        return self._open("OpenObject", objectId, True)

    def _do_CloseObject(self, objectId: str | None = None, forceAction: bool = False) -> Event:
        return self._open("CloseObject", objectId, False)

    def _open(self, action: str, objectId: str | None, is_open: bool) -> Event:
        o = self._target(action, objectId)
        if not o["openable"]:
            return self._fail(action, f"{objectId} is not an Openable object")
        o["isOpen"] = is_open
        return self._event(action, True)

    def _do_PickupObject(self, objectId: str | None = None, forceAction: bool = False,
                         manualInteract: bool = False) -> Event:
        o = self._target("PickupObject", objectId)
        if self.held is not None:
            return self._fail("PickupObject", "Agent hand must be empty to pick up an object.")
        if not o["pickupable"]:
            return self._fail("PickupObject", f"{objectId} must have the property CanPickup "
                                              "to be picked up.")
        self.held = objectId
        self.parent.pop(objectId, None)
        return self._event("PickupObject", True)

    def _do_PutObject(self, objectId: str | None = None, forceAction: bool = False,
                      placeStationary: bool = True) -> Event:
        r = self._target("PutObject", objectId)
        if self.held is None:
            return self._fail("PutObject", "No Object held")
        if not r["receptacle"]:
            return self._fail("PutObject", f"{objectId} is not a Receptacle")
        if r["openable"] and not r["isOpen"]:
            return self._fail("PutObject", f"{objectId} must be open to put objects in it")
        allowed = PLACEMENT.get(r["objectType"])
        if allowed is not None and self.objects[self.held]["objectType"] not in allowed:
            return self._fail("PutObject", "No valid positions to place object found")
        self.parent[self.held] = objectId
        self.objects[self.held]["position"] = dict(r["position"])
        self.held = None
        return self._event("PutObject", True)

    def _do_SliceObject(self, objectId: str | None = None, forceAction: bool = False) -> Event:
        o = self._target("SliceObject", objectId)
        if not o["sliceable"]:
            return self._fail("SliceObject", f"{objectId} is not sliceable")
        if o["isSliced"]:
            return self._fail("SliceObject", f"{objectId} is already sliced")
        # AI2THOR does not check what the agent holds: the adapter must.
        otype = o["objectType"]
        stype = "EggCracked" if otype == "Egg" else f"{otype}Sliced"
        p = o["position"]
        for i in range(SLICES.get(otype, 2)):
            sid = f"{objectId}|{stype}_{i}"
            self.objects[sid] = _small(stype, (p["x"], p["y"], p["z"]), objectId=sid)
            if objectId in self.parent:
                self.parent[sid] = self.parent[objectId]
        o["isSliced"] = True
        o["pickupable"] = False
        if not self.keep_sliced_original:
            del self.objects[objectId]
            self.parent.pop(objectId, None)
        return self._event("SliceObject", True)

    def _do_ToggleObjectOn(self, objectId: str | None = None, forceAction: bool = False) -> Event:
        return self._toggle("ToggleObjectOn", objectId, True)

    def _do_ToggleObjectOff(self, objectId: str | None = None, forceAction: bool = False) -> Event:
        return self._toggle("ToggleObjectOff", objectId, False)

    def _toggle(self, action: str, objectId: str | None, on: bool) -> Event:
        o = self._target(action, objectId)
        if not o["toggleable"]:
            return self._fail(action, f"{objectId} is not toggleable")
        if o["isToggled"] == on:
            return self._fail(action, f"can't toggle object {'on' if on else 'off'} if it's "
                                      f"already {'on' if on else 'off'}!")
        o["isToggled"] = on
        return self._event(action, True)

    def _do_InitialRandomSpawn(self, randomSeed: int = 0, forceVisible: bool = False,
                               numPlacementAttempts: int = 5, placeStationary: bool = True,
                               **_: Any) -> Event:
        """Move every pickupable object onto a random countertop, drawer, cabinet or
        fridge, the same for the same seed."""
        rng = random.Random(randomSeed)
        places = sorted(oid for oid, o in self.objects.items()
                        if o["objectType"] in ("CounterTop", "Drawer", "Cabinet", "Fridge"))
        for oid in sorted(self.objects):
            o = self.objects[oid]
            if o["pickupable"] and oid != self.held:
                rid = rng.choice(places)
                self.parent[oid] = rid
                o["position"] = dict(self.objects[rid]["position"])
        return self._event("InitialRandomSpawn", True)


def factory(**overrides: Any) -> Any:
    """A controller_factory for ThorEnv that remembers the controllers it made."""
    made: list[FakeController] = []

    def make(**kwargs: Any) -> FakeController:
        c = FakeController(**{**kwargs, **overrides})
        made.append(c)
        return c

    make.made = made  # type: ignore[attr-defined]
    return make
