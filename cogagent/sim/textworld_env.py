"""TextWorld adapter: the Environment protocol over a generated TextWorld cooking game.

TextWorld (Microsoft's text-game engine, optional extra `textworld`) is a simulator we did
not write, so running the unchanged agent here tests that rules transfer. Everything the
robot perceives is built from TextWorld's structured state (`EnvInfos` facts and
admissible commands), never from its prose; the prose is used only as the error message
when TextWorld rejects a command.

Mapping, and why:
- One room (`tw-make tw-cooking --go 1`): receptacles get synthetic positions on a circle
  of radius 0.7 m, so every pair is within 1.4 m and the whole room stays perceivable
  (VISIBILITY_M = 1.6 m) wherever the robot stands. `move to R` is a no-op in TextWorld;
  it only sets the robot's location and position.
- Containers and supporters are receptacles; a closed container hides its contents (its
  `contents` is None and its items are not observed) until opened, as in the kitchen.
- The gripper holds one object; the adapter enforces it (TextWorld's inventory holds more).
- TextWorld cuts only what the player carries, with the knife carried too; the robot holds
  just the knife. So `slice O` (knife in the gripper, O visible) runs three commands:
  `take O from R`, `slice O with knife`, and puts O back where it was.
- A lost game (an ingredient cut otherwise than its recipe says) ends the episode:
  StepResult(success=False, done=True, info["lost"]=True), and the world state carries
  `lost=True`, which the goal checkers score as a failure.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from ..userfile import UserFileError, read_bytes, read_json
from . import action_checks as checks
from . import catalog
from .actions import ActionParseError, MotorAction, format_action, parse_action
from .types import (
    GRIPPER,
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

RING_RADIUS_M = 0.7
"""Receptacles stand on a circle this wide around the room's centre (see module doc)."""

INVENTORY = "I"
"""TextWorld's name for the player's inventory in facts (`in(knife: o, I)`)."""

_CUTS = ("sliced", "diced", "chopped")
_NOT_THINGS = {"P", "I", "r", "d", "RECIPE", "ingredient", "slot"}


@dataclass(frozen=True)
class TextWorldState(WorldState):
    """A TextWorld game's WorldState (`lost` set where the game ended so)."""


def _load_types() -> dict[str, Any]:
    text = resources.files("cogagent.sim").joinpath("textworld_types.json").read_text()
    return json.loads(text)


_TYPES = _load_types()


def camel(name: str) -> str:
    """`green hot pepper` -> `GreenHotPepper`: a type name for items AI2THOR lacks."""
    return "".join(w[:1].upper() + w[1:] for w in re.split(r"[^A-Za-z0-9]+", name) if w)


def kitchen_type(name: str, tw_type: str, is_receptacle: bool) -> str:
    """The kitchen-vocabulary type for a TextWorld entity (mapping in textworld_types.json)."""
    if is_receptacle:
        found = _TYPES["receptacles"].get(name)
        if found:
            return found
        return _TYPES["receptacle_fallback"]["c" if tw_type == "c" else "s"]
    return _TYPES["objects"].get(name) or camel(name)


def make_id(type_name: str, tw_name: str) -> str:
    """Paper-style id, stable across episodes: `Fridge_` + 8 hex of the TextWorld name."""
    return f"{type_name}_{hashlib.sha256(tw_name.encode()).hexdigest()[:8]}"


class GameFileError(UserFileError):
    """A TextWorld game file (or its metadata) cannot be played; the message names it."""


_Z_SCALE = {1: 2, 2: 2, 3: 2, 4: 4, 5: 4, 6: 8, 7: 8, 8: 8}
"""Z-machine version -> the factor by which its header's file length is stored."""


