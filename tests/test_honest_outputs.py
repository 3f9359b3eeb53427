"""Outputs a script or a newcomer can trust (issue 19, item 4): `run`'s exit code says
whether the episode succeeded, `rules show` prints what a rule does beside what its
English says, the eval table has a header, the report names families as the curriculum
does, a finished evaluation is not rewritten with other settings, `--help` cuts nothing."""

import json

from click.testing import CliRunner

from cogagent.cli import main
from cogagent.cli_engine import EXIT_NOT_SUCCEEDED
from cogagent.evaluation.report import bootstrap_tokens


def invoke(*args: str):
    return CliRunner().invoke(main, list(args))


def test_run_exit_code_says_whether_the_episode_succeeded():
    assert invoke("run", "slice a/an apple", "--rules", "handwritten").exit_code == 0
    r = invoke("run", "find a/an egg", "--scene", "train_kitchen", "--max-steps", "3")
    assert EXIT_NOT_SUCCEEDED not in (0, 1, 2)
    assert r.exit_code == EXIT_NOT_SUCCEEDED, r.output
    assert "goal not reached" in r.output.splitlines()[-1]
    # --json too: the summary is printed, and the code still says it failed
    r = invoke("run", "find a/an egg", "--scene", "train_kitchen", "--max-steps", "3",
               "--json")
    assert r.exit_code == EXIT_NOT_SUCCEEDED and json.loads(r.stdout)["success"] is False
    # exploring is judged in the kitchen: done in front of the open fridge
    r = invoke("run", "explore a/an Fridge_d90c928b", "--scene", "train_kitchen", "--json")
    assert r.exit_code == 0 and json.loads(r.stdout)["success"] is True
    r = invoke("run", "explore a/an Fridge_d90c928b", "--scene", "train_kitchen",
               "--max-steps", "1")
    assert r.exit_code == EXIT_NOT_SUCCEEDED


LYING_RULE = """RULE clear_countertops
FAMILY "clear the countertops"
DESCRIPTION "IF the robot holds the <object> AND a faucet in view is off THEN toggle on the faucet"
IF gripper_empty()
THEN special action: 'done'
"""


def test_rules_show_prints_the_compiled_rule_beside_its_english(tmp_path):
    (tmp_path / "rules").mkdir()
    (tmp_path / "rules" / "clear.rule").write_text(LYING_RULE)
    r = invoke("rules", "show", str(tmp_path))
    assert r.exit_code == 0, r.output
    lines = [x.strip() for x in r.output.splitlines() if x.strip()]
    i = lines.index("clear_countertops  U=1.000  N=0")
    assert lines[i + 1].endswith("THEN toggle on the faucet")
    assert lines[i + 2:i + 4] == ["IF gripper_empty()", "THEN special action: 'done'"]
    rule = json.loads(invoke("rules", "show", str(tmp_path), "--json").stdout)[0]
    assert rule["conditions"] == ["gripper_empty()"]
    assert rule["action"] == "special action: 'done'"


def test_eval_table_has_a_header_and_a_finished_eval_is_not_rewritten(tmp_path):
    out = tmp_path / "ev"
    r = CliRunner().invoke(main, ["eval", "--rules", "handwritten", "--tasks", "find",
                                  "--trials", "1", "--out", str(out)])
    assert r.exit_code == 0, r.output
    table = [x for x in r.stdout.splitlines() if x.strip()]
    assert table[0].split("  ")[0] == "Task" and "Agent" in table[0] and "Tokens" in table[0]
    assert table[1].startswith("find a/an <object>")
    # the header's columns line up with the row's
    assert table[1].index("bootstrapped") == table[0].index("Agent")
    before = (out / "results.json").read_text()
    r = CliRunner().invoke(main, ["eval", "--rules", "handwritten", "--tasks", "find,slice",
                                  "--trials", "1", "--out", str(out)])
    assert r.exit_code == 1 and "other settings (tasks)" in r.output
    assert (out / "results.json").read_text() == before
    # the same settings again resume (nothing to run) and succeed
    r = CliRunner().invoke(main, ["eval", "--rules", "handwritten", "--tasks", "find",
                                  "--trials", "1", "--out", str(out)])
    assert r.exit_code == 0, r.output


def test_report_names_families_as_the_curriculum_does():
    rows = bootstrap_tokens([{"task": "clear the countertops", "prompt_tokens": 3},
                             {"task": "find a/an egg", "completion_tokens": 2}])
    assert [t["task"] for t in rows] == ["clear the countertops", "find a/an <object>"]


def test_main_help_cuts_no_description():
    text = " ".join(invoke("--help").output.split("Commands:")[1].split())
    assert "..." not in text
    assert 'run Run one episode of TASK, like "slice a/an apple", with a rule set or the ' \
           "baseline." in text
    assert "over a curriculum." in text


README_FILES = ["rules", "utilities.json", "world_knowledge.json", "end_conditions.json",
                "ledger.jsonl", "logs/llm.jsonl", "logs/events.jsonl", "logs/steps.jsonl",
                "state.json"]


def test_a_bootstrap_writes_every_file_the_readme_lists(tmp_path):
    """A teacher asks no fact and makes no model call: the files are there all the same."""
    from pathlib import Path

    readme = (Path(__file__).parents[1] / "README.md").read_text()
    assert all(f"`{f}`" in readme or f"`{f}/`" in readme for f in README_FILES)
    curriculum = Path(__file__).parent / "data" / "bootstrap" / "curriculum.txt"
    r = invoke("bootstrap", "--teacher", "handwritten", "--max-attempts", "1",
               "--max-steps", "30", "--curriculum", str(curriculum), "--out",
               str(tmp_path / "b"))
    assert r.exit_code == 0, r.output
    missing = [f for f in README_FILES if not (tmp_path / "b" / f).exists()]
    assert missing == []
    assert json.loads((tmp_path / "b" / "world_knowledge.json").read_text()) == {}


def test_the_report_counts_the_critics_calls_apart_as_the_terminal_does(tmp_path):
    from cogagent.evaluation.report import render_report

    entries = [{"task": "explore a/an Cabinet_1", "purpose": "action_selection",
                "prompt_tokens": 10, "completion_tokens": 2}] * 3 + [
        {"task": "explore a/an <receptacle>", "purpose": "critic", "prompt_tokens": 5,
         "completion_tokens": 1}]
    (tmp_path / "ledger.jsonl").write_text("".join(json.dumps(e) + "\n" for e in entries))
    rows = bootstrap_tokens(entries)
    assert len(rows) == 1 and rows[0]["calls"] == 4 and rows[0]["critic_calls"] == 1
    assert "<td>explore a/an &lt;receptacle&gt;</td><td>3 (+1 critic)</td>" in \
        render_report(tmp_path)
