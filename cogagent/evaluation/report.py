"""What an evaluation writes (results.json, results.md, PNGs), and `cogagent report`'s
self-contained HTML page for a bootstrap or evaluation directory."""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..atomic import read_jsonl, write_bytes, write_json, write_text
from ..productions.explain import provenance_label
from ..sim.families import TASK_FAMILIES
from ..usage import Usage
from ..userfile import UserFileError, read_json
from . import plots
from .outcome import EpisodeOutcome
from .protocol import family_of
from .stats import aggregate

PAPER_TABLE = [
    # task, agent, success, success w/o LLM, steps, tokens (Zhu & Simmons 2024, Table 1;
    # GPT-4-0613 in AI2THOR)
    ("find a/an <object>", "action-only", "14 / 15", "-", 15.67, 54754.20),
    ("find a/an <object>", "bootstrapped", "15 / 15", "12 / 15", 15.80, 916.87),
    ("slice a/an <object>", "action-only", "15 / 15", "-", 28.20, 102806.60),
    ("slice a/an <object>", "bootstrapped", "15 / 15", "15 / 15", 29.13, 0.00),
    ("clear the countertops", "action-only", "15 / 15", "-", 5.13, 18924.87),
    ("clear the countertops", "bootstrapped", "15 / 15", "15 / 15", 7.47, 0.00),
]
PAPER_TTEST = {"find a/an <object>": 0.446, "slice a/an <object>": 0.347,
               "clear the countertops": 0.001}

CURRICULUM = {f.name: f.pattern for f in TASK_FAMILIES}
"""Short name -> the family as the curriculum (prompts/curriculum.txt) names it."""


# ----------------------------------------------------------------- results files
def ruleset_label(rules: str | Path | None) -> str:
    """A rule set named by its folder and where its rules came from (hand-written,
    learned from which model, induced): tables and plots name the agent by it, so that
    hand-written rules are never shown as bootstrapped ones."""
    if not rules:
        return "no rules"
    from ..productions.memory import ProceduralMemory

    try:
        memory = ProceduralMemory.load(Path(rules), python="skip")
    except Exception:  # a folder gone or broken since: its name is still worth showing
        return Path(rules).name
    kinds: list[str] = []
    for prod in memory:
        kind = provenance_label(prod)
        if kind not in kinds:
            kinds.append(kind)
    if any(p.count for p in memory):  # rewarded: the utilities were learned, not as written
        kinds.append("utilities learned")
    return f"{Path(rules).name} ({', '.join(kinds) or 'empty'})"


def paper_protocol(results: dict[str, Any]) -> bool:
    """Whether the paper's AI2THOR figures compare: its protocol in a kitchen or AI2THOR,
    not TextWorld's every valid task of every game, nor a user's adapter's world."""
    return (results.get("settings") or {}).get("env", "kitchen") in ("kitchen", "ai2thor")


def build_results(records: Sequence[dict[str, Any]], meta: dict[str, Any]) -> dict[str, Any]:
    """results.json's content: the table rows, the t-tests, and how they were made."""
    agg = aggregate(records)
    label = ruleset_label((meta.get("settings") or {}).get("rules"))
    for row in agg["results"]:
        row["agent_label"] = _agent_label(row, label)
    return {"results": agg["results"], "ttest": agg["ttest"],
            "ttest_detail": agg["ttest_detail"], "episodes": len(records),
            "rules_label": label, **meta}


def _agent_label(row: dict[str, Any], rules_label: str | None) -> str:
    """`bootstrapped: handwritten (hand-written)`, `action-only (smollm2-135m)`; with no
    rule set known (an older results file), the agent and its model."""
    model = row.get("model") if row.get("model") not in (None, "none") else None
    if row["agent"] == "bootstrapped" and rules_label:
        return f"bootstrapped: {rules_label}" + (f" + {model}" if model else "")
    return row["agent"] + (f" ({model})" if model else "")


def _fmt(x: Any, digits: int = 2) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{digits}f}"
    return str(x)


def table_rows(results: dict[str, Any]) -> list[list[str]]:
    """The paper's layout: Task, Agent, Success, Success w/o LLM, Steps, Tokens."""
    out = []
    for r in results["results"]:
        wo = "-" if r.get("success_without_llm") is None else \
            f"{r['success_without_llm']} / {r['trials']}"
        agent = r.get("agent_label") or _agent_label(r, None)
        imp = r.get("impossible") or {}
        imp_text = f"{imp['success']} / {imp['trials']}" if imp.get("trials") else "-"
        out.append([r["task"], agent, f"{r['success']} / {r['trials']}", imp_text, wo,
                    _fmt(r.get("mean_steps")), _fmt(r.get("mean_tokens"))])
    return out