def check_game(path: Path) -> Path:
    """Check a game before TextWorld opens it, and return its metadata file.

    The interpreter under TextWorld (Jericho's Frotz) ends the whole process on a story
    file it cannot read ("Fatal error: Story file read error", exit code 1, naming no
    file), so a truncated or corrupt game must be refused here: a Z-machine story (.z1 to
    .z8, what tw-make writes) has its version, length and checksum in its header; a
    Glulx story (.ulx, TextWorld < 1.7) its magic and length. The metadata is the .json
    beside the game, from which the facts are read."""
    data = read_bytes(path, "TextWorld game")
    if path.suffix == ".ulx":
        ext_start = int.from_bytes(data[12:16], "big")
        if len(data) < 36 or data[:4] != b"Glul":
            raise GameFileError(f"{path}: not a Glulx story file (no Glul header)")
        if len(data) < ext_start:
            raise GameFileError(f"{path}: truncated: its header says {ext_start} bytes, "
                                f"the file has {len(data)}")
    else:
        if len(data) < 64 or data[0] not in _Z_SCALE:
            raise GameFileError(f"{path}: not a Z-machine story file (a TextWorld game, "
                                "as tw-make writes it)")
        length = int.from_bytes(data[0x1A:0x1C], "big") * _Z_SCALE[data[0]]
        if len(data) < length or 0 < length < 64:
            raise GameFileError(f"{path}: truncated: its header says {length} bytes, the "
                                f"file has {len(data)}")
        checksum = int.from_bytes(data[0x1C:0x1E], "big")
        if length and checksum and sum(data[0x40:length]) & 0xFFFF != checksum:
            raise GameFileError(f"{path}: corrupt: its contents do not match the checksum "
                                "in its header")
    metadata = path.with_suffix(".json")
    if not metadata.exists():
        raise GameFileError(f"{path}: no {metadata.name} beside it (the game's metadata, "
                            "written with the game by tw-make, where its world is read)")
    if not isinstance(read_json(metadata, "TextWorld game metadata"), dict):
        raise GameFileError(f"{metadata}: TextWorld game metadata must be a JSON object")
    return metadata


@dataclass
class Facts:
    """One TextWorld state, read from its facts (Propositions over named Variables)."""

    kinds: dict[str, str] = field(default_factory=dict)
    """entity name -> TextWorld type (`fridge` -> `c`, `oven` -> `oven`)"""
    holder: dict[str, str] = field(default_factory=dict)
    """item name -> what it is in/on: a receptacle name, INVENTORY, or a room name"""
    closed: set[str] = field(default_factory=set)
    open: set[str] = field(default_factory=set)
    cuttable: set[str] = field(default_factory=set)
    cut: dict[str, str] = field(default_factory=dict)
    """item name -> how it has been cut (sliced, diced or chopped)"""
    recipe_cut: dict[str, str] = field(default_factory=dict)
    """recipe ingredient name -> the cut its recipe asks for (`uncut` when none)"""
    rooms: set[str] = field(default_factory=set)


def read_facts(facts: Any) -> Facts:
    """Parse TextWorld's facts (from `EnvInfos(facts=True)`)."""
    out = Facts()
    base: dict[str, str] = {}
    ingredient_cut: dict[str, str] = {}
    for prop in facts:
        args = prop.arguments
        for var in args:
            out.kinds.setdefault(var.name, var.type)
            if var.type == "r":
                out.rooms.add(var.name)
        names = [a.name for a in args]
        match prop.name, names:
            case ("in" | "on" | "at"), [item, holder] if args[0].type not in _NOT_THINGS:
                out.holder[item] = holder
            case "closed", [x]:
                out.closed.add(x)
            case "open", [x]:
                out.open.add(x)
            case "cuttable", [x]:
                out.cuttable.add(x)
            case "base", [food, ingredient]:
                base[ingredient] = food
            case (("sliced" | "diced" | "chopped") as cut), [x]:
                if args[0].type == "ingredient":
                    ingredient_cut[x] = cut
                else:
                    out.cut[x] = cut
    for ingredient, food in base.items():
        out.recipe_cut[food] = ingredient_cut.get(ingredient, "uncut")
    return out


