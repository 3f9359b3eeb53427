"""Goal conditions a model states (learn.ending), judged on the labelled decision set.

For each curriculum family the model is asked for its goal condition exactly as the
bootstrap asks (learn.ending.GoalLearner: the same prompt, grammar, retries and the
check that the goal is false where an episode of the family starts in the training
kitchen). The ending rules built from it then say, on every item of the decision set,
whether to end the task: an item is right when the done rule holds exactly where `done`
is acceptable and the quit rule holds exactly where `quit` is (the labels are the
hand-written rules', benchmarks/data/decisions.jsonl). The figures compare with the
done/quit column of bench_decisions.py, where the model chooses the option itself.

    python benchmarks/bench_goals.py --models qwen2.5-coder-1.5b,smollm2-135m
    python benchmarks/bench_goals.py --models smollm2-135m --record rec.jsonl
    python benchmarks/bench_goals.py --models smollm2-135m --replay rec.jsonl
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time
from pathlib import Path

from cogagent.backends import TokenLedger

from cogagent.knowledge.environment import EnvironmentKnowledge
from cogagent.knowledge.world import WorldKnowledge
from cogagent.learn.caller import ModelCaller
from cogagent.learn.curriculum import fill_family, load_curriculum, load_descriptions
from cogagent.learn.decision_set import item_request, load_items
from cogagent.learn.ending import GoalLearner, holds
from cogagent.learn.rulegen import curriculum_family
from cogagent.productions.base import DONE, QUIT
from cogagent.productions.memory import ProceduralMemory
from cogagent.sim.kitchen import KitchenSim

sys.path.insert(0, str(Path(__file__).resolve().parent))  # also under PYTHONSAFEPATH
from bench_decisions import open_backend  # noqa: E402

DEFAULT_SET = Path(__file__).resolve().parent / "data" / "decisions.jsonl"


def ask_goals(backend, families: list[str], way: str
              ) -> tuple[GoalLearner, dict[str, dict]]:
    """Each family's ending rules, asked as the bootstrap's first attempt asks them."""
    memory = ProceduralMemory()
    call = ModelCaller(backend, TokenLedger())
    learner = GoalLearner(call, memory, WorldKnowledge(), load_descriptions(), {}, way=way)
    env = KitchenSim()
    cost = {}
    for fi, family in enumerate(families):
        obs = env.reset("train_kitchen", fi + 1)
        task = fill_family(family, env.world_state(), random.Random(fi + 1))
        start = EnvironmentKnowledge()
        start.update(obs)
        t0 = time.perf_counter()
        learner.before_episode(family, task, start)
        u = call.take_usage()
        cost[family] = {"seconds": round(time.perf_counter() - t0, 1), "calls": u.calls,
                        "prompt_tokens": u.prompt_tokens,
                        "completion_tokens": u.completion_tokens}
    return learner, cost


def ends(learner: GoalLearner, req) -> tuple[str, bool, bool]:
    """The request's family, and whether its done rule and its quit rule hold there."""
    task = req.situation.task
    family = curriculum_family(task, list(learner.goals))
    g = learner.goals.get(family)
    rules = [learner.memory.productions[n] for n in (g.rules if g else [])]
    done = any(r.rule.action == DONE and holds(r, task, req.situation.env, WorldKnowledge())
               for r in rules)
    quit_ = any(r.rule.action == QUIT and holds(r, task, req.situation.env, WorldKnowledge())
                for r in rules)
    return family, done, quit_


def judge(learner: GoalLearner, items: list[dict]) -> list[dict]:
    rows = []
    for it in items:
        family, done, quit_ = ends(learner, item_request(it))
        want_done, want_quit = DONE in it["acceptable"], QUIT in it["acceptable"]
        rows.append({"id": it["id"], "family": family, "ending": want_done or want_quit,
                     "right": done == want_done and quit_ == want_quit,
                     "said": "done" if done else "quit" if quit_ else "-"})
    return rows


def summary(model: str, way: str, learner: GoalLearner, cost: dict, rows: list[dict]) -> dict:
    def rate(rs):
        return round(sum(r["right"] for r in rs) / len(rs), 3) if rs else None
    return {"model": model, "way": way, "items": len(rows), "accuracy": rate(rows),
            "ending_items": rate([r for r in rows if r["ending"]]),
            "other_items": rate([r for r in rows if not r["ending"]]),
            "families": {f: {"condition": g.condition, "asks": g.asks, "tried": g.tried,
                             "ranked": g.ranked[:6],
                             **cost[f],
                             "accuracy": rate([r for r in rows if r["family"] == f])}
                         for f, g in learner.goals.items()}}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--models", default="smollm2-135m", help="model ids, comma-separated")
    p.add_argument("--ways", default="state,rank", help="ways of asking (learn.ending)")
    p.add_argument("--set", default=str(DEFAULT_SET), help="the decision set (JSONL)")
    p.add_argument("--record", help="record every model call to this JSONL file")
    p.add_argument("--replay", help="serve a recording instead of running the model")
    p.add_argument("--threads", type=int, default=0, help="llama.cpp threads")
    p.add_argument("--json", help="write the summaries and per-item rows here")
    args = p.parse_args(argv)
    items = load_items(args.set)
    families = load_curriculum()
    out = []
    for model in args.models.split(","):
        backend = open_backend(model, args.record, args.replay, args.threads)
        for way in args.ways.split(","):
            learner, cost = ask_goals(backend, families, way)
            rows = judge(learner, items)
            s = summary(model, learner.way, learner, cost, rows)
            out.append({**s, "rows": rows})
            secs = sum(d["seconds"] for d in s["families"].values())
            print(f"| {model} | {learner.way} | {s['items']} | {100 * s['accuracy']:.0f}% | "
                  f"{100 * s['ending_items']:.0f}% | {100 * s['other_items']:.0f}% | "
                  f"{secs:.0f} s |", flush=True)
            for f, d in s["families"].items():
                acc = "-" if d["accuracy"] is None else f"{100 * d['accuracy']:.0f}%"
                print(f"    {f}: {d['condition']!r} after {d['asks']} ask(s), {acc}, "
                      f"{d['seconds']} s, {d['prompt_tokens']}+{d['completion_tokens']} "
                      f"tokens; rejected: {[t['condition'] for t in d['tried']]}",
                      file=sys.stderr, flush=True)
        del backend
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
