"""`cogagent eval` and `cogagent report` end to end: the hand-written rules through the full
protocol (zero tokens, every task solved), the same results with 2 workers, resuming,
the action-only agent recorded and replayed, TextWorld games, and the HTML report."""

import html
import json
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner
from learn_helpers import records, untimed

from cogagent.cli_eval import eval_cmd, report


def runner() -> CliRunner:
    try:
        return CliRunner(mix_stderr=False)  # click 8.1
    except TypeError:
        return CliRunner()  # click >= 8.2 keeps stderr apart


def run_eval(*args: str):
    r = runner().invoke(eval_cmd, list(args), catch_exceptions=False)
    return r


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    """The full default protocol, hand-written rules, bootstrapped agent, no model."""
    out = tmp_path_factory.mktemp("eval") / "out"
    r = run_eval("--rules", "handwritten", "--scene", "test_kitchen", "--out", str(out),
                 "--seed", "0", "--json")
    assert r.exit_code == 0, r.output
    return out, r


def test_handwritten_rules_solve_every_task_with_zero_tokens(full):
    out, r = full
    res = json.loads(r.stdout)
    assert res == json.loads((out / "results.json").read_text())
    assert res["episodes"] == 33
    rows = {r["task"]: r for r in res["results"]}
    assert list(rows) == ["find a/an <object>", "slice a/an <object>", "clear the countertops"]
    for row in rows.values():
        assert row["agent"] == "bootstrapped" and row["model"] == "none"
        assert row["trials"] == 15 and row["success"] == 15
        assert row["success_without_llm"] == 15
        assert row["mean_tokens"] == 0 and row["total_tokens"] == 0
        assert row["mean_steps"] > 0 and row["mean_seconds"] >= 0
    assert rows["find a/an <object>"]["ended_by"] == {"done": 12, "quit": 3}
    assert rows["find a/an <object>"]["impossible"] == {"trials": 3, "success": 3}
    assert rows["slice a/an <object>"]["impossible"] == {"trials": 0, "success": 0}
    assert rows["clear the countertops"]["episodes"] == 3
    assert res["protocol"]["find_absent"] == ["Fork"]
    assert res["ttest"] == {}  # one agent: nothing to compare