def _is_receptacle_kind(kind: str, ancestors: dict[str, list[str]]) -> bool:
    lineage = [kind, *ancestors.get(kind, [])]
    return "c" in lineage or "s" in lineage


def _clean(feedback: str) -> str:
    """TextWorld's reply without the prompt line, status bar and restart question."""
    text = feedback.split("Would you like to RESTART")[0]
    lines = (ln.strip() for ln in text.splitlines())
    return " ".join(ln for ln in lines if ln and not ln.startswith(">"))


_ADMISSIBLE = (
    ("open", re.compile(r"open (.+)")),
    ("close", re.compile(r"close (.+)")),
    ("take", re.compile(r"take (.+?)(?: from (.+))?")),
    ("insert", re.compile(r"insert (.+?) into (.+)")),
    ("puton", re.compile(r"put (.+?) on (.+)")),
)


class TextWorldEnv(Environment):
    """Implements the Environment protocol over a TextWorld game file (.z8 with its .json)."""

    COPY_UNSUPPORTED = "its world is the state of TextWorld's Frotz process"

    def __init__(self) -> None:
        self.game_path: Path | None = None
        self._env: Any = None
        self._gs: Any = None
        self.facts = Facts()
        self._start = Facts()
        self._rec_ids: dict[str, str] = {}
        """TextWorld name -> id, receptacles"""
        self._obj_ids: dict[str, str] = {}
        """TextWorld name -> id, items"""
        self._names: dict[str, str] = {}
        """id -> TextWorld name"""
        self._types: dict[str, str] = {}
        """id -> kitchen type"""
        self._openable: set[str] = set()
        self._containers: set[str] = set()
        self._rec_pos: dict[str, Position] = {}
        self.position: Position = (0.0, 0.0, 0.0)
        self.location: str | None = None
        self.gripper: str | None = None
        self.lost = False
        self.won = False
        self.start_state: TextWorldState | None = None

    # ----------------------------------------------------------------- episode
    def reset(self, scene: str, seed: int | None = None, *,
              options: ResetOptions | None = None) -> Observation:
        """Start the game at path `scene`. A generated game fixes its world, so `seed`
        is accepted for the protocol and ignored (make another game for another world);
        there are no options."""
        self.reset_options(options)
        import textworld  # optional extra: imported only when a TextWorld game is played

        self.close()
        path = Path(scene)
        if not path.exists():
            raise FileNotFoundError(f"no TextWorld game at {path}")
        metadata = check_game(path)
        # The inventory and every entity are read from the facts (`in(x, I)`), the
        # structured form; `game` gives the type hierarchy (oven is a container).
        infos = textworld.EnvInfos(
            facts=True, admissible_commands=True, lost=True, won=True, game=True
        )
        try:
            self._env = textworld.start(str(path), request_infos=infos)
            self._gs = self._env.reset()
        except Exception as e:  # TextWorld's own reading of a file the user gave
            with contextlib.suppress(Exception):
                self.close()
            raise GameFileError(f"{path}: TextWorld cannot start this game ({metadata.name} "
                                f"may not be its metadata): {type(e).__name__}: {e}") from None
        if self._gs.facts is None:
            raise GameFileError(f"{path}: TextWorld read no facts from {metadata.name}")
        self.game_path = path
        self.facts = read_facts(self._gs.facts)
        self._start = self.facts
        if len(self.facts.rooms) != 1:
            raise ValueError(
                f"{path}: {len(self.facts.rooms)} rooms; the adapter plays one-room games "
                "(tw-make tw-cooking --go 1)"
            )
        self._index(self._gs.game)
        self.position = (0.0, 0.0, 0.0)
        self.location = None
        self.gripper = None
        self.lost = self.won = False
        self._unpack()
        self.start_state = self.world_state()
        return self.observe()

    def _unpack(self) -> None:
        """The robot starts with an empty gripper; with `--take` below `--recipe`, a game
        starts some ingredients in the player's inventory: put them on the counter (or
        the first supporter) before the episode begins."""
        held = sorted(n for n, h in self.facts.holder.items() if h == INVENTORY)
        if not held:
            return
        supporters = sorted(r for r in self._rec_pos if r not in self._containers)
        counters = [r for r in supporters if self._types[r] == "CounterTop"]
        target = (counters or supporters or [None])[0]
        for name in held:
            cmd = f"put {name} on {self._names[target]}" if target else f"drop {name}"
            ok, reply = self._send(cmd)
            if not ok:
                raise RuntimeError(f"cannot unpack the starting inventory: {cmd!r}: {reply}")
        self._start = self.facts

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None

    def _index(self, game: Any) -> None:
        """Give every receptacle and item its kitchen type, id and (receptacles) position."""
        types = game.kb.types
        ancestors = {k: list(types.get_ancestors(k)) for k in set(self.facts.kinds.values())
                     if k not in _NOT_THINGS and k in types.types}
        self._rec_ids, self._obj_ids, self._names, self._types = {}, {}, {}, {}
        self._openable, self._containers = set(), set()
        room = next(iter(self.facts.rooms))
        for name, kind in sorted(self.facts.kinds.items()):
            if kind in _NOT_THINGS or kind not in ancestors:
                continue
            lineage = [kind, *ancestors[kind]]
            is_rec = _is_receptacle_kind(kind, ancestors) and self.facts.holder.get(name) == room
            if not is_rec and "o" not in lineage:
                continue
            ktype = kitchen_type(name, "c" if "c" in lineage else "s", is_rec)
            ident = make_id(ktype, name)
            if ident in self._names:  # two names, one hash prefix: fall back to a longer one
                ident = f"{ktype}_{hashlib.sha256(name.encode()).hexdigest()[:16]}"
            (self._rec_ids if is_rec else self._obj_ids)[name] = ident
            self._names[ident] = name
            self._types[ident] = ktype
            if is_rec and "c" in lineage:
                self._containers.add(ident)
                if name in self.facts.open or name in self.facts.closed:
                    self._openable.add(ident)
        recs = sorted(self._rec_ids.values())
        self._rec_pos = {}
        for i, rid in enumerate(recs):
            angle = 2 * math.pi * i / max(len(recs), 1)
            self._rec_pos[rid] = (
                round(RING_RADIUS_M * math.cos(angle), 3),
                0.9,
                round(RING_RADIUS_M * math.sin(angle), 3),
            )

    # ------------------------------------------------------------- perception
    def _parent(self, item: str, facts: Facts | None = None) -> str:
        """Receptacle id, GRIPPER, or "" (on the floor, or nowhere yet) for an item name."""
        holder = (facts or self.facts).holder.get(item, "")
        if holder == INVENTORY:
            return GRIPPER
        return self._rec_ids.get(holder) or self._obj_ids.get(holder) or ""

    def _accessible(self, rid: str, facts: Facts | None = None) -> bool:
        return rid not in self._openable or self._names[rid] not in (facts or self.facts).closed

    def _visible_item(self, item: str, facts: Facts | None = None) -> bool:
        parent = self._parent(item, facts)
        if parent == GRIPPER:
            return True
        return parent in self._rec_pos and self._accessible(parent, facts)

    def _contents(self, ident: str) -> tuple[str, ...]:
        return tuple(sorted(oid for name, oid in self._obj_ids.items()
                            if self._parent(name) == ident))

    def observe(self) -> Observation:
        recs = []
        for rid in sorted(self._rec_pos):
            openable = rid in self._openable
            recs.append(ReceptacleView(
                id=rid,
                type=self._types[rid],
                position=self._rec_pos[rid],
                distance=round(distance(self.position, self._rec_pos[rid]), 2),
                openable=openable,
                visible=True,
                is_open=self._accessible(rid) if openable else None,
                contents=self._contents(rid) if self._accessible(rid) else None,
            ))
        objs = []
        for name, oid in sorted(self._obj_ids.items(), key=lambda kv: kv[1]):
            if not self._visible_item(name):
                continue
            objs.append(ObjectView(
                id=oid,
                type=self._types[oid],
                parent=self._parent(name),
                pickupable=True,
                sliceable=name in self.facts.cuttable,
                is_sliced=name in self.facts.cut,
            ))
        return Observation(
            location=self.location,
            position=self.position,
            gripper=self.gripper,
            receptacles=tuple(recs),
            objects=tuple(objs),
        )

    # ---------------------------------------------------------------- actions
    def _send(self, command: str) -> tuple[bool, str]:
        """Run one TextWorld command: (was it admissible, TextWorld's cleaned reply)."""
        admissible = command in self._gs.admissible_commands
        self._gs, _, _ = self._env.step(command)
        self.facts = read_facts(self._gs.facts)
        self.lost = self.lost or bool(self._gs.lost)
        self.won = self.won or bool(self._gs.won)
        return admissible, _clean(self._gs.feedback)

    def _put_command(self, item: str, rid: str) -> str:
        rname = self._names[rid]
        if rid in self._containers:
            return f"insert {item} into {rname}"
        return f"put {item} on {rname}"

    def _result(self, ok: bool, error: str, commands: list[str], reply: str) -> StepResult:
        info: dict[str, Any] = {"commands": commands, "feedback": reply}
        if self.lost:
            info["lost"] = True
            return StepResult(self.observe(), False, error or f"the game is lost: {reply}",
                              done=True, info=info)
        return StepResult(self.observe(), ok, "" if ok else error, done=self.won, info=info)

    def _check(self, a: MotorAction) -> str | None:
        """Adapter rules (known ids, one-object gripper, knife to slice); TextWorld judges
        the rest."""
        if error := checks.unknown_id(a, self._names.__contains__):
            return error
        t = a.target
        if a.verb == "move":
            return checks.move_error(a, self._rec_pos, self.location)
        if a.verb in ("toggle_on", "toggle_off"):
            return checks.toggle_error(a, False, False)  # TextWorld has nothing to toggle
        if a.verb in ("pickup", "put", "slice") and t in self._rec_pos:
            return checks.receptacle_error(a)
        if a.verb == "pickup":
            return checks.pickup_error(a, self.gripper)
        if a.verb == "put":
            if error := checks.put_error(a, self.gripper):
                return error
            if a.receptacle not in self._rec_pos:
                return f"{a.receptacle} is not a receptacle"
        if a.verb == "slice":
            if error := checks.knife_error(a, self.gripper and self._types[self.gripper]):
                return error
            if t == self.gripper:
                return f"{t} cannot slice itself"
        return None

    def step(self, action: str) -> StepResult:
        if self._env is None:
            raise RuntimeError("call reset(game_path) before step()")
        if self.lost or self.won:
            reason = "lost" if self.lost else "won"
            return StepResult(self.observe(), False, f"the game is over ({reason})", done=True,
                              info={"lost": self.lost})
        try:
            a = parse_action(action)
        except ActionParseError as e:
            return StepResult(self.observe(), False, str(e))
        error = self._check(a)
        if error is not None:
            return StepResult(self.observe(), False, error)
        t = a.target
        name = self._names[t]
        match a.verb:
            case "move":
                self.position = self._rec_pos[t]
                self.location = t
                return StepResult(self.observe(), True)
            case "open" | "close":
                cmd = f"{a.verb} {name}"
                ok, reply = self._send(cmd)
                return self._result(ok, reply, [cmd], reply)
            case "pickup":
                holder = self.facts.holder.get(name, "")
                cmd = f"take {name} from {holder}" if holder in self._rec_ids else f"take {name}"
                ok, reply = self._send(cmd)
                ok = ok and self.facts.holder.get(name) == INVENTORY
                if ok:
                    self.gripper = t
                return self._result(ok, reply, [cmd], reply)
            case "put":
                cmd = self._put_command(name, a.receptacle or "")
                ok, reply = self._send(cmd)
                ok = ok and self.facts.holder.get(name) != INVENTORY
                if ok:
                    self.gripper = None
                return self._result(ok, reply, [cmd], reply)
            case "slice":
                return self._slice(t, name)
        return StepResult(self.observe(), False, f"unsupported action {a.verb}")

    def _slice(self, oid: str, name: str) -> StepResult:
        """Take O, cut it with the held knife, put it back where it was (see module doc)."""
        knife = self._names[self.gripper or ""]
        holder = self.facts.holder.get(name, "")
        back = self._rec_ids.get(holder)
        take = f"take {name} from {holder}" if back else f"take {name}"
        commands = [take]
        ok, reply = self._send(take)
        if not ok or self.facts.holder.get(name) != INVENTORY:
            return self._result(False, reply, commands, reply)
        cut = f"slice {name} with {knife}"
        commands.append(cut)
        ok, cut_reply = self._send(cut)
        ok = ok and name in self.facts.cut
        if not self.lost:
            restore = self._put_command(name, back) if back else f"drop {name}"
            commands.append(restore)
            self._send(restore)
        return self._result(ok, cut_reply, commands, cut_reply)

    def legal_actions(self) -> list[str]:
        """Admissible TextWorld commands in the paper's wording, plus the adapter's own:
        moves, and slicing whatever could be taken while the knife is held."""
        if self._env is None or self.lost or self.won:
            return []
        out = [format_action(MotorAction("move", r)) for r in sorted(self._rec_pos)
               if r != self.location]
        found: set[str] = set()
        takeable: set[str] = set()
        ids = {**self._rec_ids, **self._obj_ids}
        for cmd in self._gs.admissible_commands:
            for verb, pattern in _ADMISSIBLE:
                m = pattern.fullmatch(cmd)
                if not m:
                    continue
                x, y = m.group(1), m.group(2) if m.lastindex and m.lastindex > 1 else None
                if x not in ids or (y is not None and y not in ids):
                    break
                if verb in ("open", "close"):
                    found.add(f"{verb} {ids[x]}")
                elif verb == "take":
                    takeable.add(ids[x])
                    if self.gripper is None:
                        found.add(f"pick up {ids[x]}")
                elif self.gripper == ids[x] and y in self._rec_ids:
                    prep = "in" if verb == "insert" else "on"
                    found.add(f"put {ids[x]} {prep} {ids[y]}")
                break
        if self.gripper is not None and self._types[self.gripper] in catalog.KNIFE_TYPES:
            for name, oid in self._obj_ids.items():
                if oid in takeable and name in self.facts.cuttable and name not in self.facts.cut:
                    found.add(f"slice {oid}")
        return out + sorted(found)

    # ------------------------------------------------------------ ground truth
    def world_state(self) -> TextWorldState:
        """Ground truth from TextWorld's facts, for goal checkers only."""
        return TextWorldState(
            receptacles={rid: self._types[rid] for rid in self._rec_pos},
            objects={
                oid: (self._types[oid], self._parent(name), name in self.facts.cut)
                for name, oid in self._obj_ids.items()
                if self._parent(name)
            },
            gripper=self.gripper,
            visible=frozenset(oid for name, oid in self._obj_ids.items()
                              if self._visible_item(name)),
            lost=self.lost,
        )

    def safe_to_slice(self) -> list[str]:
        """Ids of items that can be sliced without losing: cuttable, uncut, and either not
        in the recipe or in it with `slice` as its cut (TextWorld's cooking rules)."""
        return sorted(
            oid for name, oid in self._obj_ids.items()
            if name in self._start.cuttable and name not in self._start.cut
            and self._start.recipe_cut.get(name, "sliced") == "sliced"
        )

    def tw_name(self, ident: str) -> str:
        """The TextWorld name behind an id (for logs and task posing)."""
        return self._names[ident]



__all__ = ["TextWorldEnv", "TextWorldState", "read_facts", "kitchen_type", "make_id"]
