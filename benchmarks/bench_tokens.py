"""Token cost of the bootstrapped agent and the action-only baseline on the paper's
protocol, for each model config, measured in the same run.

    python benchmarks/bench_tokens.py [--models ID[,ID...] | --models available]
        [--rules DIR] [--scene test_kitchen] [--tasks find,slice,clear] [--trials N]
        [--quick] [--max-steps N] [--workers N] [--executor process|ray [--address A]]
        [--seed N] [--out DIR]

--models       model ids or config files (see `cogagent models`), comma-separated;
               `available`: every shipped config that can run on this machine now.
               Omitted: no model at all, so only the bootstrapped agent runs, on its
               rules alone (a smoke test of the table; every token figure is 0).
--quick        the documented subset for slow local models: every target and family of
               the protocol, but one shuffle instead of three (11 episodes per agent
               instead of 33). Same as --trials 1.
--tasks/--trials  any other subset, as for `cogagent eval`.

Each model's evaluation is an ordinary `cogagent eval` folder, OUT/<model>/ (results,
traces, ledgers, plots), so an interrupted benchmark resumes where it stopped. The
table goes to OUT/bench_tokens.md and OUT/bench_tokens.json and to standard output:
model x agent x task -> success, steps, tokens, seconds, estimated cost (the model
config's prices, ModelConfig.cost, over the prompt and completion tokens), and the
headline figure, action-only tokens / bootstrapped tokens per task and overall.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import shlex
import sys
from pathlib import Path
from typing import Any

from cogagent.evaluation.api import EvalError, EvalRequest, evaluate
from cogagent.evaluation.report import PAPER_TABLE

RULES_ONLY = "none"


def available_models() -> list[str]:
    from cogagent.backends import availability, shipped_configs

    return [c.id for c in shipped_configs()
            if c.backend != "replay" and availability(c)[0]]


def estimated_cost(model: str, row: dict[str, Any]) -> float:
    """The config's prices over the row's tokens (0 for a local model)."""
    if model == RULES_ONLY:
        return 0.0
    try:
        from cogagent.backends import get_config

        cfg = get_config(model)
    except Exception:  # a replayed or unknown id: what the ledger recorded
        return float(row.get("total_cost", 0.0))
    return cfg.cost(int(row.get("total_prompt_tokens", 0)),
                    int(row.get("total_completion_tokens", 0)))


def _ratio(num: float, den: float) -> float | None:
    if den == 0:
        return None if num == 0 else float("inf")
    return num / den


def _ratio_text(r: float | None, num: float) -> str:
    if r is None:
        return "- (both 0 tokens)" if num == 0 else "-"
    if r == float("inf"):
        return "∞ (bootstrapped used 0 tokens)"
    return f"{r:.1f}x"


def table(per_model: dict[str, dict[str, Any]]) -> dict[str, Any]:
    rows, headline = [], []
    for model, res in per_model.items():
        by = {(r["task"], r["agent"]): r for r in res["results"]}
        for r in res["results"]:
            cost = estimated_cost(model, r)
            rows.append({"model": model, "agent": r["agent"], "task": r["task"],
                         "success": r["success"], "trials": r["trials"],
                         "success_without_llm": r["success_without_llm"],
                         "mean_steps": r["mean_steps"], "mean_tokens": r["mean_tokens"],
                         "mean_seconds": r["mean_seconds"], "total_tokens": r["total_tokens"],
                         "cost": round(cost, 6),
                         "cost_per_instance": round(cost / max(1, r["trials"]), 8)})
        tasks = [t for t, a in by if a == "action-only" and (t, "bootstrapped") in by]
        base_total = sum(by[t, "action-only"]["total_tokens"] for t in tasks)
        ours_total = sum(by[t, "bootstrapped"]["total_tokens"] for t in tasks)
        for t in tasks:
            b, o = by[t, "action-only"]["total_tokens"], by[t, "bootstrapped"]["total_tokens"]
            headline.append({"model": model, "task": t, "action_only_tokens": b,
                             "bootstrapped_tokens": o, "ratio": _ratio(b, o)})
        if tasks:
            headline.append({"model": model, "task": "all", "action_only_tokens": base_total,
                             "bootstrapped_tokens": ours_total,
                             "ratio": _ratio(base_total, ours_total)})
    return {"rows": rows, "headline": headline}


def markdown(tab: dict[str, Any], command: str) -> str:
    lines = [f"### Token benchmark — {dt.date.today().isoformat()}", "",
             f"Command: `{command}`  ",
             f"Machine: {platform.platform()}, {platform.machine()}, "
             f"{os.cpu_count()} CPUs, Python {platform.python_version()}", "",
             "| Model | Agent | Task | Success | Success w/o LLM | Steps | Tokens | Seconds "
             "| Est. cost |", "|---|---|---|---|---|---|---|---|---|"]
    for r in tab["rows"]:
        wo = "-" if r["success_without_llm"] is None else \
            f"{r['success_without_llm']} / {r['trials']}"
        lines.append(f"| {r['model']} | {r['agent']} | `{r['task']}` | {r['success']} / "
                     f"{r['trials']} | {wo} | {r['mean_steps']:.2f} | {r['mean_tokens']:.2f} "
                     f"| {r['mean_seconds']:.2f} | {r['cost']:.4f} |")
    lines.append("")
    if tab["headline"]:
        lines += ["Headline: action-only tokens / bootstrapped tokens (same model, same run)",
                  "", "| Model | Task | Action-only tokens | Bootstrapped tokens | Ratio |",
                  "|---|---|---|---|---|"]
        for h in tab["headline"]:
            lines.append(f"| {h['model']} | `{h['task']}` | {h['action_only_tokens']} | "
                         f"{h['bootstrapped_tokens']} | "
                         f"{_ratio_text(h['ratio'], h['action_only_tokens'])} |")
        lines.append("")
    else:
        lines += ["No headline ratio: it needs both agents on a model (pass --models).", ""]
    lines += ["Steps, tokens and seconds are means per task instance; cost is the total "
              "estimated cost of the row's episodes.", "",
              "The paper (GPT-4-0613, AI2THOR): " + "; ".join(
                  f"`{t}` {a} {s}, {tok:.0f} tokens" for t, a, s, _, _, tok in PAPER_TABLE)
              + ".", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="\n".join(__doc__.splitlines()[2:]))
    p.add_argument("--models", default=None,
                   help="comma-separated model ids/configs, or 'available' (default: none, "
                        "the rules-only bootstrapped agent)")
    p.add_argument("--rules", default=None, help="rules folder or shipped set (default set)")
    p.add_argument("--scene", default="test_kitchen")
    p.add_argument("--tasks", default=None, help="families, e.g. find,slice (default: all)")
    p.add_argument("--trials", type=int, default=3, help="shuffles per target (default 3)")
    p.add_argument("--quick", action="store_true", help="one shuffle per target (--trials 1)")
    p.add_argument("--max-steps", type=int, default=150)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--executor", choices=["process", "ray"], default="process",
                   help="worker processes, or Ray tasks (extra ray; as cogagent eval)")
    p.add_argument("--address", default=None, help="a Ray cluster's address (--executor ray)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="runs/bench_tokens", help="output folder (git-ignored "
                   "runs/ by default)")
    args = p.parse_args(argv)

    if args.models == "available":
        models = available_models()
        if not models:
            print("no shipped model config can run here (see `cogagent models`)",
                  file=sys.stderr)
            return 1
    elif args.models:
        models = [m.strip() for m in args.models.split(",") if m.strip()]
    else:
        models = [RULES_ONLY]
    out = Path(args.out)
    per_model: dict[str, dict[str, Any]] = {}
    for model in models:
        req = EvalRequest(out=out / model.replace("/", "_"), rules=args.rules,
                          model=None if model == RULES_ONLY else model, scene=args.scene,
                          agents=["bootstrapped"] if model == RULES_ONLY else
                          ["bootstrapped", "action-only"],
                          workers=args.workers, executor=args.executor,
                          address=args.address, seed=args.seed,
                          tasks=args.tasks.split(",") if args.tasks else None,
                          trials=1 if args.quick else args.trials, max_steps=args.max_steps)
        print(f"== {model}", file=sys.stderr)
        try:
            per_model[model] = evaluate(req, progress=_progress)
        except EvalError as e:
            print(f"{model}: {e}", file=sys.stderr)
            return 1
    tab = table(per_model)
    command = "python benchmarks/bench_tokens.py " + " ".join(
        shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    md = markdown(tab, command.strip())
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_tokens.md").write_text(md, encoding="utf-8")
    (out / "bench_tokens.json").write_text(json.dumps({"command": command, **tab}, indent=2),
                                           encoding="utf-8")
    print(md)
    return 0


def _progress(i: int, n: int, rec: dict, resumed: bool) -> None:
    toks = int(rec.get("prompt_tokens", 0)) + int(rec.get("completion_tokens", 0))
    print(f"[{i}/{n}] {rec['agent']} {rec['task']} t{rec['trial']}: "
          f"{'ok' if rec.get('success') else 'fail'} {rec.get('steps')} steps {toks} tokens"
          + (" (done before)" if resumed else ""), file=sys.stderr, flush=True)


if __name__ == "__main__":
    sys.exit(main())
