"""Environment knowledge: what the robot has perceived, built only from observations.

Exploration levels (our reading of the paper's prompt example): a receptacle is
*explored* once its contents have been seen, and *fully explored* once they have been
seen while the robot stood in front of it. Objects keep their last seen place; when a
receptacle is seen again without an object that was in it, that object's place becomes
unknown.
"""

from __future__ import annotations

from bisect import insort
from copy import deepcopy
from dataclasses import dataclass, field
from itertools import compress
from operator import attrgetter, is_not

from ..sim.types import GRIPPER, ObjectView, Observation, Position, copy_fields, distance

UNEXPLORED, EXPLORED, FULLY_EXPLORED = 0, 1, 2
_ID = attrgetter("id")
_LEVEL_TEXT = {UNEXPLORED: "has not been explored", EXPLORED: "has been explored",
               FULLY_EXPLORED: "has been fully explored"}


@dataclass
class ReceptacleKnowledge:
    id: str
    type: str
    position: Position
    openable: bool
    is_open: bool | None = None
    explored: int = UNEXPLORED
    contents: set[str] = field(default_factory=set)

    def __deepcopy__(self, memo: dict) -> ReceptacleKnowledge:
        new = copy_fields(self)
        new.contents = set(self.contents)  # the one field that is not immutable
        return new


@dataclass
class ObjectKnowledge:
    id: str
    type: str
    location: str | None
    """Receptacle or object id it was last seen in/on, GRIPPER, or None (unknown)."""
    pickupable: bool = False
    receptacle: bool = False
    openable: bool = False
    is_open: bool = False
    sliceable: bool = False
    is_sliced: bool = False
    toggleable: bool = False
    is_toggled: bool = False
    visible: bool = False

    def __deepcopy__(self, memo: dict) -> ObjectKnowledge:
        return copy_fields(self)


