"""The paper's evaluation protocol as a list of episodes (paper, Experiments).

In a kitchen (default: the testing kitchen, not the one the rules were learned in):

- `find a/an <object>`: 5 targets x 3 shuffles of the initial object locations. Four
  targets exist in the kitchen, one does not (there the right ending is `quit`).
- `slice a/an <object>`: 5 sliceable targets x 3 shuffles.
- `clear the countertops`: 3 trials, each with 5 objects starting on the countertops;
  success is counted per object relocated (15 per agent).

Targets come from the kitchen's data file, deterministically:

- slice: the sliceable object types in the order the kitchen file first lists them,
  the first five (test_kitchen: apple, tomato, lettuce, potato, bread);
- find, present: the pickupable types in file order that are neither slice targets nor
  knives (the slicing tool), the first four (test_kitchen: egg, mug, cup, bowl — mug and
  cup both, the pair the paper's action-only agent confused);
- find, absent: the first pickupable type of the simulator's catalog that the kitchen
  does not hold and that is not the product of slicing (test_kitchen: fork).

A kitchen with fewer candidates gets fewer targets. In AI2THOR, which has no kitchen
file, the types come from the scene's objects after one reset, in id order, and the
countertops hold whatever the shuffle puts there.

Trial t (0, 1, 2) of every target uses the shuffle seed `seed + t`, so both agents, and
every target, meet the same three layouts. In the embedded kitchen every shuffle also
nests objects (in bowls, on plates, in mugs) and adds a twin of one object
(`KITCHEN_SHUFFLE`; for clearing, a twin of a countertop object), the seed deciding
which; the agent's own softmax generator is seeded with the same number. On TextWorld
the protocol is every game's valid tasks (`cogagent.sim.tw_games.game_tasks`), one trial
each, since a game fixes its world; a slice in a game with no knife is posed as
impossible (the right ending is `quit`).

Every episode is scored by `cogagent.sim.goals.score_episode`, the rule `cogagent run`
uses too; a task the world makes impossible is counted apart in each row
(`impossible`).
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ..sim.families import FAMILY, TASK_FAMILIES, family_of

FAMILIES = {f.name: f.pattern for f in TASK_FAMILIES if f.evaluated}
"""Short name -> task family, in the order results are reported."""

FIND_PRESENT = 4
FIND_ABSENT = 1
SLICE_TARGETS = 5
TRIALS = 3
CLEAR_TRIALS = 3
CLEAR_OBJECTS = 5
KITCHEN_SHUFFLE = {"nesting": True, "twins": 1}
"""What every shuffle of the embedded kitchen adds (KitchenSim.reset): objects inside
bowls, on plates, in mugs, and a twin of one object, so that rules must handle both."""


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode of the protocol for one agent. Everything that decides what happens
    in it is here, so the same spec gives the same episode in any process."""

    agent: str
    family: str
    """Short family name: find, slice, place, clear."""
    task: str
    trial: int
    seed: int | None
    """Shuffle seed of the kitchen (None: the world as the scene/game fixes it)."""
    scene: str
    """Kitchen name or file, or a TextWorld game path."""
    agent_seed: int = 0
    reset: dict[str, Any] = field(default_factory=dict)
    """Extra keyword arguments for `env.reset` (countertop_objects for clearing)."""
    possible: bool | None = None
    """Can the task be achieved here? False: the right ending is `quit`; None: the
    start state decides (`sim.goals.possible`). Scored and counted apart."""
    env: str = "kitchen"

    @property
    def key(self) -> str:
        """A stable, file-name-safe identifier of this episode."""
        scene = Path(self.scene).stem if self.env == "textworld" else self.scene
        slug = re.sub(r"[^a-z0-9]+", "-", self.task.lower()).strip("-")
        base = f"{self.family}/{_safe(scene)}__{slug}__t{self.trial}"
        if self.env == "textworld":  # two games may share a stem
            base += "__" + hashlib.sha1(self.scene.encode()).hexdigest()[:6]
        return f"{self.agent}/{base}"

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["key"] = self.key
        return d


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text)


def family_name(short: str) -> str:
    return FAMILIES.get(short, short)


# ------------------------------------------------------------------ kitchen targets
@dataclass(frozen=True)
class Targets:
    find_present: tuple[str, ...]
    find_absent: tuple[str, ...]
    slice: tuple[str, ...]


def scene_types(scene: str) -> list[str]:
    """The object types of an embedded kitchen, in the order its file first lists them."""
    from ..sim.scene_file import load_scene

    out: list[str] = []
    for o in load_scene(scene).objects:
        if o.type not in out:
            out.append(o.type)
    return out


