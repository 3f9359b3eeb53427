"""PNG figures (matplotlib, Agg backend): success and tokens per task and agent, and the
tokens spent per curriculum task during bootstrapping. Each function returns PNG bytes,
or None when matplotlib is not installed (pip install 'cogagent[eval]')."""

from __future__ import annotations

import io
import textwrap
from collections.abc import Sequence
from typing import Any

AGENT_COLORS = {"action-only": "#d95f02", "bootstrapped": "#1b9e77"}


def _plt() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg", force=True)
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    return plt


def _png(fig: Any, plt: Any) -> bytes:
    buf = io.BytesIO()
    # No timestamps in the file: the same figures give the same bytes.
    fig.savefig(buf, format="png", dpi=100, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def _grouped(rows: Sequence[dict[str, Any]], value: str) -> tuple[list[str], list[str], dict]:
    tasks: list[str] = []
    agents: list[str] = []
    vals: dict[tuple[str, str], float] = {}
    for r in rows:
        agent = r.get("agent_label") or r["agent"]
        if r["task"] not in tasks:
            tasks.append(r["task"])
        if agent not in agents:
            agents.append(agent)
        v = r.get(value)
        vals[(r["task"], agent)] = float(v) if v is not None else 0.0
    return tasks, agents, vals


def wrap_label(text: str, width: int = 22) -> str:
    """Long task names on several lines, so that neighbouring labels never overlap."""
    return "\n".join(textwrap.wrap(text, width)) or text


def bar_chart(rows: Sequence[dict[str, Any]], value: str, title: str, ylabel: str,
              labels: dict[tuple[str, str], str] | None = None,
              all_zero: str = "") -> bytes | None:
    """Bars of `value` per task (groups) and agent (colours)."""
    plt = _plt()
    if plt is None or not rows:
        return None
    fig = bar_figure(plt, rows, value, title, ylabel, labels, all_zero)
    return _png(fig, plt)


def bar_figure(plt: Any, rows: Sequence[dict[str, Any]], value: str, title: str,
               ylabel: str, labels: dict[tuple[str, str], str] | None = None,
               all_zero: str = "") -> Any:
    """The figure of `bar_chart`. The value axis starts at 0; where every bar is 0 it
    runs to 1 and `all_zero` is written across it (no axis from -0.06 to 0.06)."""
    tasks, agents, vals = _grouped(rows, value)
    fig, ax = plt.subplots(figsize=(max(5.0, 2.2 * len(tasks)), 3.6))
    width = 0.8 / max(1, len(agents))
    for j, agent in enumerate(agents):
        xs = [i + (j - (len(agents) - 1) / 2) * width for i in range(len(tasks))]
        ys = [vals.get((t, agent), 0.0) for t in tasks]
        bars = ax.bar(xs, ys, width, label=agent,
                      color=AGENT_COLORS.get(agent.split(":")[0].split(" (")[0]))
        for b, t in zip(bars, tasks, strict=True):
            text = (labels or {}).get((t, agent), f"{vals.get((t, agent), 0.0):.4g}")
            ax.annotate(text, (b.get_x() + b.get_width() / 2, b.get_height()),
                        ha="center", va="bottom", fontsize=8)
    ax.set_xticks(range(len(tasks)))
    ax.set_xticklabels([wrap_label(t) for t in tasks], fontsize=8)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    # Below the axes: inside them the legend covered the bars' labels.
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.28),
              ncol=max(1, len(agents)), frameon=False)
    ax.margins(y=0.15)
    top = max(vals.values(), default=0.0)
    if top <= 0:
        ax.set_ylim(0, 1)
        if all_zero:
            ax.text(0.5, 0.5, all_zero, transform=ax.transAxes, ha="center", va="center",
                    fontsize=11, color="#555")
    else:
        ax.set_ylim(0, top * 1.15)
    fig.tight_layout()
    return fig


def success_png(rows: Sequence[dict[str, Any]]) -> bytes | None:
    labels = {(r["task"], r.get("agent_label") or r["agent"]): f"{r['success']}/{r['trials']}"
              for r in rows}
    return bar_chart(rows, "success_rate", "Success per task and agent", "success rate",
                     labels)


