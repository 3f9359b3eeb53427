"""Scoring one episode, and the per-family statistics of the paper's Table 1.

An episode *record* is a plain dict (what `out/episodes/<key>.json` holds). The fields
the statistics read: agent, model, family, task, trial, scene, steps, llm_calls,
prompt_tokens, completion_tokens, seconds, cost, success, achieved, units.

Units: a find or slice episode is one task instance (units = 1); a clearing episode is
as many instances as objects started on the countertops, and `achieved` counts the ones
relocated (paper: "success counted per object relocated"). Means are over task
instances, as in the paper's table ("averaged over all task instances"): for clearing,
an episode's steps, tokens and seconds are shared among its objects. The per-episode
means are reported beside them.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

from ..sim.goals import score_episode as score  # noqa: F401  (the one success rule, as `run`'s)
from ..usage import Usage
from .outcome import EpisodeOutcome
from .protocol import FAMILIES, family_name

BASELINE = "action-only"
OURS = "bootstrapped"


def used_llm(o: EpisodeOutcome) -> bool:
    return o.usage.calls > 0 or o.usage.tokens > 0


# --------------------------------------------------------------------- statistics
def paired_ttest(a: Sequence[float], b: Sequence[float]) -> dict[str, Any]:
    """Paired-sample t-test (scipy.stats.ttest_rel) of a against b, two-sided.

    Returns {"p": float or None, "t": float or None, "n": pairs, "note": str}. Degenerate
    samples do not raise: fewer than two pairs, or all differences equal (no variance,
    so t is undefined), give p = None with a note saying why."""
    n = len(a)
    if n != len(b):
        raise ValueError(f"paired samples differ in length ({n} and {len(b)})")
    out: dict[str, Any] = {"p": None, "t": None, "n": n, "note": ""}
    if n < 2:
        out["note"] = f"{n} pair(s): a paired t-test needs at least 2"
        return out
    diffs = [float(x) - float(y) for x, y in zip(a, b, strict=True)]
    if all(d == diffs[0] for d in diffs):
        out["note"] = ("identical steps in every pair" if diffs[0] == 0 else
                       "the same difference in every pair") + \
            " (zero variance): the t statistic is undefined"
        return out
    try:
        from scipy import stats
    except ImportError:
        out["note"] = "scipy is not installed (pip install 'cogagent[eval]')"
        return out
    res = stats.ttest_rel(list(map(float, a)), list(map(float, b)))
    t, p = float(res.statistic), float(res.pvalue)
    out["t"] = None if math.isnan(t) else t
    if math.isnan(p):
        out["note"] = "scipy returned NaN"
    else:
        out["p"] = p
    return out


def _pair_key(o: EpisodeOutcome) -> tuple:
    s = o.spec
    return (s.family, s.scene, s.task, s.trial, s.seed)


def _mean(total: float, n: int) -> float | None:
    return None if n == 0 else total / n


def aggregate(records: Iterable[dict[str, Any] | EpisodeOutcome],
              agents: Sequence[str] | None = None) -> dict[str, Any]:
    """Table 1 from episode records (or outcomes): {"results": [row...], "ttest": {task:
    p}, "ttest_detail": {task: {...}}}. Rows are ordered by family, then agent."""
    recs = [r if isinstance(r, EpisodeOutcome) else EpisodeOutcome.from_dict(r)
            for r in records]
    fams = [f for f in FAMILIES if any(r.spec.family == f for r in recs)]
    fams += sorted({r.spec.family for r in recs} - set(fams))
    if agents is None:
        seen: list[str] = []
        for r in recs:
            if r.spec.agent not in seen:
                seen.append(r.spec.agent)
        agents = sorted(seen, key=lambda a: (a != BASELINE, a != OURS, a))
    rows = []
    for fam in fams:
        for agent in agents:
            mine = [r for r in recs if r.spec.family == fam and r.spec.agent == agent]
            if mine:
                rows.append(_row(fam, agent, mine))
    ttest: dict[str, float | None] = {}
    detail: dict[str, dict[str, Any]] = {}
    if BASELINE in agents and OURS in agents:
        for fam in fams:
            base = {_pair_key(r): r for r in recs
                    if r.spec.family == fam and r.spec.agent == BASELINE}
            ours = {_pair_key(r): r for r in recs if r.spec.family == fam and r.spec.agent == OURS}
            keys = [k for k in base if k in ours]
            res = paired_ttest([ours[k].steps for k in keys], [base[k].steps for k in keys])
            res["pairs_of"] = "steps per episode, bootstrapped vs action-only, same task/seed"
            ttest[family_name(fam)] = res["p"]
            detail[family_name(fam)] = res
    return {"results": rows, "ttest": ttest, "ttest_detail": detail}


def _row(fam: str, agent: str, recs: list[EpisodeOutcome]) -> dict[str, Any]:
    units = sum(r.units for r in recs)
    n = len(recs)
    success = sum(r.achieved for r in recs)
    no_llm = sum(r.achieved for r in recs if not used_llm(r))
    steps = sum(r.steps for r in recs)
    usage = sum((r.usage for r in recs), Usage())
    toks = usage.tokens
    secs = sum(r.seconds for r in recs)
    cost = sum(r.cost for r in recs)
    calls = usage.calls
    ended: dict[str, int] = {}
    for r in recs:
        ended[r.ended_by] = ended.get(r.ended_by, 0) + 1
    models = sorted({r.model or "none" for r in recs})
    impossible = [r for r in recs if r.spec.possible is False]

    def r3(x: float | None) -> float | None:
        return None if x is None else round(x, 3)

    return {
        "task": family_name(fam),
        "family": fam,
        "agent": agent,
        "model": models[0] if len(models) == 1 else ",".join(models),
        "episodes": n,
        "trials": units,
        "success": success,
        "success_rate": r3(_mean(success, units)),
        # The paper reports it for the bootstrapped agent; every step of the baseline
        # is an LLM call, so its column is "-".
        "success_without_llm": None if agent == BASELINE else no_llm,
        # Counted apart too: tasks the world makes impossible, achieved by `quit`.
        "impossible": {"trials": len(impossible),
                       "success": sum(int(bool(r.success)) for r in impossible)},
        "mean_steps": r3(_mean(steps, units)),
        "mean_tokens": r3(_mean(toks, units)),
        "mean_seconds": r3(_mean(secs, units)),
        "mean_llm_calls": r3(_mean(calls, units)),
        "mean_steps_per_episode": r3(_mean(steps, n)),
        "mean_tokens_per_episode": r3(_mean(toks, n)),
        "total_tokens": toks,
        "total_prompt_tokens": usage.prompt_tokens,
        "total_completion_tokens": usage.completion_tokens,
        "total_cost": round(cost, 6),
        "ended_by": dict(sorted(ended.items())),
    }
