"""Make a labelled decision set: the `dev` or the `test` split of the decision benchmark.

Runs the hand-written rules over the curriculum's five families in the given kitchens
and TextWorld games, and records every decision state with the reference policy's
labels (cogagent.learn.decision_set). To reach states off the reference trajectory, an
episode sometimes takes a few random legal motor actions before the rules go on (those
states are marked `off_trajectory`). Items whose every legal option is acceptable, and
states where no rule of the task applies (no label), are dropped; duplicates too. A
stratified `quick` subset is marked for `bench_decisions.py --quick`.

The two splits (`bench_decisions.py --split dev|test`), made by this script alone:

* `dev`, benchmarks/data/decisions.jsonl: the training and testing kitchens (seeds 1-3)
  and tw-cooking games of seeds 1-4. Prompts, views and option filters were chosen on it.

      python -m cogagent.sim.tw_games --out /tmp/twgames --seeds 1 2 3 4
      python benchmarks/make_decisions.py --games /tmp/twgames \
          --out benchmarks/data/decisions.jsonl

  The committed dev file was made so at c911e01 (2026-12-15; two labels fixed in
  d864ee9) and is kept as it is, the set everything so far was chosen on: the code it
  runs has changed since, so the same command now makes another sample of the same
  kitchens, games and families (on 2026-12-24, 5 of its 350 items are the committed
  ones). tests/test_decision_set.py recomputes every stored label with today's rules.

* `test`, benchmarks/data/decisions_test.jsonl: the held-out kitchen (seeds 1-3; its file
  is used nowhere else) and tw-cooking games of seeds 101-104 (no other part of the
  project makes them; the TextWorld evaluation uses 1-20). Nothing is tuned on it:
  report it, choose on dev.

      python -m cogagent.sim.tw_games --out /tmp/twgames_test --seeds 101 102 103 104
      python benchmarks/make_decisions.py --kitchens heldout_kitchen \
          --games /tmp/twgames_test --out benchmarks/data/decisions_test.jsonl
"""

from __future__ import annotations

import argparse
import hashlib
import json
import random
import sys
from collections import Counter
from pathlib import Path

from cogagent.engine.agent import Agent, DecisionRequest
from cogagent.learn.curriculum import fill_family, load_curriculum, start_options
from cogagent.learn.decision_set import capture, handwritten, kind_of, label, short_family
from cogagent.productions.base import MOTOR_PREFIX

KITCHENS = ("train_kitchen", "test_kitchen")
"""The dev split's kitchens (the default of --kitchens)."""
QUICK_PER_BUCKET = 2
"""Quick items per (family, done/quit/other) bucket."""


class Recorder(Agent):
    """The hand-written agent, recording each decision state before it steps; with
    probability `wander` per step it takes 1-3 random legal motor actions instead."""

    def __init__(self, *a, wander: float = 0.0, wander_rng: random.Random, sink: list,
                 tag: dict, **kw):
        super().__init__(*a, **kw)
        self.wander = wander
        self.wrng = wander_rng
        self.sink = sink
        self.tag = tag
        self.left = 0
        self.off = False

    def _step(self, env, result) -> bool:
        frame = self.stack.top
        state = self.state()
        blocked = frame.blacklist.get(state, set())
        opts = [o for o in self.options(env) if o not in blocked]
        request = DecisionRequest(self.situation(), opts, sorted(blocked),
                                  "cycle" if blocked else "no_rule", self)
        item = {**self.tag, "step": result.steps, "off_trajectory": self.off,
                **capture(request), **label(request)}
        self.sink.append(item)
        if self.left == 0 and self.wander and self.wrng.random() < self.wander:
            self.left = self.wrng.randint(1, 3)
        if self.left:
            self.left -= 1
            self.off = True
            motor = [o for o in opts if o.startswith(MOTOR_PREFIX)
                     and not o.startswith(MOTOR_PREFIX + "slice")]
            if motor:
                action = self.wrng.choice(motor)
                return self._execute(env, result, state, None, action, "random", False)
        return super()._step(env, result)


def episode(env, scene: str, task: str, seed: int | None, wander: float, rng: random.Random,
            tag: dict, reset_kwargs: dict | None = None, max_steps: int = 60) -> list[dict]:
    obs = env.reset(scene, seed, options=reset_kwargs)
    sink: list[dict] = []
    # revisits kept: its random wandering (and so the labelled sets and the worked
    # examples made from them) stays as it was made before the engine left them out
    agent = Recorder(handwritten(), seed=seed or 0, learn_utilities=False, wander=wander,
                     avoid_revisits=False,
                     wander_rng=rng, sink=sink, tag={**tag, "task_root": task, "seed": seed})
    agent.run(env, task, max_steps=max_steps, observation=obs)
    return sink


