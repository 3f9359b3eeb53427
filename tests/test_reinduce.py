"""benchmarks/reinduce.py: a bootstrap's rules induced again from its recorded decisions,
with no model, are the run's own when the inducer has not changed."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from cogagent import api

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import reinduce  # noqa: E402


def rules(folder: Path) -> dict[str, str]:
    return {f.name: f.read_text() for f in (folder / "rules").glob("*.rule")}


def test_the_same_decisions_and_inducer_give_the_runs_own_rules(tmp_path):
    """A no-model bootstrap (first listed option) learns and forgets (its episodes run
    out of steps); re-induced from its decisions.jsonl, the rules are the run's, byte for
    byte, the forgotten ones forgotten again: episodes are told apart by their steps,
    subtasks included."""
    run = tmp_path / "run"
    api.bootstrap(run, model="baseline-first", budget="quick")
    events = [json.loads(x)["event"] for x in (run / "logs" / "events.jsonl").open()]
    assert "rule_learned" in events and "rule_removed" in events
    got = reinduce.reinduce(run, tmp_path / "again")
    assert got["decisions"] > 0 and got.get("removed", 0) > 0
    assert rules(tmp_path / "again") == rules(run)


def test_a_folder_that_is_no_bootstrap_is_a_one_line_error(tmp_path):
    (tmp_path / "run").mkdir()
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "reinduce.py"),
                        str(tmp_path / "run"), str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and r.stderr.startswith("reinduce: ")
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    # an OUT already there is refused, not emptied
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "mine.txt").write_text("keep")
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "reinduce.py"),
                        str(tmp_path / "run"), str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and "exists" in r.stderr
    assert (tmp_path / "out" / "mine.txt").read_text() == "keep"
