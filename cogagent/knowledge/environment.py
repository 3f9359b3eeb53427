"""Environment knowledge: what the robot has perceived, built only from observations.

Exploration levels (our reading of the paper's prompt example): a receptacle is
*explored* once its contents have been seen, and *fully explored* once they have been
seen while the robot stood in front of it. Objects keep their last seen place; when a
receptacle is seen again without an object that was in it, that object's place becomes
unknown.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..sim.types import GRIPPER, ObjectView, Observation, Position, distance

UNEXPLORED, EXPLORED, FULLY_EXPLORED = 0, 1, 2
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
    distance: float = 0.0


class EnvironmentKnowledge:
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

    def update(self, obs: Observation) -> None:
        """Take in an observation. A view that is the very object an object's knowledge
        was last updated from (the kitchen keeps each object's view until a step changes
        it) is skipped: what it set is still there, so with ~5,000 things in view a step
        costs what it changed, not a pass over every view's attributes."""
        shown = {v.id for v in obs.objects}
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
            if r.is_open is not None:
                k.is_open = r.is_open
            if r.contents is not None:
                now = set(r.contents)
                self._forget_missing(r.id, k.contents, now)
                k.contents = now
                level = FULLY_EXPLORED if obs.location == r.id else EXPLORED
                k.explored = max(k.explored, level)
        applied = self._applied
        for v in obs.objects:
            if applied.get(v.id) is v:
                continue
            k2 = self.objects.get(v.id)
            if k2 is None:
                k2 = self.objects[v.id] = ObjectKnowledge(v.id, v.type, v.parent)
            k2.location = v.parent
            k2.pickupable, k2.receptacle, k2.openable = v.pickupable, v.receptacle, v.openable
            k2.is_open, k2.sliceable, k2.is_sliced = v.is_open, v.sliceable, v.is_sliced
            k2.toggleable, k2.is_toggled = v.toggleable, v.is_toggled
            k2.distance = v.distance
            applied[v.id] = v
            if v.receptacle:
                self._forget_missing(v.id, {o.id for o in self.objects.values()
                                            if o.location == v.id}, set(v.contents))
        for oid in shown if self._shown is None else shown - self._shown:
            self.objects[oid].visible = True
        self._shown = shown
        if self.gripper is None:
            for o in self.objects.values():
                if o.location == GRIPPER:
                    self._forget(o.id)

    def _forget_missing(self, holder: str, before: set[str], now: set[str]) -> None:
        for oid in before - now:
            o = self.objects.get(oid)
            if o is not None and o.location == holder:
                self._forget(oid)

    def _forget(self, oid: str) -> None:
        """The object is somewhere unknown: its place no longer says what its last view
        did, so that view is taken in again if seen again."""
        self.objects[oid].location = None
        self._applied.pop(oid, None)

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

    def state_key(self) -> tuple:
        """A hashable summary of the knowledge, for the state-transition graph."""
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
        k.objects[o["id"]] = ObjectKnowledge(**o)
    return k