def test_run_and_eval_share_one_success_rule(full, tmp_path):
    """`cogagent run --json` scores an episode as `cogagent eval` does: the absent fork
    ended with `quit` is a success in both, and without the quit rule a failure in both."""
    from cogagent.cli_engine import run

    out, _ = full
    fork = json.loads(next((out / "episodes").rglob("*fork__t0.json")).read_text())
    assert fork["ended_by"] == "quit" and fork["success"] is True
    r = runner().invoke(run, ["find a/an fork", "--seed", str(fork["seed"]), "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["success"] is True
    rules = tmp_path / "noquit"
    shutil.copytree(Path(__file__).parents[1] / "examples/rules/handwritten", rules)
    find = rules / "find.rule"
    find.write_text(find.read_text().split("RULE find_quit")[0])
    r = runner().invoke(run, ["find a/an fork", "--rules", str(rules), "--json"])
    summary = json.loads(r.stdout)
    assert summary["ended_by"] != "quit" and summary["success"] is False
    res = run_eval("--rules", str(rules), "--tasks", "find", "--trials", "1", "--out",
                   str(tmp_path / "ev"), "--json")
    row = json.loads(res.stdout)["results"][0]
    assert row["success"] == 4 and row["impossible"] == {"trials": 1, "success": 0}


def test_eval_writes_traces_ledgers_table_and_plots(full):
    out, r = full
    recs = records(out)
    assert len(recs) == 33
    for rec in recs.values():
        trace = (out / rec["trace"]).read_text().splitlines()
        assert len(trace) >= rec["steps"]
        assert (out / rec["ledger"]).read_text() == ""  # no LLM call was made
    md = (out / "results.md").read_text()
    assert "| Task | Agent | Success | of which impossible | Success w/o LLM |" in md
    assert ("| `slice a/an <object>` | bootstrapped: handwritten (hand-written) | 15 / 15 | - "
            "| 15 / 15 |") in md
    assert "rules only" not in md and "The paper's figures" in md
    for png in ("success.png", "tokens.png"):
        assert (out / png).read_bytes().startswith(b"\x89PNG")
    lines = [x for x in r.stderr.splitlines() if x.startswith("[")]
    assert len(lines) == 33 and "find a/an egg (trial 0, seed 0): success" in lines[0]


def test_two_workers_give_the_same_results(full, tmp_path):
    out, _ = full
    out2 = tmp_path / "out2"
    r = run_eval("--rules", "handwritten", "--out", str(out2), "--workers", "2")
    assert r.exit_code == 0, r.output
    one = json.loads((out / "results.json").read_text())
    two = json.loads((out2 / "results.json").read_text())
    assert untimed(one) == untimed(two)
    assert untimed(records(out)) == untimed(records(out2))


def test_interrupted_eval_resumes(full, tmp_path):
    src, _ = full
    out = tmp_path / "resumed"
    shutil.copytree(src, out)
    before = records(out)
    victim = out / "episodes/bootstrapped/slice/test_kitchen__slice-a-an-lettuce__t1.json"
    victim.unlink()
    stamps = {p: p.stat().st_mtime_ns for p in (out / "episodes").rglob("*.json")}
    r = run_eval("--rules", "handwritten", "--out", str(out), "--seed", "0")
    assert r.exit_code == 0, r.output
    lines = [x for x in r.stderr.splitlines() if x.startswith("[")]
    fresh = [x for x in lines if not x.endswith("(already done)")]
    assert len(lines) == 33 and len(fresh) == 1 and "slice a/an lettuce (trial 1" in fresh[0]
    assert victim.exists()
    assert len(stamps) == 32  # the 33 episodes but the victim
    assert all(p.stat().st_mtime_ns == t for p, t in stamps.items())  # nothing else reran
    assert untimed(records(out)) == untimed(before)


def test_an_out_folder_holds_one_evaluation(full, tmp_path):
    src, _ = full
    out = tmp_path / "other"
    shutil.copytree(src, out)
    r = runner().invoke(eval_cmd, ["--rules", "handwritten", "--out", str(out),
                                   "--max-steps", "20"])
    assert r.exit_code == 1 and "other settings (max_steps)" in r.stderr


@pytest.mark.parametrize("args,message", [
    (["--agents", "action-only"], "needs --model"),
    (["--agents", "dreamer"], "unknown agent"),
    (["--env", "textworld"], "needs --games"),
    (["--tasks", "dance"], "no family 'dance'"),
    (["--rules", "no-such-rules"], "no rules folder"),
])
def test_usage_errors(tmp_path, args, message):
    r = runner().invoke(eval_cmd, ["--out", str(tmp_path / "o"), *args])
    assert r.exit_code != 0 and message in r.stderr


# ------------------------------------------------------ action-only: replayed
# A real run of SmolLM2-135M, recorded with (see tests/data/eval/README.md):
#   cogagent eval --rules handwritten --model smollm2-135m --agents bootstrapped,action-only
#     --tasks find,clear --trials 1 --max-steps 4 --record --out /tmp/eval-record
RECORDED = Path(__file__).parent / "data" / "eval" / "recordings"
REPLAY_ARGS = ["--rules", "handwritten", "--model", "smollm2-135m", "--tasks", "find,clear",
               "--trials", "1", "--max-steps", "4", "--json", "--replay", str(RECORDED)]


def test_action_only_agent_replayed_from_a_real_run(tmp_path):
    first = run_eval(*REPLAY_ARGS, "--out", str(tmp_path / "one"))
    assert first.exit_code == 0, first.output
    res = json.loads(first.stdout)
    rows = {(r["task"], r["agent"]): r for r in res["results"]}
    base = rows["find a/an <object>", "action-only"]
    boot = rows["find a/an <object>", "bootstrapped"]
    assert base["model"] == "smollm2-135m" and base["mean_tokens"] > 0
    assert base["success_without_llm"] is None and base["trials"] == 5
    assert boot["mean_tokens"] == 0 and boot["trials"] == 5  # rules only, no call
    assert set(res["ttest"]) == {"find a/an <object>", "clear the countertops"}
    ledgers = [json.loads(x) for p in (tmp_path / "one/episodes/action-only/find").rglob(
        "*.ledger.jsonl") for x in p.read_text().splitlines()]
    assert ledgers and all(e["purpose"] == "baseline_action" for e in ledgers)
    assert all(e["model"] == "smollm2-135m" for e in ledgers)
    tokens = sum(e["prompt_tokens"] + e["completion_tokens"] for e in ledgers)
    assert tokens == base["total_tokens"]
    # Every step of the baseline is one model call (at most 4 steps per episode here).
    traces = [json.loads(x) for p in (tmp_path / "one/episodes/action-only/find").rglob(
        "*.jsonl") if not p.name.endswith(".ledger.jsonl") for x in p.read_text().splitlines()]
    steps = [t["step"] for t in traces if "step" in t]
    assert steps and all(s["llm"] for s in steps)

    # The same recording with two workers gives the same results.
    second = run_eval(*REPLAY_ARGS, "--out", str(tmp_path / "two"), "--workers", "2")
    assert second.exit_code == 0, second.output
    replayed = json.loads(second.stdout)
    assert untimed(replayed["results"]) == untimed(res["results"])
    assert replayed["ttest"] == res["ttest"]


# ------------------------------------------------------------------------ TextWorld
def test_eval_on_textworld_games(tmp_path):
    pytest.importorskip("textworld")
    from cogagent.sim.tw_games import make_game

    games = tmp_path / "games"
    make_game("--recipe 2 --take 2 --open --cut --go 1", 3, games)
    r = run_eval("--env", "textworld", "--games", str(games), "--rules", "handwritten",
                 "--tasks", "find,slice", "--out", str(tmp_path / "out"), "--json")
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout)
    assert [x["task"] for x in res["results"]] == ["find a/an <object>",
                                                   "slice a/an <object>"]
    for row in res["results"]:
        assert row["success"] == row["trials"] > 0 and row["mean_tokens"] == 0
    # TextWorld is not the paper's protocol: its AI2THOR figures are not shown beside
    md = (tmp_path / "out" / "results.md").read_text()
    assert "The paper's figures" not in md
    r = runner().invoke(report, [str(tmp_path / "out")])
    page = Path(r.stdout.strip()).read_text()
    assert "The paper's figures" not in page and "1 TextWorld games: tw-cooking-" in page


def test_eval_on_ai2thor_with_a_fake_controller(tmp_path, monkeypatch):
    """The protocol in AI2THOR (targets from the scene's own objects, no countertop
    option), against the fake controller that returns real ai2thor Events."""
    pytest.importorskip("ai2thor.server")
    from fake_thor import factory

    import cogagent.envs as envs
    from cogagent.sim.thor import ThorEnv

    real = envs.open_env
    monkeypatch.setattr(envs, "open_env", lambda kind="kitchen", **kw: ThorEnv(
        controller_factory=factory()) if kind == "ai2thor" else real(kind, **kw))
    r = run_eval("--env", "ai2thor", "--scene", "FloorPlan1", "--rules", "handwritten",
                 "--trials", "1", "--out", str(tmp_path / "thor"), "--json")
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout)
    assert res["settings"]["env"] == "ai2thor" and len(res["protocol"]["find_absent"]) == 1
    assert {x["task"] for x in res["results"]} == {
        "find a/an <object>", "slice a/an <object>", "clear the countertops"}
    assert all(x["success"] == x["trials"] and x["mean_tokens"] == 0 for x in res["results"])


