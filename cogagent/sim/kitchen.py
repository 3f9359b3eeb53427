"""The embedded kitchen: a deterministic, symbolic simulator with AI2THOR's rules.

Rules enforced (each failure leaves the world unchanged and returns an error):
one object in the gripper; a knife in the gripper to slice; targets must be visible,
i.e. within 1.6 m and not inside a closed receptacle; receptacles accept only what
AI2THOR's placement table allows. Sliced objects stay (isSliced) and slices appear, as in
AI2THOR's metadata.
"""

from __future__ import annotations

import hashlib
import random
from dataclasses import dataclass

from . import action_checks as checks
from . import catalog
from .actions import ActionParseError, MotorAction, format_action, parse_action
from .scene_file import Scene, load_scene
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
    check_options,
    distance,
)
from .world_state import WorldState

SLICES_PER_OBJECT = 2
"""AI2THOR makes 7-10 slices; two keep the prompts short and behave the same."""


@dataclass
class _Obj:
    id: str
    type: str
    parent: str
    is_sliced: bool = False
    is_toggled: bool = False
    is_open: bool = False

    @property
    def props(self) -> catalog.ObjectType:
        return catalog.OBJECT_TYPES[self.type]


class KitchenSim(Environment):
    """Implements the Environment protocol over a kitchen data file."""

    def __init__(self) -> None:
        self.scene: Scene | None = None
        self._objs: dict[str, _Obj] = {}
        self._rec_type: dict[str, str] = {}
        self._rec_pos: dict[str, Position] = {}
        self._rec_open: dict[str, bool] = {}
        self.position: Position = (0.0, 0.0, 0.0)
        self.location: str | None = None
        self.gripper: str | None = None
        self.start_state: WorldState | None = None
        self._legal: list[str] | None = None
        """legal_actions() in this state; every reset and step forgets it."""
        self._seen: frozenset[str] | None = None
        """While legal_actions() computes: what is visible now (each thing asked once)."""
        self._rec_seen: dict[str, bool] | None = None
        """While legal_actions() computes: whether each receptacle's contents are in view."""

    # ----------------------------------------------------------------- episode
    def reset(
        self, scene: str | Scene, seed: int | None = None, *,
        options: ResetOptions | None = None,
    ) -> Observation:
        """Load a kitchen. With a seed, the small objects start in shuffled places
        (the paper shuffles initial locations per trial); same seed, same world.
        `options={"countertop_objects": N}` makes exactly N movable objects start on
        countertops; `"twins": N` adds N objects of a type the kitchen already has (a
        second cup: clearing must not confuse them); `"nesting": True` puts some small
        objects inside a bowl, on a plate, in a mug... where that container lies, as
        AI2THOR does. The seed decides which."""
        self._legal = None
        opts = check_options(options, ("countertop_objects", "twins", "nesting"))
        countertop_objects = opts.get("countertop_objects")
        sc = load_scene(scene) if isinstance(scene, str) else scene
        self.scene = sc
        self._rec_type = {r.id: r.type for r in sc.receptacles}
        self._rec_pos = {r.id: r.position for r in sc.receptacles}
        self._rec_open = {
            r.id: (r.id in sc.open) for r in sc.receptacles if catalog.RECEPTACLE_TYPES[r.type]
        }
        self._objs = {
            o.id: _Obj(o.id, o.type, o.parent, False, o.is_toggled, o.is_open) for o in sc.objects
        }
        self.position = sc.robot_start
        self.location = None
        self.gripper = None
        if seed is not None or opts:
            # No seed still means a fixed world: seed 0.
            self._shuffle(random.Random(0 if seed is None else seed), countertop_objects,
                          int(opts.get("twins", 0)), bool(opts.get("nesting", False)))
        self.start_state = self.world_state()
        return self.observe()

    def _shuffle(self, rng: random.Random, countertop_objects: int | None, twins: int = 0,
                 nesting: bool = False) -> None:
        """Every pickupable object goes straight into a large receptacle that may hold it
        (objects nested in a bowl come out too, so countertop counts are exact); then,
        if asked, twins are added and objects nested. Without them the stream of random
        numbers is the one older runs used, so their seeds give the same worlds."""
        movable = sorted(o.id for o in self._objs.values() if o.props.pickupable)
        recs = sorted(self._rec_type)
        counters = [r for r in recs if self._rec_type[r] == "CounterTop"]
        on_counter: set[str] = set()
        if countertop_objects is not None:
            if not counters:
                raise ValueError(f"scene {self.scene and self.scene.name} has no countertops")
            fits = [o for o in movable if catalog.accepts("CounterTop", self._objs[o].type)]
            if countertop_objects > len(fits):
                raise ValueError(
                    f"only {len(fits)} objects can start on the countertops, "
                    f"asked for {countertop_objects}"
                )
            on_counter = set(rng.sample(fits, countertop_objects))
        for _ in range(twins):
            twin = self._add_twin(rng, sorted(on_counter) or movable)
            movable = sorted([*movable, twin])
            if on_counter and rng.random() < 0.5:
                # Both twins on the counters (one other object leaves them, so the count
                # stays exact); otherwise the twin starts where the shuffle puts it.
                others = sorted(o for o in on_counter if self._objs[o].type
                                != self._objs[twin].type)
                if others:
                    on_counter = (on_counter - {rng.choice(others)}) | {twin}
        for oid in movable:
            o = self._objs[oid]
            if oid in on_counter:
                choices = counters
            else:
                choices = [r for r in recs if self._rec_type[r] in catalog.SPAWN[o.type]]
                if countertop_objects is not None:
                    choices = [r for r in choices if r not in counters]
            if not choices:
                raise ValueError(f"scene {self.scene and self.scene.name}: no receptacle "
                                 f"where {oid} may start")
            o.parent = rng.choice(choices)
        if nesting:
            self._nest(rng, movable, set(counters) if countertop_objects is not None
                       else None)

    def _add_twin(self, rng: random.Random, candidates: list[str]) -> str:
        """A second object of the type of one of `candidates`, with an id of its own."""
        o = self._objs[rng.choice(candidates)]
        tid = o.id
        while tid in self._objs:
            tid = f"{o.type}_{rng.getrandbits(32):08x}"
        self._objs[tid] = _Obj(tid, o.type, o.parent, False, o.is_toggled, o.is_open)
        return tid

    NEST_P = 1 / 3
    """How often a small object that fits a container starts inside one."""

    def _nest(self, rng: random.Random, movable: list[str], counters: set[str] | None
              ) -> None:
        """Put some objects into a container object (bowl, plate, mug, ...) that accepts
        them. With `counters` (exact countertop counts) an object stays on the same side:
        on a countertop, or off them."""
        containers = [c for c in movable if self._objs[c].props.receptacle]
        for oid in movable:
            o = self._objs[oid]
            if o.props.receptacle or rng.random() >= self.NEST_P:
                continue
            fits = [c for c in containers if catalog.accepts(self._objs[c].type, o.type)
                    and (counters is None or
                         (self._objs[c].parent in counters) == (o.parent in counters))]
            if fits:
                o.parent = rng.choice(fits)

    # ------------------------------------------------------------- perception
    def _top(self, oid: str) -> str:
        """The large receptacle (or GRIPPER) an object ultimately lies in."""
        parent = self._objs[oid].parent
        while parent in self._objs:
            parent = self._objs[parent].parent
        return parent

    def _pos_of(self, ident: str) -> Position:
        if ident in self._rec_pos:
            return self._rec_pos[ident]
        top = self._top(ident)
        return self.position if top == GRIPPER else self._rec_pos[top]

    def _rec_visible(self, rid: str) -> bool:
        return distance(self.position, self._rec_pos[rid]) <= VISIBILITY_M + 1e-9

    def _rec_accessible(self, rid: str) -> bool:
        return self._rec_open.get(rid, True)

    def _obj_visible(self, oid: str) -> bool:
        """Within 1.6 m and not inside anything closed; the held object is always seen."""
        if not self._objs[oid].parent:
            return False
        parent = self._objs[oid].parent
        while parent in self._objs:
            p = self._objs[parent]
            if p.props.openable and p.props.receptacle and not p.is_open:
                return False
            parent = p.parent
        if parent == GRIPPER:
            return True
        if self._rec_seen is not None:
            return self._rec_seen[parent]
        return self._rec_visible(parent) and self._rec_accessible(parent)

    def _contents(self, ident: str) -> tuple[str, ...]:
        return tuple(sorted(o.id for o in self._objs.values() if o.parent == ident))

    def observe(self) -> Observation:
        recs = []
        for rid in sorted(self._rec_type):
            rtype = self._rec_type[rid]
            vis = self._rec_visible(rid)
            openable = catalog.RECEPTACLE_TYPES[rtype]
            recs.append(
                ReceptacleView(
                    id=rid,
                    type=rtype,
                    position=self._rec_pos[rid],
                    distance=round(distance(self.position, self._rec_pos[rid]), 2),
                    openable=openable,
                    visible=vis,
                    is_open=(self._rec_open[rid] if openable else None) if vis else None,
                    contents=self._contents(rid) if vis and self._rec_accessible(rid) else None,
                )
            )
        objs = []
        for oid in sorted(self._objs):
            if not self._obj_visible(oid):
                continue
            o = self._objs[oid]
            p = o.props
            objs.append(
                ObjectView(
                    id=oid,
                    type=o.type,
                    parent=o.parent,
                    distance=round(distance(self.position, self._pos_of(oid)), 2),
                    pickupable=p.pickupable and not o.is_sliced,
                    receptacle=p.receptacle,
                    openable=p.openable,
                    is_open=o.is_open,
                    sliceable=p.sliceable,
                    is_sliced=o.is_sliced,
                    toggleable=p.toggleable,
                    is_toggled=o.is_toggled,
                    contents=self._contents(oid) if p.receptacle else (),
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
    def _known(self, ident: str) -> bool:
        return ident in self._rec_type or ident in self._objs

    def _visible(self, ident: str) -> bool:
        if self._seen is not None:
            return ident in self._seen
        if ident in self._rec_type:
            return self._rec_visible(ident)
        return self._obj_visible(ident)

    def _not_visible(self, ident: str) -> str:
        """Say why, as AI2THOR does: shut in a closed receptacle in reach, or too far."""
        if ident in self._objs:
            top = self._top(ident)
            if top in self._rec_type and self._rec_visible(top) and not self._rec_accessible(top):
                return f"{ident} is not visible: {top} is closed"
        return f"{ident} is not visible from here (farther than {VISIBILITY_M} m)"

    def _check(self, a: MotorAction) -> str | None:
        """The reason the action would fail now, or None if it would succeed."""
        if error := checks.unknown_id(a, self._known):
            return error
        t = a.target
        if a.verb == "move":
            return checks.move_error(a, self._rec_type, self.location)
        if not self._visible(t):
            return self._not_visible(t)
        if a.verb in ("open", "close"):
            if t in self._rec_type:
                openable = catalog.RECEPTACLE_TYPES[self._rec_type[t]]
                return checks.open_close_error(a, openable, openable and self._rec_open[t])
            o = self._objs[t]
            return checks.open_close_error(a, o.props.openable, o.is_open)
        if t in self._rec_type:
            return checks.receptacle_error(a)
        o = self._objs[t]
        if a.verb == "pickup":
            if error := checks.pickup_error(a, self.gripper):
                return error
            if not o.props.pickupable or o.is_sliced:
                return f"{t} is not pickupable"
            return None
        if a.verb == "put":
            r = a.receptacle or ""
            if error := checks.put_error(a, self.gripper):
                return error
            if not self._visible(r):
                return self._not_visible(r)
            if r in self._rec_type:
                rtype = self._rec_type[r]
                if not self._rec_accessible(r):
                    return f"{r} is closed"
            else:
                ro = self._objs[r]
                if not ro.props.receptacle:
                    return f"{r} is not a receptacle"
                if r == t or self._top(r) == GRIPPER:
                    return f"cannot put {t} into itself"
                rtype = ro.type
            if not catalog.accepts(rtype, o.type):
                return f"{r} cannot hold {t}: no valid position to place a {o.type} in a {rtype}"
            return None
        if a.verb == "slice":
            if not o.props.sliceable:
                return f"{t} is not sliceable"
            if o.is_sliced:
                return f"{t} is already sliced"
            return checks.knife_error(a, self.gripper and self._objs[self.gripper].type)
        if a.verb in ("toggle_on", "toggle_off"):
            return checks.toggle_error(a, o.props.toggleable, o.is_toggled)
        return f"unsupported action {a.verb}"

    def _apply(self, a: MotorAction) -> None:
        t = a.target
        match a.verb:
            case "move":
                self.position = self._rec_pos[t]
                self.location = t
            case "open" | "close":
                if t in self._rec_type:
                    self._rec_open[t] = a.verb == "open"
                else:
                    self._objs[t].is_open = a.verb == "open"
            case "pickup":
                self._objs[t].parent = GRIPPER
                self.gripper = t
            case "put":
                self._objs[t].parent = a.receptacle or ""
                self.gripper = None
            case "slice":
                o = self._objs[t]
                o.is_sliced = True
                for i in range(1 if o.type == "Egg" else SLICES_PER_OBJECT):
                    digest = hashlib.sha256(f"{t}/{i}".encode()).hexdigest()[:8]
                    sid = f"{o.props.slices_into}_{digest}"
                    self._objs[sid] = _Obj(sid, o.props.slices_into, o.parent)
            case "toggle_on" | "toggle_off":
                self._objs[t].is_toggled = a.verb == "toggle_on"

    def step(self, action: str) -> StepResult:
        if self.scene is None:
            raise RuntimeError("call reset(scene) before step()")
        self._legal = None
        try:
            a = parse_action(action)
        except ActionParseError as e:
            return StepResult(self.observe(), False, str(e))
        error = self._check(a)
        if error is None:
            self._apply(a)
        return StepResult(self.observe(), error is None, error or "")

    def legal_actions(self) -> list[str]:
        """Every motor action that would succeed now, given what the robot perceives.
        Computed once per state (the agent asks at every decision, the model's options
        again): reset and step forget it."""
        if self.scene is None:
            return []
        if self._legal is None:
            self._legal = self._compute_legal_actions()
        return list(self._legal)

    def _compute_legal_actions(self) -> list[str]:
        self._rec_seen = {r: self._rec_visible(r) and self._rec_accessible(r)
                          for r in self._rec_type}  # each receptacle asked once, not per object
        try:
            return self._list_legal_actions()
        finally:
            self._rec_seen = None

    def _list_legal_actions(self) -> list[str]:
        cands: list[MotorAction] = [MotorAction("move", r) for r in sorted(self._rec_type)
                                    if r != self.location]
        visible_recs = [r for r in sorted(self._rec_type) if self._rec_visible(r)]
        visible_objs = [o for o in sorted(self._objs) if self._obj_visible(o)]
        # Candidates _check would refuse whatever the object's state are not made: an
        # object that does not open, pick up with something held, slice without a knife,
        # toggle what does not toggle (thousands of them in a kitchen of 10,000 things).
        held = self.gripper
        pickup_ok = held is None
        knife = bool(held) and self._objs[held].type in catalog.KNIFE_TYPES
        for ident in visible_recs + visible_objs:
            if ident in self._rec_type or self._objs[ident].props.openable:
                cands += [MotorAction("open", ident), MotorAction("close", ident)]
        for oid in visible_objs:
            p = self._objs[oid].props
            if pickup_ok:
                cands.append(MotorAction("pickup", oid))
            if knife and p.sliceable:
                cands.append(MotorAction("slice", oid))
            if p.toggleable:
                cands += [MotorAction("toggle_on", oid), MotorAction("toggle_off", oid)]
        if self.gripper:
            cands += [MotorAction("put", self.gripper, r) for r in visible_recs + visible_objs]
        self._seen = frozenset(visible_recs + visible_objs)  # _check asks each once
        try:
            return [self._format(a) for a in cands if self._check(a) is None]
        finally:
            self._seen = None

    def _format(self, a: MotorAction) -> str:
        if a.verb != "put":
            return format_action(a)
        rtype = self._rec_type.get(a.receptacle or "") or self._objs[a.receptacle or ""].type
        return format_action(a, "in" if rtype in _IN_TYPES else "on")

    # ------------------------------------------------------------ ground truth
    def world_state(self) -> WorldState:
        """Ground truth for goal checkers only; never handed to the agent."""
        return WorldState(
            receptacles=dict(self._rec_type),
            objects={o.id: (o.type, o.parent, o.is_sliced) for o in self._objs.values()},
            gripper=self.gripper,
            visible=frozenset(o for o in self._objs if self._obj_visible(o)),
            location=self.location,
            open=frozenset(r for r, is_open in self._rec_open.items() if is_open),
        )


_IN_TYPES = {"Cabinet", "Drawer", "Fridge", "SinkBasin", "Microwave", "GarbageCan", "Mug",
             "Cup", "Bowl", "Pot", "Pan", "CoffeeMachine", "Toaster"}

__all__ = ["KitchenSim"]