class EnvironmentKnowledge:
    """What the robot knows. It changes only through update() (code that writes to it
    directly, as tests building a situation do, does so before asking anything of it):
    the indexes below are kept up to date by update() alone, so that with ~5,000 things
    known a step costs what it changed, not passes over every known thing."""

    def __init__(self) -> None:
        self.receptacles: dict[str, ReceptacleKnowledge] = {}
        self.objects: dict[str, ObjectKnowledge] = {}
        self.location: str | None = None
        self.position: Position = (0.0, 0.0, 0.0)
        self.gripper: str | None = None
        self._applied: dict[str, ObjectView] = {}
        """Per object, the view it was last updated from, while its knowledge (place and
        attributes) still says what that view said."""
        self._shown: set[str] | None = None
        """The objects the last update saw; None before the first (or after
        knowledge_from_dict): any object's `visible` may then be stale."""
        self._contents_seen: dict[str, tuple[str, ...]] = {}
        """Per receptacle, the contents listing it was last updated from."""
        self._index: _Index | None = None
        """Objects by place and type (built when first asked for, then kept)."""
        self._keys: _Keys | None = None
        """The state key's parts (built when first asked for, then kept)."""

    def __getstate__(self) -> dict:
        """A copy (the look-ahead copies the knowledge at every node) rebuilds the
        indexes it asks for rather than copying ~5,000 entries it may never read."""
        return {**self.__dict__, "_index": None, "_keys": None}

    def update(self, obs: Observation) -> None:
        """Take in an observation. A view that is the very object an object's knowledge
        was last updated from (the kitchen keeps each object's view until a step changes
        it) is skipped: what it set is still there, so with ~5,000 things in view a step
        costs what it changed, not a pass over every view's attributes."""
        ids = list(map(_ID, obs.objects))
        shown = set(ids)
        hidden = self.objects.keys() if self._shown is None else self._shown - shown
        for oid in hidden:
            if (o := self.objects.get(oid)) is not None:
                o.visible = False
        self.location = obs.location
        self.position = obs.position
        self.gripper = obs.gripper
        for r in obs.receptacles:
            k = self.receptacles.get(r.id)
            if k is None:
                k = self.receptacles[r.id] = ReceptacleKnowledge(r.id, r.type, r.position,
                                                                 r.openable)
                self._index = None  # what lies in it now lies in a known thing
                self._changed_receptacle(r.id)
            if r.is_open is not None and k.is_open != r.is_open:
                k.is_open = r.is_open
                self._changed_receptacle(r.id)
            if r.contents is not None:
                level = max(k.explored, FULLY_EXPLORED if obs.location == r.id else EXPLORED)
                if r.contents is self._contents_seen.get(r.id) and level == k.explored:
                    continue  # the very listing taken in last time (a countertop's 2,500)
                self._contents_seen[r.id] = r.contents
                now = set(r.contents)
                if now != k.contents or level != k.explored:
                    self._forget_missing(r.id, k.contents, now)
                    k.contents, k.explored = now, level
                    self._changed_receptacle(r.id)
        applied, objects = self._applied, self.objects
        lasts = list(map(applied.get, ids))
        changed = map(is_not, obs.objects, lasts)  # in C: most views are the last ones
        for v in compress(obs.objects, changed):
            k2 = objects.get(v.id)
            if k2 is None:
                k2 = self.objects[v.id] = ObjectKnowledge(v.id, v.type, None)
                if self._index is not None:
                    self._index.add(self, k2)
            if (k2.location, k2.is_open, k2.is_sliced, k2.is_toggled) != (
                    v.parent, v.is_open, v.is_sliced, v.is_toggled):  # the state key's part
                self._place(k2, v.parent)
                k2.is_open, k2.is_sliced, k2.is_toggled = v.is_open, v.is_sliced, v.is_toggled
                self._changed_object(v.id)
            k2.pickupable, k2.receptacle, k2.openable = v.pickupable, v.receptacle, v.openable
            k2.sliceable, k2.toggleable = v.sliceable, v.toggleable
            applied[v.id] = v
            if v.receptacle:
                self._forget_missing(v.id, set(self.at_place().get(v.id, ())), set(v.contents))
        for oid in shown if self._shown is None else shown - self._shown:
            self.objects[oid].visible = True
        self._shown = shown
        if self.gripper is None:
            for oid in list(self.at_place().get(GRIPPER, ())):
                self._forget(oid)

    def _forget_missing(self, holder: str, before: set[str], now: set[str]) -> None:
        for oid in before - now:
            o = self.objects.get(oid)
            if o is not None and o.location == holder:
                self._forget(oid)

    def _forget(self, oid: str) -> None:
        """The object is somewhere unknown: its place no longer says what its last view
        did, so that view is taken in again if seen again."""
        self._place(self.objects[oid], None)
        self._changed_object(oid)
        self._applied.pop(oid, None)

    def _place(self, o: ObjectKnowledge, where: str | None) -> None:
        """Set where o lies, the index by place with it."""
        if o.location != where and self._index is not None:
            self._index.move(self, o, where)
        o.location = where

    def _changed_object(self, oid: str) -> None:
        if self._keys is not None:
            self._keys.objects.pop(oid, None)
            self._keys.whole = None

    def _changed_receptacle(self, rid: str) -> None:
        if self._keys is not None:
            self._keys.receptacles.pop(rid, None)
            self._keys.whole = None

    # --------------------------------------------------------------- queries
    def distance_to(self, ident: str) -> float:
        if ident in self.receptacles:
            return distance(self.position, self.receptacles[ident].position)
        o = self.objects.get(ident)
        if o is None or o.location is None:
            return float("inf")
        if o.location == GRIPPER:
            return 0.0
        return self.distance_to(o.location)

    def type_of(self, ident: str) -> str | None:
        if ident in self.receptacles:
            return self.receptacles[ident].type
        if ident in self.objects:
            return self.objects[ident].type
        if ident == GRIPPER:
            return "Gripper"
        return None

    def _indexed(self) -> _Index:
        if self._index is None:
            self._index = _Index.of(self)
        return self._index

    def at_place(self) -> dict[str | None, list[str]]:
        """Known objects by where they were last seen (None: unknown), each list in id
        order."""
        return self._indexed().at

    def typed_at_place(self) -> dict[str, dict[str | None, list[str]]]:
        """at_place() for each type of object (as the objects name it)."""
        return self._indexed().typed

    def places(self) -> dict[str, str]:
        """Each known object's place where that is a known thing."""
        return self._indexed().places

    def after_move(self, place: str) -> EnvironmentKnowledge:
        """A copy as the robot expects the knowledge after moving to `place` (the
        agent's own look-ahead, learn.foresight): in front of it, in view what it is
        known to hold (and what those hold), unless it is closed; the gripper's thing
        still held; nothing new learned."""
        new = deepcopy(self)
        r = new.receptacles[place]
        new.location, new.position = place, r.position
        open_ = not (r.openable and r.is_open is False)
        shown = set()
        for o in new.objects.values():
            holder = new.objects.get(o.location) if o.location else None
            there = o.location == place or (holder is not None and holder.location == place)
            o.visible = o.location == GRIPPER or (open_ and there)
            if o.visible:
                shown.add(o.id)
        new._shown = shown
        return new

    def ids_by_lower(self) -> dict[str, str]:
        """A known thing's id, lowercased, to the id (an object's over a receptacle's)."""
        return self._indexed().lower

    def visible_objects(self) -> set[str]:
        """The objects in view."""
        if self._shown is not None:
            return self._shown
        return {x for x, o in self.objects.items() if o.visible}

    def state_key(self) -> tuple:
        """A hashable summary of the knowledge, for the state-transition graph: each
        receptacle's and object's part kept until update() changes that thing."""
        keys = self._keys
        if keys is None:
            keys = self._keys = _Keys({}, {}, None, [], [])
        if keys.whole is None:
            if len(keys.object_ids) != len(self.objects):
                keys.object_ids = sorted(self.objects)
            if len(keys.receptacle_ids) != len(self.receptacles):
                keys.receptacle_ids = sorted(self.receptacles)
            recs, objs = keys.receptacles, keys.objects
            for rid in keys.receptacle_ids:
                if rid not in recs:
                    r = self.receptacles[rid]
                    recs[rid] = (r.id, r.is_open, r.explored, tuple(sorted(r.contents)))
            for oid in keys.object_ids:
                if oid not in objs:
                    o = self.objects[oid]
                    objs[oid] = (o.id, o.location, o.is_open, o.is_sliced, o.is_toggled)
            keys.whole = (tuple(map(recs.__getitem__, keys.receptacle_ids)),
                          tuple(map(objs.__getitem__, keys.object_ids)))
        return (self.location, self.gripper) + keys.whole

    def state_key_from_scratch(self) -> tuple:
        """state_key() computed anew (the reference tests compare it with)."""
        recs = tuple(sorted((r.id, r.is_open, r.explored, tuple(sorted(r.contents)))
                            for r in self.receptacles.values()))
        objs = tuple(sorted((o.id, o.location, o.is_open, o.is_sliced, o.is_toggled)
                            for o in self.objects.values()))
        return (self.location, self.gripper, recs, objs)

    # ------------------------------------------------------------- rendering
    def render_location(self) -> str:
        return f"in front of {self.location}" if self.location else "at the starting position"

    def render_spatial(self, only: set[str] | None = None) -> list[str]:
        """The paper's [Spatial Knowledge] lines, nearest first. `only` limits the
        receptacles shown (the learner renders what matters to the current task)."""
        held = self.gripper
        lines = [f" * (0.0 meters away) {GRIPPER}(Gripper) has "
                 + (f"{held}({self.objects[held].type}), and nothing else"
                    if held and held in self.objects else "nothing")]
        for r in sorted(self.receptacles.values(),
                        key=lambda r: (round(self.distance_to(r.id), 2), r.id)):
            if only is not None and r.id not in only:
                continue
            d = self.distance_to(r.id)
            text = f" * ({d:.1f} meters away) {r.id}({r.type}) {_LEVEL_TEXT[r.explored]}"
            if r.explored:
                inside = [f"{c}({self.type_of(c) or '?'})" for c in sorted(r.contents)]
                text += (": it has " + ", ".join(inside) + ", and nothing else") if inside \
                    else ": it is empty"
            if r.openable and r.is_open is not None:
                text += " (open)" if r.is_open else " (closed)"
            lines.append(text)
        return lines

    def render_objects(self) -> list[str]:
        lines = []
        for o in sorted(self.objects.values(), key=lambda o: o.id):
            attrs = [a for a, v in (("sliced", o.is_sliced), ("opened", o.openable and o.is_open),
                                    ("turned on", o.toggleable and o.is_toggled),
                                    ("turned off", o.toggleable and not o.is_toggled)) if v]
            where = o.location or "an unknown place"
            lines.append(f" * {o.id}({o.type}) at {where}" + (f": {', '.join(attrs)}" if attrs
                                                               else ""))
        return lines


