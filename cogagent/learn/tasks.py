"""Where a bootstrap's attempts come from: the environment's own task source.

A task source poses one attempt of a family: which scene to reset and the task to give
the agent there, and whether the task is impossible (then the right ending is `quit`).

- SceneTasks: one scene, or several (a kitchen, an AI2THOR scene, a user's adapter's
  scene): the reset with the attempt's seed makes the world, and the family's slots are
  filled from it (curriculum.fill_family: the experimenter reads the ground truth, never
  the agent). Every third find attempt poses a target the world lacks. With one scene
  this is exactly what the bootstrap has always done.
- GameTasks: TextWorld games (`--games DIR`): each family's valid tasks of every game
  (sim.tw_games.game_tasks; a slice in a game with no knife is posed as impossible),
  in an order the seed shuffles; a family no game lists is filled from the games'
  worlds as SceneTasks fills it.

A family the environment has nothing to pose on (no sliceable thing in any scene) is
NotPosable: the bootstrap records it as not posed, says why, and goes on.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..sim.families import family_of, family_regex, task_match
from ..sim.types import Environment, Observation
from .curriculum import fill_family

ABSENT_EVERY = 3
"""Every third attempt of a find family poses a target the kitchen lacks, so that ending
with `quit` is learned too (the evaluation poses one absent target in five)."""


def absent_attempt(family: str, attempt: int) -> bool:
    return family_of(family) == "find" and attempt % ABSENT_EVERY == 0


class NotPosable(ValueError):
    """The environment has nothing to pose a task of this family on; the message says
    why."""


@dataclass(frozen=True)
class Posed:
    """One attempt as posed: reset `scene` with the attempt's seed and give `task`."""

    scene: str
    task: str
    absent: bool
    """The task cannot be achieved here: the right ending is `quit`."""
    observation: Observation


class SceneTasks:
    """Tasks filled from the world a scene's reset makes (see the module doc)."""

    def __init__(self, scenes: Sequence[str]):
        if not scenes:
            raise ValueError("a task source needs at least one scene")
        self.scenes = [str(s) for s in scenes]

    def pose(self, env: Environment, family: str, family_index: int, attempt: int,
             seed: int) -> Posed:
        """The attempt's scene, from the attempt's number (one scene: always it); where the
        family cannot be filled there, the next scenes in turn. NotPosable where none
        can."""
        absent = absent_attempt(family, attempt)
        start = (attempt - 1) % len(self.scenes)
        why = ""
        for scene in self.scenes[start:] + self.scenes[:start]:
            obs = env.reset(scene, seed)
            for lacking in ((absent, False) if absent else (False,)):
                try:
                    task = fill_family(family, env.world_state(), random.Random(seed),
                                       absent=lacking)
                except ValueError as e:
                    why = str(e)
                    continue
                return Posed(scene, task, lacking, obs)
        where = (f"any of {len(self.scenes)} scenes" if len(self.scenes) > 1 else
                 f"scene {self.scenes[0]}" if self.scenes[0] else "this environment")
        raise NotPosable(f"{why} (in {where})")


class GameTasks(SceneTasks):
    """TextWorld games' own valid tasks (see the module doc)."""

    def __init__(self, games: Sequence[str | Path], seed: int = 0):
        from ..sim.tw_games import game_tasks

        super().__init__([str(g) for g in games])
        self.seed = seed
        self.listed: list[tuple[str, str, bool]] = []
        """(game, task, possible) for every valid task of every game, in game order."""
        for g in self.scenes:
            tasks = game_tasks(g)
            self.listed += [(g, t, t not in tasks.impossible) for t in tasks.all()]

    def tasks_of(self, family: str, family_index: int) -> list[tuple[str, str, bool]]:
        """The games' tasks of `family`, in the order this run's seed gives."""
        regex = family_regex(family)
        mine = [x for x in self.listed if task_match(x[1], regex) is not None]
        random.Random(self.seed * 10_000 + family_index).shuffle(mine)
        return mine

    def pose(self, env: Environment, family: str, family_index: int, attempt: int,
             seed: int) -> Posed:
        mine = self.tasks_of(family, family_index)
        if not mine or absent_attempt(family, attempt):  # an absent target: filled
            return super().pose(env, family, family_index, attempt, seed)
        game, task, possible = mine[(attempt - 1) % len(mine)]
        return Posed(game, task, not possible, env.reset(game, seed))


TaskSource = SceneTasks
"""What the bootstrap takes: SceneTasks or one of its kind."""

__all__ = ["ABSENT_EVERY", "GameTasks", "NotPosable", "Posed", "SceneTasks", "TaskSource",
           "absent_attempt"]
