"""Hostile ground around the output folders (issue 33): no code from the working folder
runs in eval's workers, no write through a link out of --out, no folder of one command
taken over by another, no rules file read through a link out of its folder, no silent
success, and no log line written twice by a kill and a resume."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
from test_hardening import TEACHER_ARGS, assert_one_line_error, invoke, teacher_run

EVAL_ARGS = ["--rules", "handwritten", "--tasks", "find", "--trials", "1"]


def snapshot(folder: Path) -> dict[str, str]:
    """Every file under `folder` by content, to show that nothing there changed."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


# ------------------------------------------------ no code from the working folder
def test_eval_workers_import_nothing_from_the_working_folder(tmp_path):
    """A `multiprocessing.py` in the working folder ran in every spawned worker (the
    workers start with `python -c`, which puts the working folder first on sys.path)."""
    work = tmp_path / "work"
    work.mkdir()
    ran = tmp_path / "RAN"
    (work / "multiprocessing.py").write_text(f"open({str(ran)!r}, 'a').write('ran\\n')\n")
    launcher = tmp_path / "bin" / "cogagent_cli.py"  # as the installed script: its own
    launcher.parent.mkdir()                          # folder first on sys.path, not cwd
    launcher.write_text("from cogagent.cli import main\nif __name__ == '__main__':\n"
                        "    main()\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONSAFEPATH"}  # conftest's
    r = subprocess.run([sys.executable, str(launcher), "eval", *EVAL_ARGS, "--out", "E",
                        "--workers", "2"], cwd=work, env=env, capture_output=True,
                       text=True, timeout=240)
    assert not ran.exists(), r.stderr
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert (work / "E" / "results.json").is_file()


# ------------------------------------------------- no link out of an output folder
@pytest.fixture
def bootstrap_folder(tmp_path) -> Path:
    out = tmp_path / "b"
    teacher_run(out)
    return out


def _link_out(folder: Path, name: str, outside: Path) -> None:
    """Replace `folder/name` by a link to a copy of it in `outside`."""
    p = folder / name
    target = outside / name.replace("/", "_")
    p.rename(target)
    p.symlink_to(target, target_is_directory=target.is_dir())


@pytest.mark.parametrize("name", ["rules", "decisions.jsonl", "logs/events.jsonl",
                                  "state.json"])
def test_a_bootstrap_folder_holding_a_link_is_refused(bootstrap_folder, tmp_path, name):
    outside = tmp_path / "other"
    outside.mkdir()
    _link_out(bootstrap_folder, name, outside)
    before = snapshot(outside)
    last = assert_one_line_error(["bootstrap", "--out", str(bootstrap_folder),
                                  *TEACHER_ARGS])
    assert "symbolic link" in last and name.split("/")[0] in last
    assert snapshot(outside) == before


def test_an_eval_folder_whose_episodes_is_a_link_is_refused(tmp_path):
    out, outside = tmp_path / "e", tmp_path / "other"
    code, text = invoke(["eval", *EVAL_ARGS, "--out", str(out)])
    assert code == 0, text
    outside.mkdir()
    _link_out(out, "episodes", outside)
    before = snapshot(outside)
    last = assert_one_line_error(["eval", *EVAL_ARGS, "--out", str(out)])
    assert "episodes: a symbolic link" in last
    assert snapshot(outside) == before


def test_a_hard_linked_file_in_an_output_folder_is_refused(tmp_path):
    out = tmp_path / "e"
    code, text = invoke(["eval", *EVAL_ARGS, "--out", str(out)])
    assert code == 0, text
    precious = tmp_path / "precious.md"
    precious.write_text("mine\n")
    (out / "results.md").unlink()
    os.link(precious, out / "results.md")
    last = assert_one_line_error(["eval", *EVAL_ARGS, "--out", str(out)])
    assert "hard links" in last and precious.read_text() == "mine\n"


def test_practice_into_a_folder_whose_rules_is_a_link_is_refused(tmp_path):
    out, outside = tmp_path / "p", tmp_path / "other"
    (outside / "rules").mkdir(parents=True)
    (outside / "rules" / "mine.rule").write_text("not to be deleted")
    out.mkdir()
    (out / "rules").symlink_to(outside / "rules", target_is_directory=True)
    last = assert_one_line_error(["practice", "--out", str(out), "--attempts", "1"])
    assert "symbolic link" in last
    assert [p.name for p in (outside / "rules").iterdir()] == ["mine.rule"]


# ------------------------------------------ a folder is its command's alone
def test_another_command_refuses_a_bootstrap_folder(bootstrap_folder):
    assert (bootstrap_folder / "made_by.txt").read_text() == "bootstrap\n"
    before = snapshot(bootstrap_folder)
    last = assert_one_line_error(["practice", "--out", str(bootstrap_folder),
                                  "--attempts", "1"])
    assert "a folder `cogagent bootstrap` made" in last
    last = assert_one_line_error(["eval", *EVAL_ARGS, "--out", str(bootstrap_folder)])
    assert "a folder `cogagent bootstrap` made" in last
    assert snapshot(bootstrap_folder) == before  # its learned rules are still there


def test_no_command_writes_into_someones_rules_folder(tmp_path):
    """A hand-written rules folder given as --out (no marker, no checkpoint) is refused by
    practice (it would replace its rules) and eval; a bootstrap may be seeded with rules
    (it learns on them, tests/test_bootstrap_units.py)."""
    import shutil

    from cogagent.productions.memory import ruleset_path

    mine = tmp_path / "mine"
    shutil.copytree(ruleset_path("handwritten"), mine)
    before = snapshot(mine)
    for args in (["practice", "--attempts", "1"], ["eval", *EVAL_ARGS]):
        last = assert_one_line_error([*args, "--out", str(mine)])
        assert "a rules folder no cogagent command marked as its own" in last, args
    assert snapshot(mine) == before


