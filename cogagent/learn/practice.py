"""Practice: learn the utilities of given rules, with no model and no new rule.

The paper's answer to rules that all start at utility 1.0 and a softmax that wanders
between them is utility learning (Production Reinforcement): every rule on the shortest
path to a `done` is backed up with gamma^dt. Bootstrapping learns utilities only for the
rules it writes; `practice` runs the curriculum over the training kitchen with an existing
rule set (the hand-written rules, say), so that they too learn which of them ends a task
sooner. Nothing else changes: the rules, their conditions and actions are copied as they
are, and `utilities.json` is what is learned.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..engine.episode import run_episode
from ..outdir import claim
from ..productions.memory import ProceduralMemory, load_end_conditions, ruleset_path
from .curriculum import fill_family, load_curriculum, start_options


@dataclass(frozen=True)
class PracticeEpisode:
    task: str
    seed: int
    ended_by: str
    steps: int


def practice(rules: str | Path | None, out: str | Path, *, scene: str = "train_kitchen",
             curriculum: list[str] | None = None, attempts: int = 10, seed: int = 0,
             max_steps: int = 150, options: dict[str, Any] | None = None
             ) -> list[PracticeEpisode]:
    """Copy the rule set to `out` and learn its utilities over `attempts` instances of
    every curriculum family, each in the kitchen shuffled with its own seed (and reset
    `options`, e.g. the protocol's nesting and twins). Returns what each episode did."""
    from ..envs import open_env

    src = ruleset_path(rules)
    memory = ProceduralMemory.load(src)
    out = claim(out, "practice")  # never a bootstrap's folder: its rules would be replaced
    memory.save(out)  # the rules as they are, then their utilities as they are learned
    ends = load_end_conditions(src)
    done: list[PracticeEpisode] = []
    with open_env("kitchen") as env:
        for fi, family in enumerate(curriculum or load_curriculum()):
            for attempt in range(attempts):
                s = seed + 1000 * fi + attempt
                reset = dict(options or {})
                for key, value in start_options(family):
                    reset.setdefault(key, value)
                env.reset(scene, s, options=reset)
                task = fill_family(family, env.world_state(), random.Random(s))
                ep = run_episode(env, scene, task, memory, seed=s, agent_seed=s,
                                 max_steps=max_steps, learn_utilities=True,
                                 end_conditions=ends, options=reset)
                done.append(PracticeEpisode(task, s, ep.ended_by, ep.steps))
    memory.save_utilities()
    return done


__all__ = ["PracticeEpisode", "practice"]
