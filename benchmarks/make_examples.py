"""Make the worked examples of the `examples` prompt (prompts/decide_examples.txt).

A small model copies the form of what it has seen more readily than it follows an
instruction, so the `examples` prompt shows it a few decisions answered the reference
policy's way before its own: those of the current task's family (the steps of exploring
differ from those of slicing; one set for all families taught Qwen to copy one answer).
They come from the home kitchen, which neither split of the labelled decision set holds
(dev, benchmarks/data/decisions.jsonl: the training and testing kitchens, TextWorld;
test, decisions_test.jsonl: the held-out kitchen, other games), so the benchmark is not
asked what the examples answer. Each example is one state
the hand-written rules' agent met (make_decisions.Recorder), shown as the `listed` prompt
shows it (short ids), answered with the option the engine fired.

    python benchmarks/make_examples.py            # writes prompts/decide_examples.txt
"""

from __future__ import annotations

import argparse
import random
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_decisions import FAMILIES  # noqa: E402
from make_decisions import episode  # noqa: E402

from cogagent.learn.curriculum import (  # noqa: E402
    fill_family,
    load_curriculum,
    load_descriptions,
    start_options,
)
from cogagent.learn.decision_set import item_request, short_family  # noqa: E402
from cogagent.learn.ids import ShortIds, option_kind  # noqa: E402
from cogagent.learn.selection import build_options  # noqa: E402
from cogagent.learn.views import EXAMPLE_ANSWER, EXAMPLE_SITUATION, messages_for  # noqa: E402
from cogagent.productions.base import DONE, QUIT  # noqa: E402

SCENE = "home_kitchen"
STEPS_PER_FAMILY = 5
"""Examples of steps a family gets (the kinds of step its reference takes in turn), then
one answering done: ~6 situations of ~450 tokens, evaluated once while a task lasts."""
SPREAD = 7
"""After a kind's middle state, every SPREAD-th (several examples of one kind should not
be neighbouring states of one episode)."""


def states(seed: int) -> list[dict]:
    """Every labelled state of the hand-written agent in the home kitchen, on the
    reference trajectory, for two tasks of each family."""
    from cogagent.sim.kitchen import KitchenSim

    rng = random.Random(seed)
    env = KitchenSim()
    env.reset(SCENE, seed)
    world = env.world_state()
    out: list[dict] = []
    for family in load_curriculum():
        for task in dict.fromkeys(fill_family(family, world, rng) for _ in range(2)):
            kw = dict(start_options(task)) or None
            out += episode(env, SCENE, task, seed, 0.0, rng,
                           {"env": "kitchen", "scene": SCENE}, kw, max_steps=150)
    return [s for s in out if s.get("reference")]


def example(item: dict, descriptions: dict[str, str]) -> str | None:
    """The item as a worked example; None where its answer is not among the options the
    listed view shows (a clearing state whose pick-and-place names types the task does
    not): an example should show the choice it makes."""
    req = item_request(item)
    history = [(r.action, r.purpose) for r in req.agent.history]
    name = ShortIds(req.situation.env)
    user = messages_for(req, history, build_options(req, {}), descriptions, "listed",
                        name)[-1].content
    answer = name(item["reference"][0])
    if f" * {answer}\n" not in user:
        return None
    return f"{user.rstrip()}\n{EXAMPLE_ANSWER}\n{answer}\n"


def pick(found: dict[tuple[str, str], list[str]], family: str) -> list[str]:
    """A family's examples: its kinds of step (in the order the reference first takes
    them) in turn until STEPS_PER_FAMILY, then one answering done."""
    kinds = [k for f, k in found if f == family and k not in (DONE, QUIT)]
    taken: dict[str, int] = dict.fromkeys(kinds, 0)
    out: list[str] = []
    while len(out) < STEPS_PER_FAMILY and any(taken[k] < len(found[family, k]) for k in kinds):
        for k in kinds:
            v = found[family, k]
            if taken[k] < len(v) and len(out) < STEPS_PER_FAMILY:
                out.append(v[(taken[k] * SPREAD + len(v) // 2) % len(v)])
                taken[k] += 1
    done = found.get((family, DONE), [])
    return out + done[len(done) // 2:][:1]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="prompts/decide_examples.txt")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    args = p.parse_args(argv)
    descriptions = load_descriptions()
    found: dict[tuple[str, str], list[str]] = {}
    for seed in args.seeds:
        for item in states(seed):
            if (e := example(item, descriptions)) is not None:
                kind = option_kind(item["reference"][0], item_request(item))[0]
                found.setdefault((short_family(item["task"]), kind), []).append(e)
    blocks = []
    for family in FAMILIES:
        chosen = pick(found, family)
        if not chosen:
            print(f"no {family} state in the home kitchen", file=sys.stderr)
            return 1
        blocks += [f"{EXAMPLE_SITUATION} ({family})\n{e}" for e in chosen]
    seeds = " ".join(map(str, args.seeds))
    header = ("# Worked examples shown before the `examples` prompt's own situation "
              "(cogagent/learn/views.py),\n# per family of the current task. Made by: "
              f"python benchmarks/make_examples.py --seeds {seeds}\n# (home kitchen; the "
              "reference policy's answers).\n")
    Path(args.out).write_text(header + "\n".join(blocks), encoding="utf-8")
    print(f"wrote {len(blocks)} examples of {len(FAMILIES)} families to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
