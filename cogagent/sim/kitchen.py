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
from bisect import bisect_left, bisect_right, insort
from collections.abc import Callable
from copy import deepcopy
from dataclasses import dataclass
from itertools import chain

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
    copy_fields,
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

    def __deepcopy__(self, memo: dict) -> _Obj:
        return copy_fields(self)


class KitchenSim(Environment):
    """Implements the Environment protocol over a kitchen data file."""

    OPTIONS = ("countertop_objects", "twins", "nesting")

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
        self._seen: set[str] | frozenset[str] | None = None
        """While legal actions are listed: the objects visible now (each asked once)."""
        self._rec_seen: dict[str, bool] | None = None
        """While legal actions are listed: whether each receptacle's contents are in view."""
        # What the legal actions are listed from, kept up to date step by step (see
        # _refresh_index): a kitchen of 10,000 things has ~5,000 legal actions, and
        # listing them anew after every step cost ~10 ms, while a step changes few.
        self._children: dict[str, set[str]] = {}
        """Parent (receptacle, object or GRIPPER) -> the objects directly in or on it."""
        self._ids_sorted: list[str] = []
        """Every object, in id order."""
        self._vis: set[str] = set()
        """The objects visible as of the last listing."""
        self._vis_sorted: list[str] = []
        """The same, in id order."""
        self._shown_recs: dict[str, bool] = {}
        """Whether each receptacle's contents were in view at the last listing."""
        self._openable_objs: list[str] = []
        """The objects that open (a kettle), and those that hold things (a bowl), in id
        order: the few the listing asks about opening and putting into."""
        self._receptacle_objs: list[str] = []
        self._frags: dict[bool | None, dict[str, tuple[str, ...]]] = {}
        """Per gripper state (None: empty, True: a knife, False: something else), each
        object's own legal actions if it is visible (pick up, slice, toggle): they depend
        only on its own state, so a step that changes it forgets them."""
        self._bodies: dict[bool | None, list[str]] = {}
        """Per gripper state, the visible objects' own actions in id order (one object's
        are found by bisection on the id, each action's last word): a step that changes
        a few objects patches them in each state's list, so picking something up and
        putting it down again rebuilds none."""
        self._dirty: set[str] = set()
        """Objects whose state or place changed since the last listing."""
        self._recs_dirty = False
        """The robot moved or a receptacle opened or closed since the last refresh."""
        self._unlisted: set[str] = set()
        """Objects that changed, or came into or out of view, since the last listing."""
        # What observe() is made from, kept up to date the same way: a step changes a few
        # of the ~5,000 things in view, and building one ObjectView each cost ~20 ms.
        self._views: dict[str, ObjectView] = {}
        """Each object's last view, until a step changes the object or what lies in it
        (a view has no distance, so a move changes none); exact for every visible object
        after each observe()."""
        self._contents_of: dict[str, tuple[str, ...]] = {}
        """_kept_contents: what lies in each holder, while nothing is put in or taken out."""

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
        opts = self.reset_options(options)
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
            self._shuffle(self.seeded(seed), countertop_objects,
                          int(opts.get("twins", 0)), bool(opts.get("nesting", False)))
        self._build_index()
        self.start_state = self.world_state()
        return self.observe()

    def copy(self) -> KitchenSim:
        """A deep copy sharing the kitchen's data file and its start state (frozen), which
        no step changes (the look-ahead simulates options on copies)."""
        shared = (self.scene, self.start_state)  # neither changes after reset
        return deepcopy(self, {id(x): x for x in shared if x is not None})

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
        """What lies directly in or on `ident`, from the children index (not a pass over
        every object for each receptacle in view)."""
        return tuple(sorted(self._children.get(ident, ())))

    def _kept_contents(self, ident: str) -> tuple[str, ...]:
        """_contents, remembered until something is put into or taken out of `ident`."""
        got = self._contents_of.get(ident)
        if got is None:
            got = self._contents_of[ident] = self._contents(ident)
        return got

    def observe(self) -> Observation:
        """What the robot perceives now. The object views are kept from one observation
        to the next and only those a step changed are made anew (a move changes none);
        the same observation as _compute_observation, which makes every view anew."""
        self._refresh_index()
        views = self._views
        objs = list(map(views.get, self._vis_sorted))
        if not all(objs):  # a view to make (None; `None in` would call each view's __eq__)
            for i in [i for i, v in enumerate(objs) if v is None]:
                oid = self._vis_sorted[i]
                objs[i] = views[oid] = self._object_view(oid, self._kept_contents)
        return Observation(location=self.location, position=self.position,
                           gripper=self.gripper,
                           receptacles=self._receptacle_views(self._kept_contents),
                           objects=tuple(objs))

    def _visible_from_scratch(self) -> list[str]:
        """Every visible object, in id order, each asked anew (each receptacle asked once,
        not per object): the from-scratch references below share it."""
        self._rec_seen = {r: self._rec_visible(r) and self._rec_accessible(r)
                          for r in self._rec_type}
        try:
            return [oid for oid in sorted(self._objs) if self._obj_visible(oid)]
        finally:
            self._rec_seen = None

    def _compute_observation(self) -> Observation:
        """observe() from scratch: every visible object asked for and viewed anew. The
        reference the kept observation must equal (tests compare the two after random
        steps)."""
        shown = self._visible_from_scratch()
        return Observation(location=self.location, position=self.position,
                           gripper=self.gripper,
                           receptacles=self._receptacle_views(self._contents),
                           objects=tuple(self._object_view(oid, self._contents)
                                         for oid in shown))

    def _distance_to(self, ident: str) -> float:
        """The distance an observation gives for a receptacle."""
        return round(distance(self.position, self._pos_of(ident)), 2)

    def _receptacle_views(self, contents: Callable[[str], tuple[str, ...]]
                          ) -> tuple[ReceptacleView, ...]:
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
                    distance=self._distance_to(rid),
                    openable=openable,
                    visible=vis,
                    is_open=(self._rec_open[rid] if openable else None) if vis else None,
                    contents=contents(rid) if vis and self._rec_accessible(rid) else None,
                )
            )
        return tuple(recs)

    def _object_view(self, oid: str, contents: Callable[[str], tuple[str, ...]]
                     ) -> ObjectView:
        o = self._objs[oid]
        p = o.props
        return ObjectView(
            id=oid,
            type=o.type,
            parent=o.parent,
            pickupable=p.pickupable and not o.is_sliced,
            receptacle=p.receptacle,
            openable=p.openable,
            is_open=o.is_open,
            sliceable=p.sliceable,
            is_sliced=o.is_sliced,
            toggleable=p.toggleable,
            is_toggled=o.is_toggled,
            contents=contents(oid) if p.receptacle else (),
        )

    # ---------------------------------------------------------------- actions
    def _known(self, ident: str) -> bool:
        return ident in self._rec_type or ident in self._objs

    def _visible(self, ident: str) -> bool:
        if ident in self._rec_type:
            return self._rec_visible(ident)
        if self._seen is not None:
            return ident in self._seen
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
                self._recs_dirty = True
            case "open" | "close":
                if t in self._rec_type:
                    self._rec_open[t] = a.verb == "open"
                    self._recs_dirty = True
                else:
                    self._objs[t].is_open = a.verb == "open"
                    self._dirty.add(t)
            case "pickup":
                self._reparent(t, GRIPPER)
                self.gripper = t
            case "put":
                self._reparent(t, a.receptacle or "")
                self.gripper = None
            case "slice":
                o = self._objs[t]
                o.is_sliced = True
                self._dirty.add(t)
                for i in range(1 if o.type == "Egg" else SLICES_PER_OBJECT):
                    digest = hashlib.sha256(f"{t}/{i}".encode()).hexdigest()[:8]
                    sid = f"{o.props.slices_into}_{digest}"
                    self._objs[sid] = _Obj(sid, o.props.slices_into, o.parent)
                    self._index_new(sid)
            case "toggle_on" | "toggle_off":
                self._objs[t].is_toggled = a.verb == "toggle_on"
                self._dirty.add(t)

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
        again): reset and step forget it. Listed from what the kitchen keeps up to date
        step by step; the same list, in the same order, as _compute_legal_actions."""
        if self.scene is None:
            return []
        if self._legal is None:
            self._refresh_index()
            changed, self._unlisted = self._unlisted, set()
            self._legal = self._listing(
                self._vis, self._vis_sorted,
                [o for o in self._openable_objs if o in self._vis],
                [o for o in self._receptacle_objs if o in self._vis],
                self._body(changed))
        return list(self._legal)

    def _compute_legal_actions(self) -> list[str]:
        """legal_actions() from scratch: every object asked whether it is visible and
        for its actions. The reference the kept-up-to-date listing must equal (tests
        compare the two after random steps)."""
        objs = self._visible_from_scratch()
        seen = frozenset(objs)
        self._seen = seen
        try:
            body = [s for o in objs for s in self._object_actions(o)]
        finally:
            self._seen = None
        return self._listing(seen, objs,
                             [o for o in objs if self._objs[o].props.openable],
                             [o for o in objs if self._objs[o].props.receptacle], body)

    def _listing(self, seen: set[str] | frozenset[str], objs: list[str], openable: list[str],
                 receptacles: list[str], body: list[str]) -> list[str]:
        """The legal actions, given the visible objects (`seen`; `objs` in id order, and
        those of them that open or hold things) and `body`, their own actions in that
        order. Candidates _check would refuse whatever the state are not made: opening
        what does not open, putting into what holds nothing."""
        recs = sorted(self._rec_type)
        visible_recs = [r for r in recs if self._rec_visible(r)]
        cands = [MotorAction("move", r) for r in recs if r != self.location]
        for ident in visible_recs + openable:
            cands += [MotorAction("open", ident), MotorAction("close", ident)]
        puts = ([MotorAction("put", self.gripper, r) for r in visible_recs + receptacles]
                if self.gripper else [])
        self._seen = seen  # _check asks each thing's visibility once
        try:
            return ([self._format(a) for a in cands if self._check(a) is None] + body
                    + [self._format(a) for a in puts if self._check(a) is None])
        finally:
            self._seen = None

    def _gripper_state(self) -> bool | None:
        """What an object's own actions depend on in the gripper: empty (None), a knife
        (True) or something else (False)."""
        if self.gripper is None:
            return None
        return self._objs[self.gripper].type in catalog.KNIFE_TYPES

    def _object_actions(self, oid: str) -> tuple[str, ...]:
        """A visible object's own legal actions, in the listing's order: pick up (the
        gripper empty), slice (a knife held), toggle on/off. Not opening: the listing
        names every opening before any of these."""
        p = self._objs[oid].props
        held = self._gripper_state()
        cands = [MotorAction("pickup", oid)] if held is None else []
        if held and p.sliceable:
            cands.append(MotorAction("slice", oid))
        if p.toggleable:
            cands += [MotorAction("toggle_on", oid), MotorAction("toggle_off", oid)]
        return tuple(self._format(a) for a in cands if self._check(a) is None)

    def _own_actions(self, oid: str, held: bool | None) -> tuple[str, ...]:
        """A visible object's own legal actions with the gripper in state `held`, in the
        listing's order: _check's rules for pick up (gripper empty), slice (a knife
        held) and toggle, which ask only about the object itself, so that they are
        known for every gripper state (the tests hold them to _check)."""
        o = self._objs[oid]
        p = o.props
        out = []
        if held is None and p.pickupable and not o.is_sliced:
            out.append(format_action(MotorAction("pickup", oid)))
        if held and p.sliceable and not o.is_sliced:
            out.append(format_action(MotorAction("slice", oid)))
        if p.toggleable:
            verb = "toggle_off" if o.is_toggled else "toggle_on"
            out.append(format_action(MotorAction(verb, oid)))
        return tuple(out)

    def _frag(self, held: bool | None, oid: str) -> tuple[str, ...]:
        """_own_actions, remembered until a step changes the object."""
        frags = self._frags.setdefault(held, {})
        got = frags.get(oid)
        if got is None:
            got = frags[oid] = self._own_actions(oid, held)
        return got

    def _body(self, changed: set[str]) -> list[str]:
        """The visible objects' own actions in id order, for the gripper's state now.
        `changed`: the objects that changed or came into or out of view since the last
        listing; a few are patched into every state's list, many drop them all."""
        if len(changed) > 32:
            self._bodies.clear()
        for held, body in self._bodies.items():
            for oid in changed:
                lo = bisect_left(body, oid, key=_last_word)
                hi = bisect_right(body, oid, lo, key=_last_word)
                body[lo:hi] = self._frag(held, oid) if oid in self._vis else ()
        held = self._gripper_state()
        if held not in self._bodies:
            frags = self._frags.setdefault(held, {})
            parts = list(map(frags.get, self._vis_sorted))
            if None in parts:  # an object's actions to list (a tuple's == is quick)
                for i in [i for i, f in enumerate(parts) if f is None]:
                    parts[i] = self._frag(held, self._vis_sorted[i])
            self._bodies[held] = list(chain.from_iterable(parts))
        return self._bodies[held]

    # ------------------------------------------- the index the listing is made from
    def _build_index(self) -> None:
        """Children, visibility and the openable / holding objects, from scratch (reset)."""
        self._children = {}
        for o in self._objs.values():
            self._children.setdefault(o.parent, set()).add(o.id)
        ids = self._ids_sorted = sorted(self._objs)
        self._openable_objs = [o for o in ids if self._objs[o].props.openable]
        self._receptacle_objs = [o for o in ids if self._objs[o].props.receptacle]
        self._shown_recs = {r: self._rec_visible(r) and self._rec_accessible(r)
                            for r in self._rec_type}
        self._rec_seen = self._shown_recs
        try:
            self._vis = {o for o in ids if self._obj_visible(o)}
        finally:
            self._rec_seen = None
        self._vis_sorted = sorted(self._vis)
        self._frags = {}
        self._bodies = {}
        self._dirty = set()
        self._recs_dirty = False
        self._unlisted = set()
        self._views = {}
        self._contents_of = {}

    def _reparent(self, oid: str, parent: str) -> None:
        """Move an object (with what it holds) into `parent`, in the children index too.
        The views of both holders (their contents) are forgotten; its own goes with the
        other changed objects'."""
        o = self._objs[oid]
        self._children[o.parent].discard(oid)
        self._children.setdefault(parent, set()).add(oid)
        self._holds_other(o.parent)
        self._holds_other(parent)
        o.parent = parent
        self._dirty.add(oid)

    def _holds_other(self, holder: str) -> None:
        """What lies in `holder` changed: forget its contents and its view."""
        self._contents_of.pop(holder, None)
        self._views.pop(holder, None)

    def _index_new(self, oid: str) -> None:
        """A new object (a slice) enters the index."""
        o = self._objs[oid]
        self._children.setdefault(o.parent, set()).add(oid)
        self._holds_other(o.parent)
        insort(self._ids_sorted, oid)
        if o.props.openable:
            insort(self._openable_objs, oid)
        if o.props.receptacle:
            insort(self._receptacle_objs, oid)
        self._dirty.add(oid)

    def _opens_up(self, oid: str) -> bool:
        """Whether what lies in this object is in view when the object is: it is not a
        closed receptacle that opens (as _obj_visible asks of each parent)."""
        o = self._objs[oid]
        return not (o.props.openable and o.props.receptacle) or o.is_open

    def _refresh_index(self) -> None:
        """Bring the visible objects up to date with what the steps since the last listing
        changed: the receptacles whose contents came into or went out of view (the robot
        moved, one opened or closed) and the objects that changed (moved, sliced,
        toggled, opened), each with what lies in it. Those changed objects' own actions
        are forgotten with their views. They and the objects that came into or out of view
        are noted for the next listing (_unlisted)."""
        changed: set[str] = set(self._dirty)
        flipped: list[str] = []
        if self._recs_dirty:
            shown = {r: self._rec_visible(r) and self._rec_accessible(r)
                     for r in self._rec_type}
            flipped = [r for r in shown if shown[r] != self._shown_recs[r]]
            self._shown_recs = shown
        self._rec_seen = self._shown_recs
        try:
            for r in flipped:
                self._show_below(r, self._shown_recs[r], changed)
            for oid in self._dirty:
                for frags in self._frags.values():
                    frags.pop(oid, None)
                self._views.pop(oid, None)
                seen = self._obj_visible(oid)
                self._show({oid}, seen, changed)
                self._show_below(oid, seen and self._opens_up(oid), changed)
        finally:
            self._rec_seen = None
        self._dirty.clear()
        self._recs_dirty = False
        self._unlisted |= changed
        if len(changed) > 32:  # many: one pass (in C) over every object, in id order
            self._vis_sorted = list(filter(self._vis.__contains__, self._ids_sorted))
            return
        for oid in changed:  # a few: insert or remove each in place
            i = bisect_left(self._vis_sorted, oid)
            there = i < len(self._vis_sorted) and self._vis_sorted[i] == oid
            if oid in self._vis and not there:
                self._vis_sorted.insert(i, oid)
            elif oid not in self._vis and there:
                del self._vis_sorted[i]

    def _show(self, ids: set[str], shown: bool, changed: set[str]) -> None:
        """Mark `ids` visible or not, noting in `changed` those that were not already."""
        change = ids - self._vis if shown else ids & self._vis
        if change:
            if shown:
                self._vis |= change
            else:
                self._vis -= change
            changed |= change

    def _show_below(self, parent: str, shown: bool, changed: set[str]) -> None:
        """What lies in `parent` (a receptacle or an object) is in view iff `shown`, and so
        on down, except inside closed things."""
        kids = self._children.get(parent)
        if not kids:
            return
        self._show(kids, shown, changed)
        for k in kids & self._children.keys():  # the few that hold things themselves
            self._show_below(k, shown and self._opens_up(k), changed)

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


def _last_word(action: str) -> str:
    """The object an object's own action is of: `pick up Apple_1` -> `Apple_1`."""
    return action[action.rindex(" ") + 1:]


_IN_TYPES = {"Cabinet", "Drawer", "Fridge", "SinkBasin", "Microwave", "GarbageCan", "Mug",
             "Cup", "Bowl", "Pot", "Pan", "CoffeeMachine", "Toaster"}

__all__ = ["KitchenSim"]
