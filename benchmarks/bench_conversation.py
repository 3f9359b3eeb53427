"""New prompt tokens and seconds per model decision, full prompts against the episode as
one conversation (learn.conversation), in one run: the same episodes of the embedded
kitchen, the model deciding every step (no rules: the paper's action-only baseline,
learn.sources.ActionOnlySource), once each way, episodes alternating between the two so
that background load hits both alike.

    python benchmarks/bench_conversation.py --models qwen2.5-coder-1.5b --threads 2 \
        [--scene test_kitchen] [--episodes 5] [--max-steps 30] [--decide option:examples]
        [--seed 0] [--context-length N] [--json FILE]
    python benchmarks/bench_conversation.py --models baseline-first   # no weights

--models     model ids or config files, comma-separated (a baseline-* has no weights: its
             tokens are 0, but the new characters say what the protocol saves).
--decide     the way of asking of both modes, a listed prompt (default: the model
             config's [decide] where it asks one, else option:examples); the second mode
             is the same with :conversation.
--episodes   episodes per mode: the tasks of TASKS in turn, episode i with seed
             --seed + i (where the small objects start).
--threads    override the config's options.threads (and threads_batch).
--context-length  override the config's context_length: llama.cpp's n_ctx, and so how
             long a conversation grows before it starts again ("full prompts sent").

Three modes: full prompts on one live KV cache (`unkept`, the backends before kept
states), full prompts with the backend's kept states (`full`), the conversation; every
episode starts from a cold cache. Per mode: episodes, goal reached, decisions, the new
(uncached) prompt tokens of a decision (the ledger's prompt_tokens less cached_tokens
over its calls; median over the decisions after an episode's first, where the
conversation is under way, and mean over all), the new characters of a decision (its
prompts rendered as ChatML, less the longest prefix shared with the last call's prompt
and reply: what a prefix cache would keep, whatever the backend), cache hit tokens,
model seconds of a decision (the ledger's; median over the later decisions) and how
often the conversation started from a full prompt. Then one line per episode: task,
seed, how it ended, goal reached, steps.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from cogagent.backends import Message, TokenLedger, get_config, load_backend
from cogagent.backends.chat import render_chatml
from cogagent.backends.local import common_prefix

from cogagent.engine.episode import run_episode
from cogagent.learn.caller import ModelCaller
from cogagent.learn.curriculum import load_curriculum, load_descriptions
from cogagent.learn.decide import DecideConfig
from cogagent.learn.deciders import ModelDecider
from cogagent.learn.ending import GoalLearner
from cogagent.learn.sources import ActionOnlySource, LearningSource
from cogagent.learn.views import LISTED_PROMPTS
from cogagent.productions.memory import ProceduralMemory
from cogagent.sim.kitchen import KitchenSim

sys.path.insert(0, str(Path(__file__).resolve().parent))  # also under PYTHONSAFEPATH
from bench_backends import markdown_table, report  # noqa: E402
from bench_goals import ask_goals  # noqa: E402

TASKS = ("find a/an apple", "slice a/an bread", "clear the countertops", "find a/an mug",
         "pick and place a/an apple in/on a/an fridge")
"""The paper's families and pick and place, by type (every shipped kitchen has them)."""
MODES = ("unkept", "full", "conversation")
"""Full prompts on one live KV cache (the backends before kept states), full prompts
with the backend's kept states (options.prefix_states), and the conversation."""


def open_backend(model: str, threads: int = 0, context_length: int = 0) -> Any:
    """The model, its config's threads and context_length (llama.cpp's n_ctx, and where
    a conversation starts again) overridden where asked (a baseline as itself)."""
    cfg = get_config(model)
    if threads and cfg.backend != "baseline":
        cfg = dataclasses.replace(cfg, options={**cfg.options, "threads": threads,
                                                "threads_batch": threads})
    if context_length:
        cfg = dataclasses.replace(cfg, context_length=context_length)
    return load_backend(cfg)


