"""Local backends: prompt and completion tokens/s with and without a constraint, and the
saving from prefix-cache reuse on a repeated system prompt. One process, one model loaded
at a time, everything reported as ratios measured side by side (absolute speeds depend on
what else the cores are doing).

    python benchmarks/bench_backends.py [--backends llama_cpp,transformers]
        [--threads N] [--repeats N] [--max-tokens N] [--json FILE]

--backends   which local backends to run (default: every one that can run here):
             llama_cpp on smollm2-135m, transformers on smollm2-135m-transformers
             (the same GGUF, dequantised to fp32). `--models` overrides the model ids as
             backend=ID pairs, e.g. --models llama_cpp=qwen2.5-coder-1.5b.
--threads    override the configs' options.threads (the same for every backend).
--repeats    runs per measurement (median reported; constrained and unconstrained runs
             alternate, so background load hits both alike).
--max-tokens decoded tokens per throughput run; both kinds of run are cut there (the
             constrained reply's free-text sections are bounded well beyond it), so the
             two rates are over the same number of tokens.

Measurements, per backend:
  * decode: completion tokens / completion seconds, unconstrained vs constrained by the
    paper-shaped SectionReply (llguidance masking every token); overhead ratio =
    unconstrained rate / constrained rate, the median over adjacent pairs of runs
    (1.00 = free; the issue asks for < 1.10).
  * prompt: uncached prompt tokens / prompt seconds, KV cache cleared before each run.
  * prefix cache: a ~300-token system prompt + question A, then the same system prompt +
    question B (reusing the cached prefix), against B alone on a cleared cache; ratio =
    warm prompt seconds / cold prompt seconds for the same prompt, and the cached share.
Runs go through each backend's `generate_once` (one generation, no validation retry), so
a reply cut at --max-tokens is measured, not re-asked.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import json
import os
import platform
import shlex
import statistics
import sys
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

from cogagent.backends import (
    GenerationParams,
    Message,
    SectionReply,
    availability,
    get_config,
    load_backend,
)

if TYPE_CHECKING:
    from cogagent.backends.local import LocalBackend

DEFAULT_MODELS = {"llama_cpp": "smollm2-135m", "transformers": "smollm2-135m-transformers"}
OPTIONS = ["motor action: open Fridge_d90c928b", "motor action: pick up Apple_da2a7bac",
           "motor action: put Apple_da2a7bac on CounterTop_1715b6aa",
           "special action: 'done'", "attend to subtask: find a/an <object>"]
SYSTEM = (
    "You control a robot in a kitchen. Each step you see the current task, what the robot "
    "perceives, and the possible options. Choose the option that makes progress on the task "
    "and explain why. Objects are named with an id, like Apple_da2a7bac or "
    "Fridge_d90c928b; receptacles can hold objects; some receptacles open and close; a "
    "knife slices sliceable objects; the robot holds one object at a time. "
) * 3


def clear_cache(backend: LocalBackend) -> None:
    """Forget the KV state of the last sequence, so the next prompt is evaluated cold."""
    backend.forget_cache()


def rate(tokens: int, seconds: float) -> float:
    return tokens / seconds if seconds > 0 else float("nan")


def constraint() -> SectionReply:
    return SectionReply([("Current Task", 200), ("Option Suggestion", 1), ("Purpose", 300)],
                        "Option Suggestion", OPTIONS)


def messages(task: str) -> list[Message]:
    """The same prompt, format hint included, whether or not the run is constrained."""
    return [Message("system", SYSTEM + "\n" + constraint().format_hint()),
            Message("user", f"[Current Task] {task}\n[Possible Options]\n"
                    + "\n".join(f" * {o}" for o in OPTIONS)
                    + "\nThink about the task step by step, at length.")]


def bench_backend(model_id: str, threads: int | None, repeats: int, max_tokens: int
                  ) -> dict[str, Any]:
    cfg = get_config(model_id)
    if threads is not None:
        cfg = dataclasses.replace(cfg, options={**cfg.options, "threads": threads})
    b: Any = load_backend(cfg)
    out: dict[str, Any] = {"model": cfg.id, "backend": cfg.backend,
                           "threads": cfg.options.get("threads"),
                           "load_seconds": round(b.load_seconds, 2)}
    c = constraint()
    p = GenerationParams(max_tokens=max_tokens, max_retries=0)
    # Warm-up: builds llguidance's tokenizer and compiles the grammar, first-call costs.
    clear_cache(b)
    b.generate_once(messages("slice a/an apple"), c, GenerationParams(max_tokens=4))
    runs: dict[str, list[dict[str, float]]] = {"free": [], "constrained": []}
    for i in range(repeats):
        order = [("free", None), ("constrained", c)]
        if i % 2:
            order.reverse()
        for kind, con in order:
            clear_cache(b)
            r = b.generate_once(messages("find a/an apple"), con, p)
            runs[kind].append({
                "prompt_tokens": r.prompt_tokens - (r.cached_tokens or 0),
                "prompt_seconds": r.extra["prompt_seconds"],
                "completion_tokens": r.completion_tokens,
                "completion_seconds": r.extra["completion_seconds"],
                "finish": r.finish_reason})
    for kind, rs in runs.items():
        out[kind] = {
            "prompt_tok_per_s": round(statistics.median(
                rate(x["prompt_tokens"], x["prompt_seconds"]) for x in rs), 1),
            "completion_tok_per_s": round(statistics.median(
                rate(x["completion_tokens"], x["completion_seconds"]) for x in rs), 2),
            "completion_tok_per_s_runs": [
                round(rate(x["completion_tokens"], x["completion_seconds"]), 2) for x in rs],
            "completion_tokens": [x["completion_tokens"] for x in rs],
            "finish": [x["finish"] for x in rs]}
    # Each free run is paired with the constrained run beside it (same moment, same load).
    pairs = [rate(f["completion_tokens"], f["completion_seconds"])
             / rate(k["completion_tokens"], k["completion_seconds"])
             for f, k in zip(runs["free"], runs["constrained"], strict=True)]
    out["constraint_overhead"] = round(statistics.median(pairs), 3)
    out["constraint_overhead_runs"] = [round(x, 3) for x in pairs]
    one = GenerationParams(max_tokens=1, max_retries=0)
    warm_s, cold_s, cached, prompt = [], [], [], []
    for _ in range(repeats):
        clear_cache(b)
        b.generate_once(messages("find a/an apple"), None, one)
        w = b.generate_once(messages("slice a/an tomato"), None, one)
        clear_cache(b)
        k = b.generate_once(messages("slice a/an tomato"), None, one)
        warm_s.append(w.extra["prompt_seconds"])
        cold_s.append(k.extra["prompt_seconds"])
        cached.append(w.cached_tokens or 0)
        prompt.append(w.prompt_tokens)
    out["prefix_cache"] = {
        "prompt_tokens": prompt[0], "cached_tokens": cached[0],
        "cold_prompt_seconds": round(statistics.median(cold_s), 3),
        "warm_prompt_seconds": round(statistics.median(warm_s), 3),
        "warm_over_cold": round(statistics.median(w / k for w, k in zip(warm_s, cold_s,
                                                                         strict=True)), 3),
        "warm_over_cold_runs": [round(w / k, 3) for w, k in zip(warm_s, cold_s, strict=True)]}
    del b
    return out


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> list[str]:
    """A bench's table as RESULTS.md quotes it: the lines of a Markdown table, a column
    for each of `header`, a line for each row (its cells as str() writes them)."""
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
            *("| " + " | ".join(map(str, row)) + " |" for row in rows)]


def table(results: list[dict[str, Any]]) -> str:
    rows = []
    for r in results:
        f, c, pc = r["free"], r["constrained"], r["prefix_cache"]
        rows.append([f"{r['backend']} ({r['model']}, {r['threads']})",
                     f"{f['prompt_tok_per_s']} / {c['prompt_tok_per_s']}",
                     f"{f['completion_tok_per_s']} / {c['completion_tok_per_s']}",
                     f"{r['constraint_overhead']:.2f}",
                     f"{pc['cached_tokens']} / {pc['prompt_tokens']}",
                     f"{pc['warm_prompt_seconds']} / {pc['cold_prompt_seconds']} = "
                     f"{pc['warm_over_cold']:.2f}"])
    return "\n".join(markdown_table(
        ["backend (model, threads)", "prompt tok/s free / constrained",
         "completion tok/s free / constrained", "constraint overhead (free / constrained rate)",
         "prefix cache: cached / prompt tokens", "warm / cold prompt seconds"], rows))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--backends", default="", help="comma-separated (default: all runnable)")
    ap.add_argument("--models", default="", help="backend=ID pairs, comma-separated")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--max-tokens", type=int, default=48)
    ap.add_argument("--json", default="", help="also write the results here")
    a = ap.parse_args(argv)
    models = dict(DEFAULT_MODELS)
    for pair in filter(None, a.models.split(",")):
        k, _, v = pair.partition("=")
        models[k.strip()] = v.strip()
    wanted = [x.strip() for x in a.backends.split(",") if x.strip()] or list(models)
    results, skipped = [], {}
    for backend in wanted:
        if backend not in models:
            ap.error(f"unknown backend {backend!r}; local backends: {sorted(models)}")
        ok, why = availability(get_config(models[backend]))
        if not ok:
            skipped[backend] = why
            print(f"skip {backend}: {why}", file=sys.stderr)
            continue
        print(f"running {backend} ({models[backend]}) ...", file=sys.stderr)
        results.append(bench_backend(models[backend], a.threads, a.repeats, a.max_tokens))
    return report("bench_backends.py", argv, table(results), results, a.json,
                  skipped=skipped)


def report(script: str, argv: list[str] | None, text: str, results: list[dict[str, Any]],
           path: str | None, **extra: Any) -> int:
    """Print a bench's table; with `path`, write its results with the date, the machine
    and the command (what RESULTS.md cites beside every figure)."""
    meta = {"date": dt.datetime.now().astimezone().isoformat(timespec="seconds"),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores",
            "command": f"python benchmarks/{script} "
                       + shlex.join(argv if argv is not None else sys.argv[1:]), **extra}
    print(text)
    if path:
        with open(path, "w", encoding="utf-8") as f:
            json.dump({**meta, "results": results}, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
