"""Kitchens are data files. This module reads and validates them.

Format (JSON), documented in `cogagent/sim/scenes/README.md`:

    {
      "name": "train_kitchen",
      "description": "...",
      "robot_start": [x, y, z],
      "receptacles": [{"id": "Fridge_683c888d", "type": "Fridge", "position": [x, y, z]}],
      "objects": [{"id": "Apple_969aaa5d", "type": "Apple", "in": "Fridge_683c888d",
                   "isToggled": false, "isOpen": false}],
      "open": ["Cabinet_2fee59ce"]
    }
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from ..userfile import UserFileError, finite, read_json, shown
from . import catalog

ID_RE = re.compile(r"[A-Z][A-Za-z]*_[0-9a-f]{8}")


class SceneError(ValueError):
    """A kitchen file is malformed; the message names the file, the field and the problem."""


@dataclass(frozen=True)
class ReceptacleSpec:
    id: str
    type: str
    position: tuple[float, float, float]


@dataclass(frozen=True)
class ObjectSpec:
    id: str
    type: str
    parent: str
    is_toggled: bool = False
    is_open: bool = False


@dataclass(frozen=True)
class Scene:
    name: str
    description: str
    robot_start: tuple[float, float, float]
    receptacles: tuple[ReceptacleSpec, ...]
    objects: tuple[ObjectSpec, ...]
    open: frozenset[str] = field(default_factory=frozenset)
    path: str = ""


def _fail(path: str, where: str, problem: str) -> SceneError:
    return SceneError(f"{path}: {where}: {problem}")


MAX_COORDINATE = 1e6
"""The largest coordinate in metres (a kitchen is a few metres across): past it distances
lose their precision, and a 4,000-digit one overflowed a float."""


def _position(path: str, where: str, value: Any) -> tuple[float, float, float]:
    xyz = [finite(v) for v in value] if isinstance(value, list) and len(value) == 3 else []
    if not xyz or any(v is None or abs(v) > MAX_COORDINATE for v in xyz):
        raise _fail(path, where, f"must be a list of three numbers [x, y, z] (metres, at "
                    f"most {MAX_COORDINATE:g} from 0), got {shown(value)}")
    return (xyz[0], xyz[1], xyz[2])  # type: ignore[return-value]


def _str(path: str, where: str, entry: dict[str, Any], key: str) -> str:
    if key not in entry:
        raise _fail(path, where, f"missing field {key!r}")
    value = entry[key]
    if not isinstance(value, str) or not value:
        raise _fail(path, f"{where}.{key}", f"must be a non-empty string, got {value!r}")
    return value


_RECEPTACLE_FIELDS = {"id", "type", "position"}
_OBJECT_FIELDS = {"id", "type", "in", "isToggled", "isOpen"}


def _id_and_type(path: str, where: str, entry: Any, fields: set[str]) -> tuple[str, str]:
    """An entry's id and type, once it is known to be an object of known fields only."""
    if not isinstance(entry, dict):
        raise _fail(path, where, "must be an object")
    _only_fields(path, where, entry, fields)
    return _str(path, where, entry, "id"), _str(path, where, entry, "type")


def _only_fields(path: str, where: str, entry: dict[str, Any], known: set[str]) -> None:
    """A misspelt field would otherwise be silently ignored."""
    for key in entry:
        if key not in known:
            raise _fail(path, f"{where}.{key}", f"unknown field (expected one of {sorted(known)})")