# --------------------------------------------------------------------------- report
def test_report_of_an_eval_dir(full):
    out, _ = full
    r = runner().invoke(report, [str(out)])
    assert r.exit_code == 0, r.output
    page = Path(r.stdout.strip()).read_text()
    assert Path(r.stdout.strip()) == out / "report.html"
    assert "<th>Success w/o LLM</th>" in page and "<td>15 / 15</td>" in page
    assert page.count('src=\'data:image/png;base64,') == 2
    assert "Rules as decision trees" in page and "find_done" in page
    assert "src='http" not in page and "<script" not in page  # self-contained
    # the run's settings come first: which kitchen, which rules (by name and provenance)
    settings = page[page.index("<h2>Settings</h2>"):page.index("<h2>Results</h2>")]
    assert "kitchen scene test_kitchen" in settings
    assert "handwritten (hand-written)" in settings and "none (rules only)" in settings
    assert "The paper's figures" in page  # the paper's protocol in a kitchen
    # every episode's trace, expandable, and the rules' utilities
    assert page.count("<details><summary>bootstrapped · ") == 33
    assert html.escape("[find a/an egg] find_done: special action: 'done' -> ok") in page
    assert "<h3>Utilities</h3>" in page and "<td>clear_put_away_twin</td>" in page


def test_report_reads_episode_records_as_outcomes_and_skips_other_files(full, tmp_path):
    """The episode list is read through EpisodeOutcome: a record of an older layout (no
    scoring keys, no trace) is listed with its defaults, and a JSON file under episodes/
    that is no record (a list, an object without a spec) is left out instead of
    stopping the report or showing a row of None."""
    out = tmp_path / "out"
    shutil.copytree(full[0], out)
    (out / "episodes" / "notes.json").write_text('{"note": "not an episode"}')
    (out / "episodes" / "list.json").write_text("[1, 2]")
    old = out / "episodes" / "bootstrapped" / "find" / "old.json"
    old.write_text(json.dumps({"agent": "bootstrapped", "family": "find",
                               "task": "find a/an relic", "trial": 9, "seed": 9,
                               "scene": "test_kitchen", "ended_by": "done", "steps": 4,
                               "llm_calls": 1, "prompt_tokens": 30, "completion_tokens": 5,
                               "success": True}))
    r = runner().invoke(report, [str(out)])
    assert r.exit_code == 0, r.output
    page = (out / "report.html").read_text()
    assert "All 34 episodes" in page and "None" not in page
    assert ("<tr><td>bootstrapped</td><td>find a/an relic</td><td>test_kitchen</td>"
            "<td>9</td><td>9</td><td>1/1</td><td>done</td><td>4</td><td>35</td></tr>") in page
    assert "find a/an relic · test_kitchen · 9 · 9 · 1/1 · done · 4</summary><pre>" \
        "(no trace)" in page