HEADER = ["Task", "Agent", "Success", "of which impossible", "Success w/o LLM", "Steps",
          "Tokens"]
PAPER_HEADER = [h for h in HEADER if h != "of which impossible"]


def _md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _ttest_text(d: dict[str, Any]) -> str:
    p = "null" if d.get("p") is None else f"{d['p']:.4g}"
    note = f" — {d['note']}" if d.get("note") else ""
    return f"p = {p} (n = {d.get('n')} pairs){note}"


def results_markdown(results: dict[str, Any]) -> str:
    rows = [[f"`{r[0]}`", *r[1:]] for r in table_rows(results)]
    parts = ["# Evaluation results", "", _md_table(HEADER, rows), ""]
    parts += ["Steps and tokens are means over task instances (for clearing, over the objects "
              "that started on the countertops, as in the paper); success counts instances "
              "achieved. A task the world makes impossible (a find of an absent object, a "
              "slice with no knife) is achieved by `quit`; *of which impossible* counts "
              "those apart (achieved / posed).", ""]
    extra = [[f"`{r['task']}`", r["agent"], r["episodes"], _fmt(r.get("mean_seconds"), 3),
              _fmt(r.get("mean_steps_per_episode")), _fmt(r.get("mean_llm_calls")),
              _fmt(r.get("total_cost"), 4),
              ", ".join(f"{k} {v}" for k, v in r.get("ended_by", {}).items())]
             for r in results["results"]]
    parts += ["## More figures", "", _md_table(
        ["Task", "Agent", "Episodes", "Seconds", "Steps / episode", "LLM calls", "Cost",
         "Ended by"], extra), ""]
    if results.get("ttest_detail"):
        parts += ["## Paired t-test on steps (bootstrapped vs action-only)", ""]
        for task, d in results["ttest_detail"].items():
            parts.append(f"- `{task}`: {_ttest_text(d)}")
        parts.append("")
    if paper_protocol(results):
        parts += ["## The paper's figures (GPT-4-0613, AI2THOR), for comparison", "",
                  _md_table(PAPER_HEADER, [[f"`{r[0]}`", r[1], r[2], r[3], f"{r[4]:.2f}",
                                            f"{r[5]:.2f}"] for r in PAPER_TABLE]), "",
                  "Paired t-test p-values in the paper: " + ", ".join(
                      f"`{k}` {v}" for k, v in PAPER_TTEST.items()) + ".", ""]
    curve = results.get("learning")
    if curve:
        curve = learning_entries(curve, "results.json")
        parts += ["## Learning curve", "", learning_summary(curve), "",
                  f"![model tokens and success per episode]({LEARNING_PNG})", "",
                  _md_table(LEARNING_HEADER, learning_rows(curve)), ""]
    s = results.get("settings", {})
    if s:
        parts += ["## Settings", "", "```", json.dumps(s, indent=2, sort_keys=True), "```", ""]
    return "\n".join(parts)


def write_results(out: str | Path, records: Sequence[dict[str, Any]],
                  meta: dict[str, Any]) -> dict[str, Any]:
    """Write results.json, results.md, success.png and tokens.png into `out`."""
    out = Path(out)
    results = build_results(records, meta)
    write_json(out / "results.json", results)
    write_text(out / "results.md", results_markdown(results))
    for name, fn in (("success.png", plots.success_png), ("tokens.png", plots.tokens_png)):
        write_png(out / name, fn(results["results"]))
    if results.get("learning"):
        write_png(out / LEARNING_PNG, plots.learning_png(
            learning_entries(results["learning"], "results.json")))
    return results


def write_png(path: Path, png: bytes | None) -> None:
    """A figure written whole (atomic.write_bytes); none without matplotlib."""
    if png is not None:
        write_bytes(path, png)


# ------------------------------------------------------------------ learning curve
LEARNING_PNG = "learning.png"
LEARNING_HEADER = ["Episode", "Task", "Model calls", "Tokens", "Ended by", "Success"]