def tokens_png(rows: Sequence[dict[str, Any]]) -> bytes | None:
    return bar_chart(rows, "mean_tokens", "Tokens per task instance", "mean tokens",
                     all_zero="0 tokens: no model call in any episode")


def bootstrap_tokens_png(per_task: Sequence[dict[str, Any]]) -> bytes | None:
    """The paper's token figure: tokens spent on each curriculum task while bootstrapping,
    stacked by purpose."""
    plt = _plt()
    if plt is None or not per_task:
        return None
    names = [t["task"] for t in per_task]
    purposes: list[str] = []
    for t in per_task:
        for p in t["by_purpose"]:
            if p not in purposes:
                purposes.append(p)
    fig, ax = plt.subplots(figsize=(max(5.0, 1.6 * len(names)), 3.8))
    bottom = [0.0] * len(names)
    for p in purposes:
        ys = [float(t["by_purpose"].get(p, 0)) for t in per_task]
        ax.bar(range(len(names)), ys, 0.6, bottom=bottom, label=p)
        bottom = [b + y for b, y in zip(bottom, ys, strict=True)]
    for i, total in enumerate(bottom):
        ax.annotate(f"{int(total)}", (i, total), ha="center", va="bottom", fontsize=8)
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels([wrap_label(n) for n in names], fontsize=8)
    ax.set_ylabel("tokens (prompt + completion)")
    ax.set_title("Tokens per curriculum task during bootstrapping")
    if purposes:
        ax.legend(fontsize=7)
    ax.margins(y=0.15)
    ax.set_ylim(bottom=0)
    fig.tight_layout()
    return _png(fig, plt)


def learning_png(curve: Sequence[dict[str, Any]]) -> bytes | None:
    """The learning curve of a run that learned while working (`eval --learn`,
    `run --learn`): model tokens per episode, in the order the episodes ran, above each
    episode's success (or, where success is not known, whether it ended with done or
    quit). `curve` is results.json's `learning`: dicts with `tokens`, `llm_calls` and
    `success` (True, False or None) and `ended_by`."""
    plt = _plt()
    if plt is None or not curve:
        return None
    xs = list(range(1, len(curve) + 1))
    tokens = [float(c["tokens"]) for c in curve]
    calls = [int(c["llm_calls"]) for c in curve]
    known = all(c.get("success") is not None for c in curve)
    ok = [bool(c["success"]) if known else c.get("ended_by") in ("done", "quit")
          for c in curve]
    fig, (top, low) = plt.subplots(2, 1, sharex=True, figsize=(max(6.4, 0.18 * len(xs)), 4.6),
                                   gridspec_kw={"height_ratios": [3, 1]})
    top.bar(xs, tokens, 0.8, color="#7570b3")
    if len(xs) <= 40:
        for x, t, n in zip(xs, tokens, calls, strict=True):
            if n:
                top.annotate(str(n), (x, t), ha="center", va="bottom", fontsize=7)
    top.set_ylabel("model tokens")
    top.set_title("Learning curve: model tokens per episode"
                  + ("\n(above each bar: its model calls)" if len(xs) <= 40 else ""),
                  fontsize=10)
    if max(tokens, default=0.0) <= 0:
        top.set_ylim(0, 1)
        top.text(0.5, 0.5, "0 tokens: no model call in any episode", transform=top.transAxes,
                 ha="center", va="center", fontsize=11, color="#555")
    else:
        top.set_ylim(0, max(tokens) * 1.15)
    low.scatter(xs, [1 if o else 0 for o in ok], c=["#1b9e77" if o else "#d95f02" for o in ok],
                s=18, zorder=3)
    window = min(10, len(xs))  # the running rate over the last `window` episodes
    rate = [sum(ok[max(0, i - window + 1):i + 1]) / len(ok[max(0, i - window + 1):i + 1])
            for i in range(len(ok))]
    low.plot(xs, rate, color="#555", linewidth=1)
    low.set_ylim(-0.15, 1.15)
    low.set_yticks([0, 1])
    low.set_yticklabels(["no", "yes"])
    low.set_ylabel("success" if known else "done/quit")
    low.set_xlabel(f"episode, in the order it ran (line: the rate over the last {window})",
                   fontsize=9)
    fig.tight_layout()
    return _png(fig, plt)