def test_bootstrap_refuses_an_eval_folder_and_eval_resumes_it(tmp_path):
    out = tmp_path / "e"
    code, text = invoke(["eval", *EVAL_ARGS, "--out", str(out)])
    assert code == 0, text
    before = snapshot(out)
    last = assert_one_line_error(["bootstrap", "--out", str(out), *TEACHER_ARGS])
    assert "a folder `cogagent eval` made" in last
    assert snapshot(out) == before and not (out / "rules").exists()
    code, text = invoke(["eval", *EVAL_ARGS, "--out", str(out)])
    assert code == 0 and "(already done)" in text, text


def test_a_folder_made_before_markers_is_known_by_its_files(bootstrap_folder, tmp_path):
    (bootstrap_folder / "made_by.txt").unlink()
    last = assert_one_line_error(["practice", "--out", str(bootstrap_folder),
                                  "--attempts", "1"])
    assert "a folder `cogagent bootstrap` made" in last
    state = (bootstrap_folder / "state.json").read_text()
    teacher_run(bootstrap_folder)  # the same command resumes it (finished: nothing to do)
    assert (bootstrap_folder / "state.json").read_text() == state
    assert (bootstrap_folder / "made_by.txt").read_text() == "bootstrap\n"


# -------------------------------------------- no rules file read from outside
@pytest.mark.parametrize("name", ["rules/p.rule", "utilities.json", "end_conditions.json"])
def test_a_rules_file_linked_out_of_its_folder_is_refused_unquoted(tmp_path, name):
    secret = tmp_path / "secret"
    secret.write_text("root:x:0:0:root:/root:/bin/bash\n")
    d = tmp_path / "r"
    (d / "rules").mkdir(parents=True)
    (d / "rules" / "done.rule").write_text(
        'RULE d\nFAMILY "find a/an <object>"\nTHEN special action: \'done\'\n')
    (d / name).symlink_to(secret)
    for args in (["rules", "show", str(d)], ["run", "find a/an egg", "--rules", str(d)]):
        last = assert_one_line_error(args)
        assert "symbolic link out of the rules folder" in last and "root:x" not in last


# ----------------------------------------------------------- no silent success
def test_eval_exits_non_zero_when_episodes_errored(tmp_path, monkeypatch):
    import cogagent.learn.runner as runner

    def broken(*args, **kwargs):
        raise RuntimeError("the episode broke")

    monkeypatch.setattr(runner, "run_task", broken)
    code, text = invoke(["eval", *EVAL_ARGS, "--out", str(tmp_path / "e")])
    assert code == 1
    assert text.strip().splitlines()[-1].startswith("Error: 5 of 5 episodes ended in an error")
    assert (tmp_path / "e" / "results.json").is_file()  # written all the same


@pytest.mark.parametrize("option,value", [("--tasks", ""), ("--tasks", ",,,"),
                                          ("--agents", ""), ("--agents", " , "),
                                          ("--rules", "")])
def test_an_empty_list_is_an_error_not_the_default(tmp_path, option, value):
    args = ["eval", "--rules", "handwritten", "--trials", "1", "--out", str(tmp_path / "e")]
    last = assert_one_line_error([*args, option, value])
    assert ("names no" in last or "empty" in last), last
    assert not (tmp_path / "e").exists()


def test_an_empty_teacher_is_an_error_not_the_model(tmp_path):
    """`--teacher ''` ran the bootstrap with the model deciding (baseline-first here: no
    model is loaded whatever happens)."""
    from test_hardening import CURRICULUM

    last = assert_one_line_error(["bootstrap", "--model", "baseline-first", "--teacher", "",
                                  "--max-attempts", "1", "--max-steps", "2", "--curriculum",
                                  str(CURRICULUM), "--out", str(tmp_path / "b")])
    assert "--teacher: an empty rules folder name" in last
    assert not (tmp_path / "b").exists()


# ------------------------------------------------ logs after a kill and a resume
@pytest.mark.parametrize("step", [3, 14])
def test_a_killed_and_resumed_bootstrap_writes_each_log_line_once(tmp_path, step):
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    teacher_run(whole)
    teacher_run(killed, stop_after_step=step)
    teacher_run(killed)
    events = (killed / "logs" / "events.jsonl").read_text().splitlines()
    assert max(Counter(json.dumps(json.loads(e), sort_keys=True) for e in events
                       if json.loads(e).get("event") == "rule_learned").values()) == 1
    for f in ("logs/events.jsonl", "logs/steps.jsonl", "decisions.jsonl", "ledger.jsonl",
              "logs/llm.jsonl"):
        assert (killed / f).read_text() == (whole / f).read_text(), f


def test_a_rerun_eval_episode_is_recorded_once(tmp_path):
    """--record appended every worker's calls to one file: an episode killed before its
    record was written, and run again, was recorded twice."""
    out = tmp_path / "e"
    args = ["eval", "--model", "baseline-first", "--agents", "action-only", "--tasks", "find",
            "--trials", "1", "--max-steps", "5", "--record", "--out", str(out)]
    code, text = invoke(args)
    assert code == 0, text

    def recorded() -> list[str]:
        return sorted(line for f in (out / "recordings").glob("*.jsonl")
                      for line in f.read_text().splitlines())

    before = recorded()
    assert before
    next((out / "episodes").rglob("*egg*.json")).unlink()  # killed before its record
    code, text = invoke(args)
    assert code == 0 and text.count("(already done)") == 4, text
    assert recorded() == before