def learning_entries(raw: Any, source: str | Path) -> list[dict[str, Any]]:
    """A learning curve as results.json's `learning` (or a --learn folder's committed
    episodes) holds it, checked and normalised: per episode in order its key, task,
    model calls and tokens, ending and success (None where not known). UserFileError for
    one that is not a list of episode objects with counts."""
    if not isinstance(raw, list) or not all(isinstance(e, dict) for e in raw):
        raise UserFileError(f"{source}: `learning` must be a list of episode objects, as "
                            "`cogagent eval --learn` writes it")
    out = []
    for i, e in enumerate(raw, 1):
        try:
            u = Usage.from_record(e)
        except (TypeError, ValueError):
            raise UserFileError(f"{source}: `learning` episode {i}: model calls and tokens "
                                "must be whole numbers") from None
        success = e.get("success")
        if success is not None and not isinstance(success, bool):
            raise UserFileError(f"{source}: `learning` episode {i}: success must be true, "
                                "false or null")
        out.append({"episode": i, "key": str(e.get("key") or ""),
                    "task": str(e.get("task") or ""), "success": success,
                    "ended_by": str(e.get("ended_by") or ""), **u.to_record(),
                    "tokens": u.tokens})
    return out


def learning_rows(curve: Sequence[dict[str, Any]]) -> list[list[Any]]:
    return [[c["episode"], c["task"], c["llm_calls"], c["tokens"], c["ended_by"],
             "-" if c["success"] is None else ("yes" if c["success"] else "no")]
            for c in curve]