@dataclass
class _Index:
    """The known objects by place and by type, each list in id order, kept up to date
    object by object as update() moves them (built anew only when a receptacle becomes
    known: what lies in it then lies in a known thing)."""

    at: dict[str | None, list[str]]
    typed: dict[str, dict[str | None, list[str]]]
    places: dict[str, str]
    lower: dict[str, str]

    @classmethod
    def of(cls, k: EnvironmentKnowledge) -> _Index:
        at: dict[str | None, list[str]] = {}
        typed: dict[str, dict[str | None, list[str]]] = {}
        for oid in sorted(k.objects):
            o = k.objects[oid]
            at.setdefault(o.location, []).append(oid)
            typed.setdefault(o.type, {}).setdefault(o.location, []).append(oid)
        places = {x: o.location for x, o in k.objects.items()
                  if o.location in k.receptacles or o.location in k.objects}
        lower = {r.lower(): r for r in k.receptacles}
        lower.update({x.lower(): x for x in k.objects})
        return cls(at, typed, places, lower)  # type: ignore[arg-type]

    def add(self, k: EnvironmentKnowledge, o: ObjectKnowledge) -> None:
        """o is newly known."""
        insort(self.at.setdefault(o.location, []), o.id)
        insort(self.typed.setdefault(o.type, {}).setdefault(o.location, []), o.id)
        self.lower[o.id.lower()] = o.id
        for x in self.at.get(o.id, ()):
            self.places[x] = o.id
        if o.location in k.receptacles or o.location in k.objects:
            self.places[o.id] = o.location

    def move(self, k: EnvironmentKnowledge, o: ObjectKnowledge, where: str | None) -> None:
        """o, at o.location now, is to lie at `where`."""
        for by_place in (self.at, self.typed[o.type]):
            ids = by_place[o.location]
            ids.remove(o.id)
            if not ids:
                del by_place[o.location]
            insort(by_place.setdefault(where, []), o.id)
        if where in k.receptacles or where in k.objects:
            self.places[o.id] = where  # type: ignore[assignment]
        else:
            self.places.pop(o.id, None)