def way_of(backend: Any, text: str) -> DecideConfig:
    """The way both modes ask (--decide, else the config's where it lists, else
    option:examples), without the conversation."""
    if text:
        way = DecideConfig.parse(backend.config.decide, text)
    else:
        way = DecideConfig.parse(backend.config.decide)
        if way.way == "sections" or way.prompt not in LISTED_PROMPTS:
            way = DecideConfig("option", "examples")
    return dataclasses.replace(way, conversation=False)


class Counted:
    """A source, keeping per decision its calls' span of the ledger and how long it
    took; `conversation`: the one its model's questions go through."""

    def __init__(self, call: ModelCaller, source: Any, conversation: Any):
        self.call, self.source, self.conversation = call, source, conversation
        self.spans: list[tuple[int, int, float]] = []

    def __call__(self, request):
        first, t0 = len(self.call.ledger.entries), time.perf_counter()
        decision = self.source(request)
        self.spans.append((first, len(self.call.ledger.entries), time.perf_counter() - t0))
        return decision


def counted_source(call: ModelCaller, goals: GoalLearner | None) -> Counted:
    """With `goals` (the model's own goal rules, --ending compare) the learner's decider:
    done and quit not offered where a goal rule ends the task, achieved subtasks not
    listed; without, the paper's action-only baseline (the model also says done)."""
    if goals is None:
        inner = ActionOnlySource(call)
        return Counted(call, inner, inner.conversation)
    decider = ModelDecider(call, load_curriculum(), descriptions=load_descriptions(),
                           ending_families=goals.ending_families, achieved=goals.achieved)
    return Counted(call, LearningSource(decider, call=call), decider.conversation)


def new_chars(exchanges: list[dict[str, Any]]) -> list[int]:
    """Per call, the characters of its ChatML prompt past the longest prefix shared with
    the last call's prompt and reply (what a prefix cache keeps)."""
    out, last = [], ""
    for x in exchanges:
        text = render_chatml([Message(m["role"], m["content"]) for m in x["messages"]])
        out.append(len(text) - common_prefix(last, text))
        last = text + x["reply"]
    return out


def run_mode(backend: Any, way: DecideConfig, scene: str, task: str, seed: int,
             max_steps: int, goals: GoalLearner | None = None,
             kept: int | None = None) -> dict[str, Any]:
    """One episode asked `way` from a cold cache, `kept` KV states kept aside (None: the
    backend's as loaded): its decisions' figures."""
    backend.config = dataclasses.replace(backend.config, decide=way.table())
    restored = getattr(backend, "restored", 0)
    if hasattr(backend, "forget_cache"):  # the local backends
        backend.forget_cache()
        backend.prefix_states = kept if kept is not None else backend.configured_states
    call = ModelCaller(backend, TokenLedger())
    source = counted_source(call, goals)
    memory = ProceduralMemory(list(goals.memory) if goals is not None else [])
    result = run_episode(KitchenSim(), scene, task, memory, source=source,
                         seed=seed, max_steps=max_steps)
    entries, chars = call.ledger.entries, new_chars(call.log.exchanges)
    decisions = []
    for first, end, wall in source.spans:
        calls = entries[first:end]
        decisions.append({
            "new_tokens": sum(e.prompt_tokens - (e.cached_tokens or 0) for e in calls),
            "cached_tokens": sum(e.cached_tokens or 0 for e in calls),
            "new_chars": sum(chars[first:end]), "seconds": sum(e.seconds for e in calls),
            "wall_seconds": wall})
    return {"task": task, "seed": seed, "ended_by": result.ended_by,
            "success": result.success, "steps": result.steps, "decisions": decisions,
            "starts": source.conversation.starts if way.conversation else len(decisions),
            "restored": getattr(backend, "restored", 0) - restored}


