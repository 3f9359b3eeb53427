"""Make the worked examples of the `examples` prompt (prompts/decide_examples.txt).

A small model copies the form of what it has seen more readily than it follows an
instruction, so the `examples` prompt shows it a few decisions answered the reference
policy's way before its own. They come from the home kitchen, which the labelled decision
set (benchmarks/data/decisions.jsonl: the training and testing kitchens, TextWorld) does
not hold, so the benchmark is not asked what the examples answer. Each example is one
state the hand-written rules' agent met (make_decisions.Recorder), shown as the `listed`
prompt shows it (short ids), answered with the option the engine fired.

    python benchmarks/make_examples.py            # writes prompts/decide_examples.txt
"""

from __future__ import annotations

import argparse
import random
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from make_decisions import episode  # noqa: E402

from cogagent.learn.curriculum import (  # noqa: E402
    fill_family,
    load_curriculum,
    load_descriptions,
    start_options,
)
from cogagent.learn.decide import (  # noqa: E402
    EXAMPLE_ANSWER,
    EXAMPLE_SITUATION,
    ShortIds,
    compact_user,
)
from cogagent.learn.decision_set import item_request, short_family  # noqa: E402
from cogagent.learn.selection import build_options  # noqa: E402

SCENE = "home_kitchen"
WANTED = [  # (family, what the reference does): one example each, in this order
    ("explore", "motor action: move to"), ("find", "attend to subtask: explore"),
    ("explore", "special action: 'done'"), ("place", "motor action: pick up"),
    ("slice", "attend to subtask: find"), ("find", "special action: 'done'"),
    ("clear", "attend to subtask: pick and place"), ("place", "motor action: put"),
]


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
    user = name(compact_user(req, history, build_options(req, {}).legal, descriptions,
                             listed=True))
    answer = name(item["reference"][0])
    if f" * {answer}\n" not in user:
        return None
    return f"{EXAMPLE_SITUATION}\n{user.rstrip()}\n{EXAMPLE_ANSWER}\n{answer}\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="prompts/decide_examples.txt")
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)
    items = states(args.seed)
    descriptions = load_descriptions()
    blocks = []
    for family, start in WANTED:
        found = [e for i in items if short_family(i["task_root"]) == family
                 and i["task"] == i["task_root"] and i["reference"][0].startswith(start)
                 and (e := example(i, descriptions)) is not None]
        if not found:
            print(f"no {family} state where the reference does {start!r}", file=sys.stderr)
            return 1
        blocks.append(found[len(found) // 2])
    header = ("# Worked examples shown before the `examples` prompt's own situation "
              "(cogagent/learn/decide.py).\n# Made by: python benchmarks/make_examples.py "
              f"--seed {args.seed} (home kitchen; the reference policy's answers).\n")
    Path(args.out).write_text(header + "\n".join(blocks), encoding="utf-8")
    print(f"wrote {len(blocks)} examples to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