@pytest.mark.parametrize("layout", ["rules", "rules/rules"])
def test_report_of_a_bootstrap_dir(tmp_path, layout):
    """The bootstrap layout (DIR/ledger.jsonl, DIR/rules/*.rule), or a rules folder in
    DIR/rules."""
    from cogagent.productions.memory import ruleset_path

    d = tmp_path / "boot"
    d.mkdir()
    for f in ruleset_path("handwritten").glob("*.rule"):
        (d / layout).mkdir(parents=True, exist_ok=True)
        shutil.copy(f, d / layout / f.name)
    entries = [{"task": "explore a/an Fridge_1", "purpose": "action_selection",
                "prompt_tokens": 900, "completion_tokens": 100},
               {"task": "find a/an egg", "purpose": "rule_code", "prompt_tokens": 4000,
                "completion_tokens": 500, "cost": 0.1}]
    (d / "ledger.jsonl").write_text("".join(json.dumps(e) + "\n" for e in entries)
                                    + '{"task": "cut sh')  # a line cut short by a crash
    r = runner().invoke(report, [str(d)])
    assert r.exit_code == 0, r.output
    page = (d / "report.html").read_text()
    assert "Tokens per curriculum task during bootstrapping" in page
    assert "<td>explore a/an &lt;receptacle&gt;</td>" in page and "<td>4500</td>" in page
    assert "data:image/png;base64," in page and "slice_done" in page


def test_report_of_a_folder_with_nothing_to_show(tmp_path):
    r = runner().invoke(report, [str(tmp_path)])
    assert r.exit_code == 1 and "not an evaluation or bootstrap directory" in r.stderr