def learning_summary(curve: Sequence[dict[str, Any]]) -> str:
    """One sentence: model tokens (and successes) per episode in the first and the last
    episodes (ten each, fewer in a short run), so that a user sees the agent stop asking."""
    n = len(curve)
    k = min(10, max(1, n // 2))

    def part(xs: Sequence[dict[str, Any]]) -> str:
        toks = sum(c["tokens"] for c in xs) / len(xs)
        known = [c["success"] for c in xs if c["success"] is not None]
        won = f", {sum(known)}/{len(known)} succeeded" if known else ""
        return f"{toks:.1f} model tokens per episode{won}"

    if n < 2:
        return f"{n} episode: " + (part(curve) if curve else "nothing learned yet") + "."
    return (f"{n} episodes in the order they ran. First {k}: {part(curve[:k])}; last {k}: "
            f"{part(curve[-k:])}.")


def learning_of_folder(d: Path) -> list[dict[str, Any]] | None:
    """The curve of a --learn folder (made_by.txt `learn`): its committed episodes
    (state.json), success unknown (the folder records each episode's ending)."""
    state_path = d / "state.json"
    made = d / "made_by.txt"
    if not (state_path.is_file() and made.is_file()
            and made.read_text(errors="replace").strip() == "learn"):
        return None
    state = read_json(state_path, "learning checkpoint")
    if not isinstance(state, dict) or not isinstance(state.get("episodes"), list):
        raise UserFileError(f"{state_path}: not a checkpoint cogagent wrote")
    return learning_entries([{**e, "success": None} if isinstance(e, dict) else e
                             for e in state["episodes"]], state_path)


def learning_section(curve: Sequence[dict[str, Any]], png: bytes | None) -> str:
    where = (f" The figure is also written to <code>{LEARNING_PNG}</code> in this folder."
             if png is not None else "")
    return "\n".join([
        "<h2>Learning curve</h2>",
        f"<p>Model tokens and success per episode, in the order the episodes ran: as the "
        f"agent learns it stops asking the model. {_e(learning_summary(curve))}{where}</p>",
        _img(png, "learning curve: model tokens and success per episode"),
        f"<details><summary>Per episode ({len(curve)})</summary>"
        + _html_table(LEARNING_HEADER, learning_rows(curve)) + "</details>"])


# ---------------------------------------------------------------- bootstrap dirs
def find_ledger(d: Path) -> Path | None:
    """A bootstrap run's token ledger: DIR/ledger.jsonl, DIR/logs/ledger.jsonl, or any
    *ledger*.jsonl at the top of DIR."""
    for c in (d / "ledger.jsonl", d / "logs" / "ledger.jsonl"):
        if c.is_file():
            return c
    others = sorted(d.glob("*ledger*.jsonl"))
    return others[0] if others else None


def bootstrap_tokens(entries: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Tokens per curriculum task (in the order the run met them), split by purpose."""
    out: dict[str, dict[str, Any]] = {}
    for e in entries:
        raw = str(e.get("task") or "").strip()
        if "<" in raw:
            name = raw
        else:
            fam = family_of(raw) if raw else ""
            name = CURRICULUM.get(fam, raw or "(no task)")
        t = out.setdefault(name, {"task": name, "calls": 0, "prompt_tokens": 0,
                                  "completion_tokens": 0, "tokens": 0, "cost": 0.0,
                                  "seconds": 0.0, "by_purpose": {}, "critic_calls": 0})
        u = Usage.from_record(e)
        t["calls"] += 1
        t["critic_calls"] += e.get("purpose") == "critic"
        t["prompt_tokens"] += u.prompt_tokens
        t["completion_tokens"] += u.completion_tokens
        t["tokens"] += u.tokens
        t["cost"] += float(e.get("cost") or 0.0)
        t["seconds"] += float(e.get("seconds") or 0.0)
        purpose = str(e.get("purpose") or "other")
        t["by_purpose"][purpose] = t["by_purpose"].get(purpose, 0) + u.tokens
    return list(out.values())


def find_rules(d: Path, results: dict[str, Any] | None = None) -> Path | None:
    """The rules folder to draw: the one an evaluation used, else DIR/rules (a rules
    folder itself, or the *.rule files of DIR), else DIR itself."""
    cands: list[Path] = []
    if results:
        r = (results.get("settings") or {}).get("rules")
        if r:
            cands.append(Path(r))
    rd = d / "rules"
    if (rd / "rules").is_dir():
        cands.append(rd)
    cands.append(d)
    if rd.is_dir():
        cands.append(rd)
    for c in cands:
        if c.is_dir() and (any(c.glob("*.rule")) or any((c / "rules").glob("*.rule"))
                           or (c / "python").is_dir()):
            return c
    return None


def tree_lines(node: Any) -> list[str]:
    """A decision tree (explain.Node) as indented text."""
    if node is None:
        return []
    if node.leaf:
        return [f"→ {node.label}"]
    lines = [f"{node.label} ?"]
    for i, (branch, label) in enumerate(((node.yes, "yes"), (node.no, "no "))):
        sub = tree_lines(branch) or ["→ (nothing)"]
        last = i == 1
        lines.append(("└─ " if last else "├─ ") + f"{label}: " + sub[0])
        lines += [("   " if last else "│  ") + x for x in sub[1:]]
    return lines


def rules_section(rules_dir: Path) -> str:
    from ..productions.explain import family_tree, hierarchy, to_mermaid
    from ..productions.memory import ProceduralMemory

    try:
        memory = ProceduralMemory.load(rules_dir, python="skip")  # code never runs here
    except Exception as e:  # a broken rule file should not stop the rest of the report
        return f"<h2>Learned rules</h2><p>Cannot load {_e(rules_dir)}: {_e(e)}</p>"
    parts = [f"<h2>Rules as decision trees</h2><p>{len(memory)} rules in "
             f"<code>{_e(rules_dir)}</code>. Each family reads as a decision list, highest "
             "utility first: a node tests one rule's conditions; <em>yes</em> is its "
             "effect, <em>no</em> the next rule.</p>"]
    for fam in memory.families():
        prods = [p for p in memory if p.family == fam]
        lines = tree_lines(family_tree(prods))
        parts.append(f"<h3><code>{_e(fam)}</code> ({len(prods)} rules)</h3>"
                     f"<pre class='tree'>{_e(chr(10).join(lines))}</pre>")
    rows = [[p.family, p.name, f"{p.utility:.3f}", p.count, provenance_label(p)]
            for p in sorted(memory, key=lambda p: (p.family, -p.utility, p.name))]
    parts.append("<h3>Utilities</h3><p>Each rule's utility U (learned, or as written) and "
                 "count N (how often it was rewarded).</p>"
                 + _html_table(["Family", "Rule", "U", "N", "Source"], rows))
    hier = hierarchy(memory)
    parts.append("<h3>Task hierarchy</h3><pre class='tree'>" + _e("\n".join(
        f"{fam} → {', '.join(called) or '(nothing)'}" for fam, called in hier.items()))
        + "</pre>")
    parts.append("<details><summary>Mermaid source (paste into any Mermaid viewer)</summary>"
                 f"<pre>{_e(to_mermaid(memory))}</pre></details>")
    return "\n".join(parts)


# ------------------------------------------------------------------------- HTML
def _e(x: Any) -> str:
    return html.escape(str(x))


def _img(png: bytes | None, alt: str) -> str:
    if png is None:
        return f"<p><em>{_e(alt)}: no figure (matplotlib is not installed).</em></p>"
    return (f"<img alt='{_e(alt)}' src='data:image/png;base64,"
            f"{base64.b64encode(png).decode('ascii')}'>")


def _html_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    head = "".join(f"<th>{_e(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{_e(c)}</td>" for c in row) + "</tr>"
                   for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


CSS = """body{font-family:system-ui,sans-serif;max-width:70rem;margin:2rem auto;padding:0 1rem;
color:#222}table{border-collapse:collapse;margin:1rem 0}th,td{border:1px solid #bbb;
padding:.3rem .6rem;text-align:left}th{background:#eee}pre{background:#f6f6f6;padding:.6rem;
overflow-x:auto;font-size:.85rem}img{max-width:100%;display:block;margin:1rem 0}
code{background:#f2f2f2;padding:0 .2rem}"""


def settings_section(results: dict[str, Any]) -> str:
    """What the run was: where, with which rules and model, and how (first on the page)."""
    s = results.get("settings") or {}
    games = (results.get("protocol") or {}).get("games") or []
    world = (f"{len(games)} TextWorld games: " + ", ".join(Path(g).name for g in games)
             if games else f"{s.get('env', 'kitchen')} scene {s.get('scene')}")
    rows = [["World", world],
            ["Rules", f"{results.get('rules_label') or ruleset_label(s.get('rules'))} — "
                      f"{s.get('rules')}"],
            ["Model", (s.get("model") or "none (rules only)")
             + (" (replayed)" if s.get("replay") else "")],
            ["Agents", ", ".join(s.get("agents") or [])],
            ["Tasks", ", ".join(s.get("tasks") or []) or "the whole protocol"],
            ["Trials, seed, max steps", f"{s.get('trials')}, {s.get('seed')}, "
                                        f"{s.get('max_steps')}"]]
    targets = {k: v for k, v in (results.get("protocol") or {}).items() if k != "games"}
    if targets:
        rows.append(["Targets", "; ".join(f"{k}: {', '.join(map(str, v))}"
                                          for k, v in targets.items())])
    return "<h2>Settings</h2>" + _html_table(["Setting", "Value"], rows)


def _trace_text(path: Path) -> str:
    """An episode's trace as the terminal shows it, one step a line."""
    lines = []
    for rec in read_jsonl(path) if path.is_file() else []:
        st = rec.get("step", rec) if isinstance(rec, dict) else None
        if not isinstance(st, dict) or "action" not in st:
            continue
        by = st.get("production") or ("LLM" if st.get("llm") else "-")
        ok = "ok" if st.get("success") else f"failed: {st.get('error')}"
        lines.append(f"{st.get('step', ''):>3} [{st.get('stack', '')}] {by}: "
                     f"{st['action']} -> {ok}")
    return "\n".join(lines) or "(no trace)"


def results_section(d: Path, results: dict[str, Any]) -> str:
    parts = ["<h2>Results</h2>", _html_table(HEADER, table_rows(results))]
    if results.get("ttest_detail"):
        items = "".join(f"<li><code>{_e(t)}</code>: {_e(_ttest_text(v))}</li>"
                        for t, v in results["ttest_detail"].items())
        parts.append(f"<p>Paired t-test on steps, bootstrapped vs action-only:</p><ul>{items}</ul>")
    rows = results["results"]
    parts.append(_img(plots.success_png(rows), "success per task and agent"))
    parts.append(_img(plots.tokens_png(rows), "tokens per task and agent"))
    if paper_protocol(results):
        parts.append("<h3>The paper's figures (GPT-4-0613, AI2THOR)</h3>" + _html_table(
            PAPER_HEADER, [[r[0], r[1], r[2], r[3], f"{r[4]:.2f}", f"{r[5]:.2f}"]
                           for r in PAPER_TABLE]))
    eps, traces = [], []
    for f in sorted((d / "episodes").rglob("*.json")) if (d / "episodes").is_dir() else []:
        try:
            o = EpisodeOutcome.from_dict(read_json(f, "episode record"))
        except (UserFileError, AttributeError, TypeError):
            continue  # not an episode record (or not one any more): nothing to list
        sp = o.spec
        row = [sp.agent, sp.task, Path(sp.scene).name, sp.trial, sp.seed,
               f"{o.achieved}/{o.units}", o.ended_by, o.steps, o.usage.tokens]
        eps.append(row)
        trace = _trace_text(d / o.trace) if o.trace else "(no trace)"
        traces.append(f"<details><summary>{_e(' · '.join(map(str, row[:8])))}</summary>"
                      f"<pre>{_e(trace)}</pre></details>")
    if eps:
        parts.append(f"<details><summary>All {len(eps)} episodes</summary>" + _html_table(
            ["Agent", "Task", "Scene", "Trial", "Seed", "Achieved", "Ended by", "Steps",
             "Tokens"], eps) + "</details>")
        parts.append(f"<details><summary>Every episode's trace ({len(eps)})</summary>"
                     + "".join(traces) + "</details>")
    return "\n".join(parts)


def _calls_text(t: dict[str, Any]) -> str:
    """A family's calls as the bootstrap's terminal lines count them: its episodes' calls,
    and the critic's apart (`16 (+1 critic)`)."""
    critic = t.get("critic_calls", 0)
    return f"{t['calls'] - critic} (+{critic} critic)" if critic else str(t["calls"])


def bootstrap_section(ledger: Path) -> str:
    per_task = bootstrap_tokens(read_jsonl(ledger))
    if not per_task:
        return f"<h2>Bootstrapping</h2><p>The ledger {_e(ledger)} is empty.</p>"
    rows = [[t["task"], _calls_text(t), t["prompt_tokens"], t["completion_tokens"],
             t["tokens"], f"{t['cost']:.4f}", f"{t['seconds']:.1f}"] for t in per_task]
    total = sum(t["tokens"] for t in per_task)
    return "\n".join([
        "<h2>Tokens per curriculum task during bootstrapping</h2>",
        f"<p>From <code>{_e(ledger)}</code>: {sum(t['calls'] for t in per_task)} LLM calls, "
        f"{total} tokens.</p>",
        _html_table(["Curriculum task", "Calls", "Prompt tokens", "Completion tokens",
                     "Tokens", "Cost", "Seconds"], rows),
        _img(plots.bootstrap_tokens_png(per_task), "tokens per curriculum task")])


def _section(render: Callable[..., str], source: Path, *args: Any) -> str:
    """A section rendered from a file found in the folder; a file without the layout
    cogagent writes (a list for an object, a line that is no record) is one error."""
    try:
        return render(*args)
    except (AttributeError, KeyError, TypeError, ValueError) as e:
        raise UserFileError(f"{source}: not as cogagent writes it ({type(e).__name__}: "
                            f"{e})") from None


def render_report(d: str | Path) -> str:
    """The HTML page for a bootstrap or evaluation directory. Raises FileNotFoundError
    when the folder holds none of results.json, a ledger or rules."""
    return _render(Path(d))[0]


def _render(d: Path) -> tuple[str, dict[str, bytes]]:
    """The page, and the figures to write beside it (the learning curve's PNG)."""
    if not d.is_dir():
        raise FileNotFoundError(f"{d}: no such directory")
    results = None
    if (d / "results.json").exists():
        results = read_json(d / "results.json", "results file")
        if not isinstance(results, dict):
            raise UserFileError(f"{d / 'results.json'}: must be a JSON object, as "
                                "`cogagent eval` writes it")
    ledger = find_ledger(d)
    rules = find_rules(d, results)
    curve = None
    if results is not None and results.get("learning"):
        curve = learning_entries(results["learning"], d / "results.json")
    elif results is None:
        curve = learning_of_folder(d)
    if results is None and ledger is None and rules is None and curve is None:
        raise FileNotFoundError(f"{d} holds no results.json, no ledger.jsonl and no rules: "
                                "not an evaluation or bootstrap directory")
    body = [f"<h1>cogagent report: {_e(d.name or d)}</h1>"]
    if results is not None:
        body.append(_section(settings_section, d / "results.json", results))
        body.append(_section(results_section, d / "results.json", d, results))
    figures: dict[str, bytes] = {}
    if curve:
        png = plots.learning_png(curve)  # checked and normalised: whole numbers
        if png is not None:
            figures[LEARNING_PNG] = png
        body.append(learning_section(curve, png))
    if ledger is not None:
        body.append(_section(bootstrap_section, ledger, ledger))
    if rules is not None:
        body.append(rules_section(rules))
    return ("<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            f"<title>cogagent report: {_e(d.name)}</title><style>{CSS}</style></head>"
            f"<body>\n" + "\n".join(body) + "\n</body></html>\n"), figures


def write_report(d: str | Path) -> Path:
    """DIR/report.html, and the figures a user may want apart from it (a run that learned
    while working: DIR/learning.png)."""
    page, figures = _render(Path(d))
    for name, png in figures.items():
        write_png(Path(d) / name, png)
    path = Path(d) / "report.html"
    write_text(path, page)
    return path
