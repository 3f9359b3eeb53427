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

from .protocol import FAMILIES, family_name, family_of

BASELINE = "action-only"
OURS = "bootstrapped"


# ------------------------------------------------------------------------ scoring
def score(task: str, ended_by: str, start: Any, end: Any,
          target_present: bool | None = None) -> dict[str, Any]:
    """Success, units achieved and units in total, from the simulator's goal checker.

    `start`/`end` are the environment's ground-truth WorldStates before and after the
    episode (never shown to the agent). A find or slice task whose object does not exist
    in the kitchen is achieved by ending with `quit` (the paper's absent targets); one
    whose object exists (and a pick and place) needs the checker's yes and `done`; the checker
    alone scores `clear the countertops`, per object relocated, however it ended."""
    from ..sim.goals import check_goal, object_exists

    present = target_present
    if start is not None and present is not None:
        present = object_exists(task, start)
    if present is False:
        ok = ended_by == "quit"
        return {"success": ok, "achieved": int(ok), "units": 1, "target_present": False,
                "scored_by": "quit expected (object absent)"}
    if start is None or end is None:
        return {"success": False, "achieved": 0, "units": 1, "target_present": present,
                "scored_by": "no world state to check"}
    try:
        g = check_goal(task, start, end)
    except ValueError as e:
        return {"success": False, "achieved": 0, "units": 1, "target_present": present,
                "scored_by": str(e)}
    units = max(g.total, 1)
    if family_of(task) in ("find", "slice", "place") and ended_by != "done":
        # The agent must claim the goal: a find that stops (no rule, out of steps) where
        # the object happens to be in view at the start has found nothing.
        return {"success": False, "achieved": 0, "units": units, "target_present": present,
                "scored_by": f"goal checker says {bool(g.success)}, but ended by {ended_by}, "
                             "not done"}
    return {"success": bool(g.success), "achieved": min(int(g.achieved), units), "units": units,
            "target_present": present, "scored_by": "goal checker"}


def tokens(rec: dict[str, Any]) -> int:
    return int(rec.get("prompt_tokens", 0) or 0) + int(rec.get("completion_tokens", 0) or 0)


def used_llm(rec: dict[str, Any]) -> bool:
    return bool(rec.get("llm_calls", 0)) or tokens(rec) > 0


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


def _pair_key(rec: dict[str, Any]) -> tuple:
    return (rec.get("family"), rec.get("scene"), rec.get("task"), rec.get("trial"),
            rec.get("seed"))


def _mean(total: float, n: int) -> float | None:
    return None if n == 0 else total / n


def aggregate(records: Iterable[dict[str, Any]],
              agents: Sequence[str] | None = None) -> dict[str, Any]:
    """Table 1 from episode records: {"results": [row...], "ttest": {task: p},
    "ttest_detail": {task: {...}}}. Rows are ordered by family, then agent."""
    recs = list(records)
    fams = [f for f in FAMILIES if any(r["family"] == f for r in recs)]
    fams += sorted({r["family"] for r in recs} - set(fams))
    if agents is None:
        seen: list[str] = []
        for r in recs:
            if r["agent"] not in seen:
                seen.append(r["agent"])
        agents = sorted(seen, key=lambda a: (a != BASELINE, a != OURS, a))
    rows = []
    for fam in fams:
        for agent in agents:
            mine = [r for r in recs if r["family"] == fam and r["agent"] == agent]
            if mine:
                rows.append(_row(fam, agent, mine))
    ttest: dict[str, float | None] = {}
    detail: dict[str, dict[str, Any]] = {}
    if BASELINE in agents and OURS in agents:
        for fam in fams:
            base = {_pair_key(r): r for r in recs if r["family"] == fam and r["agent"] == BASELINE}
            ours = {_pair_key(r): r for r in recs if r["family"] == fam and r["agent"] == OURS}
            keys = [k for k in base if k in ours]
            res = paired_ttest([ours[k]["steps"] for k in keys], [base[k]["steps"] for k in keys])
            res["pairs_of"] = "steps per episode, bootstrapped vs action-only, same task/seed"
            ttest[family_name(fam)] = res["p"]
            detail[family_name(fam)] = res
    return {"results": rows, "ttest": ttest, "ttest_detail": detail}


def _row(fam: str, agent: str, recs: list[dict[str, Any]]) -> dict[str, Any]:
    units = sum(int(r.get("units", 1)) for r in recs)
    n = len(recs)
    success = sum(int(r.get("achieved", int(bool(r.get("success"))))) for r in recs)
    no_llm = sum(int(r.get("achieved", int(bool(r.get("success"))))) for r in recs
                 if not used_llm(r))
    steps = sum(int(r.get("steps", 0)) for r in recs)
    toks = sum(tokens(r) for r in recs)
    secs = sum(float(r.get("seconds", 0.0)) for r in recs)
    cost = sum(float(r.get("cost", 0.0) or 0.0) for r in recs)
    calls = sum(int(r.get("llm_calls", 0) or 0) for r in recs)
    ended: dict[str, int] = {}
    for r in recs:
        ended[r.get("ended_by", "?")] = ended.get(r.get("ended_by", "?"), 0) + 1
    models = sorted({str(r.get("model") or "none") for r in recs})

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
        "mean_steps": r3(_mean(steps, units)),
        "mean_tokens": r3(_mean(toks, units)),
        "mean_seconds": r3(_mean(secs, units)),
        "mean_llm_calls": r3(_mean(calls, units)),
        "mean_steps_per_episode": r3(_mean(steps, n)),
        "mean_tokens_per_episode": r3(_mean(toks, n)),
        "total_tokens": toks,
        "total_prompt_tokens": sum(int(r.get("prompt_tokens", 0) or 0) for r in recs),
        "total_completion_tokens": sum(int(r.get("completion_tokens", 0) or 0) for r in recs),
        "total_cost": round(cost, 6),
        "ended_by": dict(sorted(ended.items())),
    }
