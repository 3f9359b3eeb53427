"""Decision quality per model x way of asking, on the labelled decision set.

Two splits, both made by make_decisions.py (its docstring has the commands): `dev`
(benchmarks/data/decisions.jsonl: the training and testing kitchens, tw-cooking seeds
1-4; prompts, views and filters were chosen on it) and `test`
(benchmarks/data/decisions_test.jsonl: the held-out kitchen and tw-cooking seeds 101-104,
used for nothing else). Choose on `--split dev`, report `--split test`.

Every table carries the no-model rows: the baselines (BASELINES: backends/baseline.py,
no weights, a second or two a way) are asked the same items the same ways, after the
models named, unless `--no-baselines`. So one command gives the model beside them:

    python benchmarks/bench_decisions.py --split test --models qwen2.5-coder-1.5b \
        --ways option:examples --ending rank

Each item of the split is asked once through cogagent.learn.decide, exactly as the
learner asks (same prompts, same legal options, same ledger); a decision is right when
the chosen option is one of the item's acceptable ones. The table gives accuracy
overall, per family, on done/quit items and on the others, and per decision the model
seconds (the ledger's), prompt and completion tokens.

    python benchmarks/bench_decisions.py --quick                 # SmolLM2, a few minutes
    python benchmarks/bench_decisions.py --models qwen2.5-coder-1.5b --ways option:compact
    python benchmarks/bench_decisions.py --quick --record rec.jsonl --json out.json
    python benchmarks/bench_decisions.py --quick --replay rec.jsonl --model-id smollm2-135m
    python benchmarks/bench_decisions.py --sizes --models qwen2.5-coder-1.5b --limit 88
    python benchmarks/bench_decisions.py --models qwen2.5-coder-1.5b --ending rank \
        --ways option:examples     # as the learner asks: goal rules end, the model steps

A way is `sections`, `option[:PROMPT]` or `score:NORMALISE[:PROMPT]` (PROMPT: paper,
compact, listed or examples; NORMALISE: sum, mean, pmi or yesno). `--replay` serves a
recording made with `--record` instead of running the model (a miss is an error); the
baselines are never recorded or replayed (they need neither).
`--ending rank` asks each family's goal condition first, as the bootstrap does, and lets
its done and quit rules end the tasks where they hold; `--steps` keeps only the items
where neither done nor quit is right and asks them without.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cogagent.backends import ConfigError, TokenLedger, get_config, load_backend
from cogagent.backends.replay import ReplayBackend

from cogagent.learn.caller import ModelCaller
from cogagent.learn.curriculum import load_curriculum, load_descriptions
from cogagent.learn.decide import DecideConfig, Scorer, choose_action, first_asks, grouped
from cogagent.learn.decision_set import handwritten, item_request, load_items
from cogagent.learn.selection import build_options
from cogagent.learn.views import Achieved, messages_for
from cogagent.productions.base import DONE, QUIT

DATA = Path(__file__).resolve().parent / "data"
SPLITS = {"dev": DATA / "decisions.jsonl", "test": DATA / "decisions_test.jsonl"}
"""Where make_decisions.py writes each split (`--split`; `--set PATH` reads another)."""
DEFAULT_SET = SPLITS["dev"]
BASELINES = ("baseline-first", "baseline-random", "baseline-uniform", "baseline-overlap")
"""The no-model rows of every table (models/baseline-*.toml)."""
FAMILIES = ("explore", "find", "place", "slice", "clear")
MEMORY = handwritten()
"""The reference rules an item's agent holds (its options come from their families)."""
QUICK_WAYS = "option:compact,score:sum:compact,score:mean:compact,score:pmi:compact"
PROGRESS_EVERY = 10
"""Items between progress lines on standard error (one way at a time)."""


def parse_way(text: str) -> DecideConfig:
    """`option:compact` -> way option, prompt compact; `score:pmi:compact` likewise."""
    parts = text.split(":")
    if parts[0] == "option":
        return DecideConfig("option", parts[1] if len(parts) > 1 else "paper")
    if parts[0] == "score":
        return DecideConfig.parse({}, text)
    return DecideConfig.parse({}, parts[0])


def is_baseline(model: str) -> bool:
    """A no-model backend (backends/baseline.py): run, never recorded or replayed."""
    try:
        return get_config(model).backend == "baseline"
    except ConfigError:  # an unknown id or a bad path: open_backend reports it
        return False