def kitchen_targets(scene: str, types: Sequence[str] | None = None) -> Targets:
    """The object types the protocol names in this kitchen (see the module docstring).
    `types` (in order) stands in for the kitchen file where there is none (AI2THOR)."""
    from ..sim import catalog

    in_file = list(types) if types is not None else scene_types(scene)

    def props(t: str) -> catalog.ObjectType | None:
        return catalog.OBJECT_TYPES.get(t)

    slice_ = [t for t in in_file if (p := props(t)) is not None and p.sliceable]
    slice_ = slice_[:SLICE_TARGETS]
    present = [t for t in in_file if (p := props(t)) is not None and p.pickupable
               and t not in slice_ and t not in catalog.KNIFE_TYPES][:FIND_PRESENT]
    products = {p.slices_into for p in catalog.OBJECT_TYPES.values() if p.sliceable}
    absent = [t for t, p in catalog.OBJECT_TYPES.items() if p.pickupable
              and t not in in_file and t not in products][:FIND_ABSENT]
    return Targets(tuple(present), tuple(absent), tuple(slice_))


def task_words(type_name: str) -> str:
    """`SaltShaker` -> `salt shaker`: a type as a task names it."""
    from ..sim.tw_games import words

    return words(type_name)


def kitchen_protocol(
    scene: str = "test_kitchen",
    agents: Sequence[str] = ("bootstrapped",),
    *,
    seed: int = 0,
    families: Iterable[str] = ("find", "slice", "clear"),
    trials: int = TRIALS,
    clear_objects: int | None = CLEAR_OBJECTS,
    types: Sequence[str] | None = None,
    env: str = "kitchen",
) -> list[EpisodeSpec]:
    """Every episode of the paper's protocol in a kitchen, for every agent, in order.
    `families` and `trials` reduce it (the default is the full protocol).
    `clear_objects=None` leaves the countertops as the shuffle makes them (AI2THOR's
    reset has no such option)."""
    fams = list(families)
    unknown = [f for f in fams if f not in ("find", "slice", "clear")]
    if unknown:
        raise ValueError(f"the kitchen protocol has no family {unknown[0]!r}; "
                         "use find, slice, clear")
    tg = kitchen_targets(scene, types)
    todo: list[tuple[str, str, bool | None, dict[str, Any]]] = []
    # The embedded kitchen nests objects and adds a twin in every shuffle (AI2THOR's own
    # scenes nest objects already; its reset takes no options).
    world = dict(KITCHEN_SHUFFLE) if env == "kitchen" else {}
    find, slice_ = FAMILY["find"], FAMILY["slice"]
    if "find" in fams:
        todo += [("find", find.fill(object=task_words(t)), True, world) for t in tg.find_present]
        todo += [("find", find.fill(object=task_words(t)), False, world) for t in tg.find_absent]
    if "slice" in fams:
        todo += [("slice", slice_.fill(object=task_words(t)), True, world) for t in tg.slice]
    if "clear" in fams:
        todo.append(("clear", FAMILY["clear"].fill(), None,
                     world if clear_objects is None else
                     {**world, "countertop_objects": clear_objects}))
    out = []
    for agent in agents:
        for fam, task, present, reset in todo:
            for t in range(trials):
                out.append(EpisodeSpec(agent=agent, family=fam, task=task, trial=t,
                                       seed=seed + t, scene=scene, agent_seed=seed + t,
                                       reset=dict(reset), possible=present,
                                       env=env))
    return out


def textworld_protocol(
    games: Sequence[str | Path],
    agents: Sequence[str] = ("bootstrapped",),
    *,
    seed: int = 0,
    families: Iterable[str] = ("find", "slice", "place", "clear"),
) -> list[EpisodeSpec]:
    """Every valid task of every game, once per agent (a game fixes its world); the
    impossible ones (slicing with no knife) are posed with `quit` the right ending."""
    from ..sim.tw_games import game_tasks

    fams = set(families)
    out = []
    for g in games:
        tasks = game_tasks(g)
        for task in tasks.all():
            fam = family_of(task)
            if fam not in fams:
                continue
            for agent in agents:
                out.append(EpisodeSpec(agent=agent, family=fam, task=task, trial=0,
                                       seed=None, scene=str(g), agent_seed=seed,
                                       possible=task not in tasks.impossible,
                                       env="textworld"))
    return out


def find_games(games_dir: str | Path) -> list[Path]:
    """The TextWorld games (*.z8, *.ulx) in a folder, sorted."""
    d = Path(games_dir)
    if not d.is_dir():
        raise FileNotFoundError(f"{d}: no such folder of TextWorld games")
    games = sorted(p for p in d.iterdir() if p.suffix in (".z8", ".ulx"))
    if not games:
        raise FileNotFoundError(f"{d}: no TextWorld games (*.z8, *.ulx) here")
    return games