def kitchen_items(rng: random.Random, seeds: list[int],
                  kitchens: tuple[str, ...] = KITCHENS) -> list[dict]:
    from cogagent.sim.kitchen import KitchenSim

    families = load_curriculum()
    out: list[dict] = []
    for scene in kitchens:
        env = KitchenSim()
        for seed in seeds:
            env.reset(scene, seed)
            world = env.world_state()
            tasks = [fill_family(f, world, rng) for f in families for _ in range(2)]
            tasks.append("find a/an winebottle")  # absent: quit is right at the end
            for task in dict.fromkeys(tasks):
                kw = dict(start_options(task)) or None
                for wander in (0.0, 0.25):
                    out += episode(env, scene, task, seed, wander, rng,
                                   {"env": "kitchen", "scene": scene}, kw, max_steps=150)
    return out


def textworld_items(rng: random.Random, games: Path) -> list[dict]:
    from cogagent.sim.textworld_env import TextWorldEnv
    from cogagent.sim.tw_games import game_tasks

    out: list[dict] = []
    for game in sorted(games.glob("*.z8")):
        gt = game_tasks(game)
        tasks = [*gt.find[:2], *gt.slice[:1], *gt.place[:2], *gt.clear,
                 "find a/an winebottle"]
        env = TextWorldEnv()
        for task in tasks:
            for wander in (0.0, 0.25):
                out += episode(env, str(game), task, None, wander, rng,
                               {"env": "textworld", "scene": game.name}, max_steps=150)
        env.close()
    return out


def key(item: dict) -> str:
    k = {x: item[x] for x in ("stack", "knowledge", "blacklisted", "options")}
    k["history"] = [h[0] for h in item["history"][-8:]]
    return hashlib.sha1(json.dumps(k, sort_keys=True).encode()).hexdigest()[:12]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="benchmarks/data/decisions.jsonl")
    p.add_argument("--kitchens", nargs="+", default=list(KITCHENS),
                   help="shipped kitchens by name, or kitchen files (default: the dev "
                   "split's)")
    p.add_argument("--games", type=Path, help="a folder of TextWorld games (tw_games)")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3],
                   help="seeds of each kitchen's shuffle")
    p.add_argument("--seed", type=int, default=0, help="seed of tasks and random actions")
    p.add_argument("--per-family", type=int, default=70,
                   help="most items kept per family (sampled, done/quit items first)")
    args = p.parse_args(argv)
    rng = random.Random(args.seed)
    raw = kitchen_items(rng, args.seeds, tuple(args.kitchens))
    if args.games:
        raw += textworld_items(rng, args.games)
    seen: set[str] = set()
    items: list[dict] = []
    dropped = Counter()
    for it in raw:
        if not it["acceptable"]:
            dropped["no label"] += 1
            continue
        if len(it["acceptable"]) == len(it["legal"]):
            dropped["every option acceptable"] += 1
            continue
        k = key(it)
        if k in seen:
            dropped["duplicate"] += 1
            continue
        seen.add(k)
        it["id"] = k
        it["family"] = short_family(it["task"])
        it["kind"] = kind_of(it["acceptable"])
        items.append(it)
    by_family: dict[str, list[dict]] = {}
    for it in items:
        by_family.setdefault(it["family"], []).append(it)
    unmatched = [i for i in items if i["unmatched"]]
    print(f"{len(unmatched)} items where a rule's action is not a legal option, e.g. "
          f"{unmatched[0]['unmatched'] if unmatched else None}", file=sys.stderr)
    kept: list[dict] = []
    for _fam, group in sorted(by_family.items()):
        rng.shuffle(group)
        group.sort(key=lambda i: (i["kind"] == "other", i["env"] != "textworld"))
        # done/quit first, then a mix; TextWorld and off-trajectory kept in proportion
        quits = [i for i in group if i["kind"] == "quit"]
        dones = [i for i in group if i["kind"] == "done"]
        cap = args.per_family // 3
        special = quits[: cap // 2] + dones[: cap - min(len(quits), cap // 2)]
        rest = [i for i in group if i["kind"] == "other"]
        rng.shuffle(rest)
        kept += special + rest[: args.per_family - len(special)]
    buckets: Counter = Counter()
    for it in sorted(kept, key=lambda i: i["id"]):
        b = (it["family"], it["kind"])
        it["quick"] = buckets[b] < QUICK_PER_BUCKET
        buckets[b] += 1 if it["quick"] else 0
    kept.sort(key=lambda i: (i["family"], i["env"], i["scene"], i["id"]))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", encoding="utf-8") as f:
        for it in kept:
            it.pop("unmatched", None)
            it["n_legal"] = len(it.pop("legal"))  # build_options gives them again
            f.write(json.dumps(it, sort_keys=True) + "\n")
    c = Counter((i["family"], i["kind"]) for i in kept)
    print(f"{len(kept)} items ({sum(i['quick'] for i in kept)} quick) from {len(raw)} "
          f"states; dropped {dict(dropped)}", file=sys.stderr)
    for (fam, kind), n in sorted(c.items()):
        print(f"  {fam:8s} {kind:6s} {n}", file=sys.stderr)
    print("  env:", dict(Counter(i["env"] for i in kept)), "scene:",
          dict(Counter(i["scene"] for i in kept if i["env"] == "kitchen")),
          "off-trajectory:", sum(i["off_trajectory"] for i in kept), file=sys.stderr)


if __name__ == "__main__":
    main()