def open_backend(model: str, record: str | None, replay: str | None,
                 threads: int = 0) -> Any:
    """The model (`threads`: override the config's; on shared cores one thread is
    several times faster than two, whose spin-waits stall), or its recording; a
    baseline as itself."""
    if is_baseline(model):
        return load_backend(get_config(model))
    if replay:
        from cogagent.backends.config import parse_config

        cfg = parse_config({"id": f"replay:{model}", "backend": "replay",
                            "options": {"path": replay, "model": model}}, f"replay({replay})")
        return ReplayBackend(cfg)
    cfg = get_config(model)
    if threads:
        cfg = dataclasses.replace(cfg, options={**cfg.options, "threads": threads,
                                                "threads_batch": threads})
    return load_backend(cfg, record_to=record)


def run_way(backend: Any, way: DecideConfig, items: list[dict], steps: bool = False,
            ending: Callable[[Any], str | None] | None = None,
            achieved: Achieved | None = None) -> dict[str, Any]:
    """Ask every item once; per-item outcomes and the totals. `steps`: without done and
    quit among the options, as the learner asks once a family has its goal rules.
    `ending`: those rules (goal_rules) say done or quit where they hold, at no model
    call, and the way is asked the step without done and quit wherever they do not;
    `achieved`: the same rules read of a subtask (the listed prompts leave the subtasks
    achieved already out; without goal rules they leave nothing out)."""
    ledger = TokenLedger()
    call = ModelCaller(backend, ledger)
    scorer = Scorer(call, way.normalise)
    descriptions = load_descriptions()
    rows = []
    t0 = time.perf_counter()
    for it in items:
        req = item_request(it, MEMORY)
        ended = ending(req) if ending is not None else None
        if steps or ending is not None:
            req = dataclasses.replace(req, options=[o for o in req.options
                                                    if o not in (DONE, QUIT)])
        history = [(r.action, r.purpose) for r in req.agent.history]
        n0 = len(ledger.entries)
        choice = None if ended else choose_action(
            call, req, history, {}, descriptions, way, scorer=scorer, fixed_sections=True,
            achieved=achieved)
        call.take_usage()
        spent = ledger.entries[n0:]
        option = ended or (choice.option if choice is not None else None)
        rows.append({"id": it["id"], "family": it["family"], "kind": it["kind"],
                     "option": option, "right": option in it["acceptable"],
                     "legal": option is None or option == ended or option in req_legal(req),
                     "seconds": sum(e.seconds for e in spent),
                     "prompt_tokens": sum(e.prompt_tokens for e in spent),
                     "completion_tokens": sum(e.completion_tokens for e in spent),
                     "calls": len(spent)})
        if len(rows) % PROGRESS_EVERY == 0:  # a long run says where it is
            print(f"  {way.label()}: {len(rows)}/{len(items)} items, "
                  f"{sum(r['right'] for r in rows)} right, "
                  f"{time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    return {"way": way.label(), "rows": rows, "wall_seconds": time.perf_counter() - t0}


def goal_rules(backend: Any, way: str
               ) -> tuple[Callable[[Any], str | None], Achieved, dict]:
    """The ending rules the model's goal conditions make (bench_goals.ask_goals: asked
    exactly as the bootstrap's first attempt asks them, `way` rank or state), as a
    function of a request: done, quit, or None where neither rule holds; the goal rules
    read of a subtask (GoalLearner.achieved); and what asking cost per family."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))  # also under PYTHONSAFEPATH
    from bench_goals import ask_goals, ends

    learner, cost = ask_goals(backend, load_curriculum(), way)

    def ending(req: Any) -> str | None:
        _, done, quit_ = ends(learner, req)
        return DONE if done else QUIT if quit_ else None
    for family, g in learner.goals.items():
        print(f"  {way} goal of {family}: {g.condition!r} ({cost[family]['seconds']} s)",
              file=sys.stderr, flush=True)
    return ending, learner.achieved, cost


def run_shared(backend: Any, ways: list[DecideConfig], items: list[dict]
               ) -> list[dict[str, Any]]:
    """Every way on each item in turn, the item's prompt evaluated once for all of them
    (all ways must use one prompt form; the model is slow and the prompt dominates).
    Each decision is charged what it costs asked alone: the seconds of a timed warm-up
    that evaluates the prompt (on the cached system prompt), plus its own calls. PMI
    priors are asked before the warm-up, charged to their way."""
    prompts = {w.prompt for w in ways if w.way != "sections"}
    if len(prompts) != 1 or any(w.way == "sections" for w in ways):
        raise SystemExit("--shared-prompt needs option/score ways on one prompt form")
    prompt = prompts.pop()
    descriptions = load_descriptions()
    runs = []
    for w in ways:
        ledger = TokenLedger()
        call = ModelCaller(backend, ledger)
        runs.append({"way": w, "ledger": ledger, "call": call,
                     "scorer": Scorer(call, w.normalise), "rows": []})
    t0 = time.perf_counter()
    for it in items:
        req = item_request(it, MEMORY)
        history = [(r.action, r.purpose) for r in req.agent.history]
        legal = req_legal(req)
        messages = messages_for(req, history, build_options(req, {}), descriptions, prompt)
        before = {id(r): len(r["ledger"].entries) for r in runs}
        for r in runs:
            if r["way"].way == "score" and r["way"].normalise == "pmi":
                kinds, names, shown = grouped(req, legal)
                r["scorer"].prefetch("action_selection", req.situation.task, messages,
                                     first_asks(kinds, names, shown))
        t = time.perf_counter()
        backend.score(messages, "", ["x"])
        warm = time.perf_counter() - t
        for r in runs:
            n0 = before[id(r)]
            choice = choose_action(r["call"], req, history, {}, descriptions, r["way"],
                                   scorer=r["scorer"])
            r["call"].take_usage()
            spent = r["ledger"].entries[n0:]
            option = choice.option if choice is not None else None
            r["rows"].append({
                "id": it["id"], "family": it["family"], "kind": it["kind"], "option": option,
                "right": option in it["acceptable"], "legal": option is None or option in legal,
                "seconds": warm + sum(e.seconds for e in spent),
                "prompt_tokens": sum(e.prompt_tokens for e in spent),
                "completion_tokens": sum(e.completion_tokens for e in spent),
                "calls": len(spent)})
    wall = time.perf_counter() - t0
    return [{"way": r["way"].label(), "rows": r["rows"], "wall_seconds": wall} for r in runs]


def prompt_sizes(backend: Any, items: list[dict]) -> str:
    """Per prompt form and scene, the new prompt tokens of a decision (the user turn after
    the shared, cached system prompt) in the model's tokenizer: mean and largest."""
    descriptions = load_descriptions()
    lines = ["| prompt | scene | items | new prompt tokens, mean | largest |",
             "|---|---|---|---|---|"]
    for prompt in ("compact", "listed", "paper"):
        sizes: dict[str, list[int]] = defaultdict(list)
        for it in items:
            req = item_request(it, MEMORY)
            history = [(r.action, r.purpose) for r in req.agent.history]
            msgs = messages_for(req, history, build_options(req, {}), descriptions, prompt)
            n = backend.count_tokens(msgs) - backend.count_tokens(msgs[:1])
            for scene in (it["scene"], "all"):
                sizes[scene].append(n)
        for scene in sorted(sizes, key=lambda k: (k == "all", k)):
            v = sizes[scene]
            lines.append(f"| {prompt} | {scene} | {len(v)} | {sum(v) / len(v):.0f} | "
                         f"{max(v)} |")
    return "\n".join(lines)


def req_legal(req) -> list[str]:
    return build_options(req, {}).legal


def summarise(model: str, result: dict[str, Any]) -> dict[str, Any]:
    rows = result["rows"]

    def acc(sel: list[dict]) -> float | None:
        return round(sum(r["right"] for r in sel) / len(sel), 3) if sel else None

    n = len(rows)
    by_family = defaultdict(list)
    for r in rows:
        by_family[r["family"]].append(r)
    return {"model": model, "way": result["way"], "items": n, "accuracy": acc(rows),
            "done_quit": acc([r for r in rows if r["kind"] != "other"]),
            "other": acc([r for r in rows if r["kind"] == "other"]),
            **{f: acc(by_family[f]) for f in FAMILIES},
            "illegal": sum(not r["legal"] for r in rows),
            "seconds": round(sum(r["seconds"] for r in rows) / max(1, n), 2),
            "prompt_tokens": round(sum(r["prompt_tokens"] for r in rows) / max(1, n)),
            "completion_tokens": round(sum(r["completion_tokens"] for r in rows) / max(1, n),
                                       1)}


COLUMNS = ("model", "way", "items", "accuracy", "other", "done_quit", *FAMILIES, "illegal",
           "seconds", "prompt_tokens", "completion_tokens")


def table(summaries: list[dict[str, Any]]) -> str:
    def cell(v: Any) -> str:
        if isinstance(v, float) and v <= 1 and v >= 0:
            return f"{100 * v:.0f}%"
        return "-" if v is None else str(v)

    head = ("| model | way | items | accuracy | not done/quit | done/quit | "
            + " | ".join(FAMILIES) + " | illegal | s/decision | prompt tok | completion tok |")
    lines = [head, "|" + "---|" * len(COLUMNS)]
    for s in summaries:
        vals = [cell(s[c]) if c not in ("seconds", "prompt_tokens", "completion_tokens")
                else str(s[c]) for c in COLUMNS]
        lines.append("| " + " | ".join(vals) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--models", default="smollm2-135m", help="model ids, comma-separated")
    p.add_argument("--ways", default=None,
                   help=f"ways, comma-separated (default with --quick: {QUICK_WAYS})")
    p.add_argument("--split", choices=sorted(SPLITS), default="dev",
                   help="dev: prompts are chosen on it; test: the held-out kitchen and "
                   "games, reported, never tuned on")
    p.add_argument("--set", default=None,
                   help="another decision set (JSONL) in place of the split's")
    p.add_argument("--no-baselines", action="store_true",
                   help=f"leave out the no-model rows ({', '.join(BASELINES)}) that "
                   "every table carries otherwise")
    p.add_argument("--quick", action="store_true", help="only the items marked quick")
    p.add_argument("--families", default="", help="only these families (comma-separated)")
    p.add_argument("--steps", action="store_true",
                   help="only items where neither done nor quit is right, asked without "
                   "them among the options (the learner's steps once goal rules end tasks)")
    p.add_argument("--ending", choices=("model", "rank", "compare", "state"), default="model",
                   help="what ends a task: the way itself (model: done and quit among its "
                   "options), or the goal rules made from the model's goal conditions "
                   "(rank, compare, state: learn.ending, asked once a family as the bootstrap "
                   "asks; the way is then asked only the steps, as the learner with goal rules)")
    p.add_argument("--limit", type=int, default=0, help="at most N items (every k-th)")
    p.add_argument("--record", help="record every model call to this JSONL file")
    p.add_argument("--replay", help="serve a recording instead of running the model")
    p.add_argument("--json", help="write the summaries and per-item rows here")
    p.add_argument("--shared-prompt", action="store_true",
                   help="ask every way on an item in turn, its prompt evaluated once (see "
                   "run_shared; the seconds are still each decision's own)")
    p.add_argument("--threads", type=int, default=0, help="llama.cpp threads (default: "
                   "the model config's)")
    p.add_argument("--sizes", action="store_true", help="only the prompts' sizes in the "
                   "first model's tokens (no generation)")
    args = p.parse_args(argv)
    set_path = Path(args.set) if args.set else SPLITS[args.split]
    split = "custom" if args.set else args.split
    items = load_items(set_path, quick=args.quick)
    if args.families:
        items = [i for i in items if i["family"] in args.families.split(",")]
    if args.steps:
        if args.shared_prompt:
            raise SystemExit("--steps is asked one way at a time (no --shared-prompt)")
        items = [i for i in items if DONE not in i["acceptable"] and QUIT not in
                 i["acceptable"]]
    if args.limit and len(items) > args.limit:
        step = len(items) / args.limit
        items = [items[int(k * step)] for k in range(args.limit)]
    if args.ending != "model" and (args.steps or args.shared_prompt):
        raise SystemExit("--ending asks one way at a time on every item (no --steps, "
                         "--shared-prompt)")
    if args.sizes:
        print(prompt_sizes(open_backend(args.models.split(",")[0], None, None), items))
        return 0
    ways = [parse_way(w) for w in (args.ways or QUICK_WAYS).split(",")]
    models = [m for m in args.models.split(",") if m]
    if not args.no_baselines:
        models += [b for b in BASELINES if b not in models]
    summaries, results = [], []
    for model in models:
        backend = open_backend(model, args.record, args.replay, args.threads)
        done = run_shared(backend, ways, items) if args.shared_prompt else None
        ending, achieved, goal_cost = (goal_rules(backend, args.ending)
                                       if args.ending != "model" else (None, None, {}))
        for k, way in enumerate(ways):
            res = (done[k] if done is not None
                   else run_way(backend, way, items, args.steps, ending, achieved))
            if ending is not None:
                res["way"] = f"{res['way']}, ends: {args.ending} goals"
                res["goal_cost"] = goal_cost
            s = summarise(model, res)
            summaries.append(s)
            results.append({"model": model, **res})
            print(f"{model} {s['way']}: {s['accuracy']} on {s['items']} items, "
                  f"{s['seconds']} s/decision (wall {res['wall_seconds']:.0f} s)",
                  file=sys.stderr, flush=True)
        del backend
    print(f"split {split} ({set_path.name}), {len(items)} items")
    print(table(summaries))
    if args.json:
        Path(args.json).write_text(json.dumps({"split": split, "set": str(set_path),
                                               "summaries": summaries, "results": results},
                                              indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
