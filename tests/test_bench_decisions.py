"""The decision benchmark end to end, from a recording of a real SmolLM2 run
(tests/data/decisions/): the replayed run prints the table the real run printed."""

import json
import subprocess
import sys
from pathlib import Path

from cogagent.productions.base import DONE, QUIT

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "decisions"


def test_the_benchmark_replays_a_recording_to_the_same_table(tmp_path):
    expected = json.loads((DATA / "smollm2_quick.json").read_text(encoding="utf-8"))
    ways = ",".join(s["way"] for s in expected["summaries"])
    out = tmp_path / "out.json"
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_decisions.py"),
                        "--quick", "--models", "smollm2-135m", "--ways", ways,
                        "--replay", str(DATA / "smollm2_quick.jsonl"), "--json", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    got = json.loads(out.read_text(encoding="utf-8"))
    assert got["summaries"] == expected["summaries"]
    for g, e in zip(got["results"], expected["results"], strict=True):
        assert [r["option"] for r in g["rows"]] == [r["option"] for r in e["rows"]]
    assert "| smollm2-135m | " in p.stdout and "accuracy" in p.stdout
    assert all(s["illegal"] == 0 for s in got["summaries"])


def test_goal_rules_end_the_tasks_and_the_way_is_asked_only_the_steps(tmp_path):
    """`--ending rank`: the goal rules made from the model's ranked goal conditions say
    done or quit where they hold, at no model call, and the way is asked the others
    without done and quit among its options (the learner with goal rules); replayed
    from a real run to the same table."""
    expected = json.loads((DATA / "smollm2_quick_ending.json").read_text(encoding="utf-8"))
    out = tmp_path / "out.json"
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_decisions.py"),
                        "--quick", "--models", "smollm2-135m", "--ways", "option:compact",
                        "--ending", "rank", "--replay",
                        str(DATA / "smollm2_quick_ending.jsonl"), "--json", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    got = json.loads(out.read_text(encoding="utf-8"))
    assert got["summaries"] == expected["summaries"]
    rows = got["results"][0]["rows"]
    assert [r["option"] for r in rows] == [r["option"] for r in expected["results"][0]["rows"]]
    ended = [r for r in rows if r["option"] in (DONE, QUIT)]
    asked = [r for r in rows if r["option"] not in (DONE, QUIT)]
    assert ended and asked and all(r["calls"] == 0 and r["seconds"] == 0 for r in ended)
    assert all(r["calls"] >= 1 for r in asked)
    assert got["summaries"][0]["way"] == "option:compact, ends: rank goals"