@dataclass
class _Keys:
    """The state key's part for each receptacle and object, kept until update() changes
    that thing, and the whole of them until anything changes."""

    receptacles: dict[str, tuple]
    objects: dict[str, tuple]
    whole: tuple | None
    receptacle_ids: list[str]
    object_ids: list[str]


# ---------------------------------------------------------- persistence
def knowledge_to_dict(k: EnvironmentKnowledge) -> dict:
    """The knowledge as plain JSON data (a learner's record of a decision's state)."""
    return {"location": k.location, "position": list(k.position), "gripper": k.gripper,
            "receptacles": [{**r.__dict__, "position": list(r.position),
                             "contents": sorted(r.contents)} for r in k.receptacles.values()],
            "objects": [dict(o.__dict__) for o in k.objects.values()]}


def knowledge_from_dict(d: dict) -> EnvironmentKnowledge:
    """The inverse of knowledge_to_dict; raises KeyError/TypeError/ValueError on a
    malformed record (the caller names the file)."""
    k = EnvironmentKnowledge()
    k.location, k.gripper = d["location"], d["gripper"]
    k.position = tuple(float(x) for x in d["position"])  # type: ignore[assignment]
    for r in d["receptacles"]:
        k.receptacles[r["id"]] = ReceptacleKnowledge(
            **{**r, "position": tuple(float(x) for x in r["position"]),
               "contents": set(r["contents"])})
    for o in d["objects"]:
        o = {f: v for f, v in o.items() if f != "distance"}  # (older records kept a distance)
        k.objects[o["id"]] = ObjectKnowledge(**o)
    return k