def parse_scene(data: Any, path: str = "<scene>") -> Scene:
    """Validate a decoded kitchen file and return the Scene it describes."""
    if not isinstance(data, dict):
        raise _fail(path, "top level", "must be a JSON object")
    known = {"name", "description", "robot_start", "receptacles", "objects", "open"}
    for key in data:
        if key not in known:
            raise _fail(path, key, f"unknown field (expected one of {sorted(known)})")
    name = _str(path, "top level", data, "name")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise _fail(path, "description", f"must be a string, got {description!r}")
    robot_start = _position(path, "robot_start", data.get("robot_start", [0, 0.9, 0]))

    recs = data.get("receptacles")
    if not isinstance(recs, list) or not recs:
        raise _fail(path, "receptacles", "must be a non-empty list")
    ids: set[str] = set()
    receptacles = []
    for i, entry in enumerate(recs):
        where = f"receptacles[{i}]"
        rid, rtype = _id_and_type(path, where, entry, _RECEPTACLE_FIELDS)
        if rtype not in catalog.RECEPTACLE_TYPES:
            raise _fail(path, f"{where}.type", f"unknown receptacle type {rtype!r} "
                        f"(known: {', '.join(sorted(catalog.RECEPTACLE_TYPES))})")
        _check_id(path, f"{where}.id", rid, rtype, ids)
        if "position" not in entry:
            raise _fail(path, where, "missing field 'position'")
        receptacles.append(ReceptacleSpec(rid, rtype, _position(path, f"{where}.position",
                                                                 entry.get("position"))))

    objs = data.get("objects", [])
    if not isinstance(objs, list):
        raise _fail(path, "objects", "must be a list")
    objects = []
    rec_ids = {r.id for r in receptacles}
    obj_types = {}
    for i, entry in enumerate(objs):
        where = f"objects[{i}]"
        oid, otype = _id_and_type(path, where, entry, _OBJECT_FIELDS)
        if otype not in catalog.OBJECT_TYPES:
            raise _fail(path, f"{where}.type", f"unknown object type {otype!r}")
        _check_id(path, f"{where}.id", oid, otype, ids)
        parent = _str(path, where, entry, "in")
        props = catalog.OBJECT_TYPES[otype]
        for flag, able in (("isToggled", props.toggleable), ("isOpen", props.openable)):
            if flag in entry and not isinstance(entry[flag], bool):
                raise _fail(path, f"{where}.{flag}", "must be true or false")
            if entry.get(flag) and not able:
                raise _fail(path, f"{where}.{flag}", f"a {otype} cannot be {flag[2:].lower()}")
        obj_types[oid] = otype
        objects.append(ObjectSpec(oid, otype, parent, bool(entry.get("isToggled", False)),
                                  bool(entry.get("isOpen", False))))
    for i, o in enumerate(objects):
        where = f"objects[{i}].in"
        if o.parent in rec_ids:
            ptype = next(r.type for r in receptacles if r.id == o.parent)
        elif o.parent in obj_types and catalog.OBJECT_TYPES[obj_types[o.parent]].receptacle:
            ptype = obj_types[o.parent]
        else:
            raise _fail(path, where, f"{o.parent!r} is not a receptacle of this kitchen")
        if catalog.OBJECT_TYPES[o.type].pickupable and not catalog.accepts(ptype, o.type):
            raise _fail(path, where, f"{o.parent!r} cannot hold {o.id!r}: a {ptype} "
                        f"refuses {o.type} objects")

    opened = data.get("open", [])
    if not isinstance(opened, list) or not all(isinstance(x, str) for x in opened):
        raise _fail(path, "open", "must be a list of receptacle ids")
    for x in opened:
        if x not in rec_ids or not catalog.RECEPTACLE_TYPES[next(r.type for r in receptacles
                                                                 if r.id == x)]:
            raise _fail(path, "open", f"{x!r} is not an openable receptacle of this kitchen")
    return Scene(name, str(description), robot_start, tuple(receptacles), tuple(objects),
                 frozenset(opened), path)


def _check_id(path: str, where: str, value: str, type_: str, seen: set[str]) -> None:
    if not ID_RE.fullmatch(value) or catalog.type_of(value) != type_:
        raise _fail(path, where, f"id {value!r} must look like '{type_}_1a2b3c4d' "
                    "(the type, an underscore, eight hex digits)")
    if value in seen:
        raise _fail(path, where, f"duplicate id {value!r}")
    seen.add(value)


def load_scene_file(path: str | Path) -> Scene:
    p = Path(path)
    try:
        data = read_json(p, "kitchen file")
    except UserFileError as e:
        raise SceneError(str(e)) from None
    return parse_scene(data, str(p))


def shipped_scenes() -> dict[str, Path]:
    """The kitchens installed with the package, by name (file stem)."""
    root = resources.files("cogagent.sim.scenes")
    return {
        Path(str(f)).stem: Path(str(f))
        for f in root.iterdir()
        if str(f).endswith(".json")
    }


def load_scene(name_or_path: str) -> Scene:
    """A shipped kitchen by name, or any kitchen file by path."""
    scenes = shipped_scenes()
    if name_or_path in scenes:
        return load_scene_file(scenes[name_or_path])
    if name_or_path.endswith(".json") or "/" in name_or_path:
        return load_scene_file(name_or_path)
    raise SceneError(f"unknown scene {name_or_path!r}; shipped scenes: "
                     f"{', '.join(sorted(scenes))} (or give a path to a .json kitchen file)")
