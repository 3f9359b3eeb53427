"""benchmarks/bench_goals.py replays a real model's recorded goal scores to the same
judgement of the ending rules on the labelled decision set."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "goals"


def test_the_goal_benchmark_replays_a_recording_to_the_same_summary(tmp_path):
    expected = json.loads((DATA / "rank_summary.json").read_text(encoding="utf-8"))
    out = tmp_path / "out.json"
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_goals.py"),
                        "--models", ",".join(s["model"] for s in expected), "--ways", "rank",
                        "--replay", str(DATA / "rank.jsonl"), "--json", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    got = json.loads(out.read_text(encoding="utf-8"))
    for g in got:
        g.pop("rows")
        for fam in g["families"].values():
            fam.pop("seconds")
    assert got == expected
    assert "| qwen2.5-coder-1.5b | rank | 350 |" in p.stdout
