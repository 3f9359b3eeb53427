"""Run one scored task with either agent of the paper's comparison.

* "bootstrapped": the rules of a rules folder; with a backend, when no rule applies it
  asks the model for one immediate action and learns nothing; without one it ends with
  `no_rule` where the rules run out. With a `learner` (learn.working, `--learn DIR`) it
  runs on DIR's rules and the model's decisions are chunked into them; the caller
  commits the episode (`learner.commit`) once its results are written.
* "action-only": no rules; the same action-selection prompt and constraint every step.
Both return the engine's EpisodeResult, so traces and summaries are the same.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..atomic import write_text
from ..backends import Backend, TokenLedger
from ..engine.agent import EpisodeResult
from ..engine.episode import run_episode
from ..knowledge.world import WorldKnowledge
from ..productions.memory import ProceduralMemory, load_ruleset
from ..sim.types import Environment, ResetOptions
from .caller import ModelCaller
from .curriculum import load_descriptions
from .deciders import ModelDecider
from .log import RunLog
from .selection import DEFAULT_SCALE
from .sources import ActionOnlySource, LearningSource
from .working import WorkLearner

AGENTS = ("bootstrapped", "action-only")


def run_task(env: Environment, scene: str, task: str, *, agent: str = "bootstrapped",
             rules_dir: str | Path | None = None, backend: Backend | None = None,
             ledger: TokenLedger | None = None, seed: int | None = None, agent_seed: int = 0,
             max_steps: int = 100, on_step=None, trace_path: str | Path | None = None,
             options: ResetOptions | None = None, scale: float = DEFAULT_SCALE,
             python: str = "refuse", learner: WorkLearner | None = None) -> EpisodeResult:
    """One episode; `python`: what to do with the rules folder's Python rules ("run"
    only when the user asked, see ProceduralMemory.load)."""
    if agent not in AGENTS:
        raise ValueError(f"unknown agent {agent!r}; choose one of {', '.join(AGENTS)}")
    if learner is not None:
        if agent != "bootstrapped":
            raise ValueError("only the bootstrapped agent learns (--learn)")
        return _learning_episode(env, scene, task, learner, seed=seed, agent_seed=agent_seed,
                                 max_steps=max_steps, on_step=on_step, options=options,
                                 trace_path=trace_path)
    call = ModelCaller(backend, ledger, RunLog()) if backend is not None else None
    if agent == "bootstrapped":
        memory, world, ends = load_ruleset(rules_dir, python=python)
        source = (LearningSource(ModelDecider(call, memory.families(), end_conditions=ends,
                                              descriptions=load_descriptions(), scale=scale),
                                 call=call) if call is not None else None)
    else:
        if call is None:
            raise ValueError("the action-only agent needs a model (--model)")
        memory, world, ends = ProceduralMemory(), WorldKnowledge(), {}
        source = ActionOnlySource(call, scale=scale)
    result = run_episode(env, scene, task, memory, world=world, source=source, seed=seed,
                         agent_seed=agent_seed, max_steps=max_steps, learn_utilities=False,
                         end_conditions=ends, on_step=on_step, options=options)
    if trace_path is not None:
        write_trace(trace_path, result, agent=agent)
    return result


def _learning_episode(env: Environment, scene: str, task: str, learner: WorkLearner, *,
                      trace_path: str | Path | None, **kwargs) -> EpisodeResult:
    """An episode on DIR's rules, learning as the bootstrap does (utilities too)."""
    result = run_episode(env, scene, task, learner.memory, world=learner.world,
                         source=learner.source, supervisor=learner.source.supervisor(),
                         learn_utilities=True, end_conditions=learner.end_conditions,
                         **kwargs)
    learner.episode_ended(result)
    if trace_path is not None:
        write_trace(trace_path, result, agent="bootstrapped")
    return result


def write_trace(path: str | Path, result: EpisodeResult, **extra) -> None:
    """The episode as JSONL: one line per step, then the summary line (atomic)."""
    lines = [json.dumps({"step": r.to_dict()}) for r in result.trace]
    lines.append(json.dumps({"summary": {**result.summary(), **extra}}))
    write_text(path, "\n".join(lines) + "\n")


__all__ = ["AGENTS", "run_task", "write_trace"]