def summary(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    every = [d for e in episodes for d in e["decisions"]]
    later = [d for e in episodes for d in e["decisions"][1:]] or every

    def med(rows, key):
        return statistics.median(d[key] for d in rows) if rows else 0

    def mean(rows, key):
        return round(statistics.fmean(d[key] for d in rows), 1) if rows else 0
    return {"episodes": len(episodes), "goal_reached": sum(e["success"] is True
                                                           for e in episodes),
            "decisions": len(every),
            "new_tokens_median_later": med(later, "new_tokens"),
            "new_tokens_mean": mean(every, "new_tokens"),
            "new_chars_median_later": med(later, "new_chars"),
            "new_chars_mean": mean(every, "new_chars"),
            "cached_tokens": sum(d["cached_tokens"] for d in every),
            "seconds_median_later": round(med(later, "seconds"), 3),
            "wall_seconds_median_later": round(med(later, "wall_seconds"), 3),
            "starts": sum(e["starts"] for e in episodes),
            "restored": sum(e.get("restored", 0) for e in episodes)}


def table(results: list[dict[str, Any]]) -> str:
    modes = [(r, mode, r[mode]["summary"]) for r in results for mode in MODES]
    lines = markdown_table(
        ["model", "mode", "goal reached / episodes", "decisions",
         "new prompt tokens a decision: median (later) / mean",
         "new chars: median (later) / mean", "cache hit tokens",
         "model s a decision, median (later)", "wall s, median (later)",
         "full prompts sent", "kept states restored"],
        ([r["model"], r[mode]["way"], f"{s['goal_reached']} / {s['episodes']}",
          s["decisions"], f"{s['new_tokens_median_later']} / {s['new_tokens_mean']}",
          f"{s['new_chars_median_later']} / {s['new_chars_mean']}", s["cached_tokens"],
          s["seconds_median_later"], s["wall_seconds_median_later"], s["starts"],
          s["restored"]] for r, mode, s in modes))
    lines += ["", *markdown_table(
        ["model", "mode", "task", "seed", "ended by", "goal", "steps", "full prompts"],
        ([r["model"], mode, e["task"], e["seed"], e["ended_by"], e["success"], e["steps"],
          e["starts"]] for r in results for mode in MODES for e in r[mode]["episodes"]))]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", default="qwen2.5-coder-1.5b", help="comma-separated")
    ap.add_argument("--scene", default="test_kitchen")
    ap.add_argument("--episodes", type=int, default=len(TASKS))
    ap.add_argument("--max-steps", type=int, default=30)
    ap.add_argument("--decide", default="", help="a listed way, e.g. option:examples")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--context-length", type=int, default=0,
                    help="override the config's context_length")
    ap.add_argument("--ending", choices=("compare", "model"), default="compare",
                    help="what ends a task: the model's own goal rules, asked once a family "
                    "as the bootstrap asks them (compare), or the model choosing done or "
                    "quit among the options (model: the paper's action-only baseline)")
    ap.add_argument("--json", default="", help="also write the results here")
    a = ap.parse_args(argv)
    results = []
    for model in filter(None, (m.strip() for m in a.models.split(","))):
        backend = open_backend(model, a.threads, a.context_length)
        try:
            try:
                way = way_of(backend, a.decide)
                ways = {"unkept": way, "full": way,
                        "conversation": dataclasses.replace(way, conversation=True)}
                DecideConfig.parse(ways["conversation"].table())  # one it cannot converse
            except ValueError as e:
                ap.error(f"--decide: {e}")
            goals = (ask_goals(backend, load_curriculum(), a.ending)[0]
                     if a.ending != "model" else None)
            runs: dict[str, list[dict[str, Any]]] = {m: [] for m in MODES}
            for i in range(a.episodes):
                task, seed = TASKS[i % len(TASKS)], a.seed + i
                for mode in MODES:
                    print(f"{model} {mode} episode {i + 1}/{a.episodes}: {task} (seed {seed})",
                          file=sys.stderr)
                    runs[mode].append(run_mode(backend, ways[mode], a.scene, task, seed,
                                               a.max_steps, goals,
                                               0 if mode == "unkept" else None))
        finally:
            backend.close()
        results.append({"model": model, **{m: {"way": ways[m].label() + (
            " (no kept states)" if m == "unkept" else ""), "episodes": runs[m],
                                                "summary": summary(runs[m])}
                                            for m in MODES}})
    return report("bench_conversation.py", argv, table(results), results, a.json)


if __name__ == "__main__":
    sys.exit(main())
