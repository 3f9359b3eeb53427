"""Practice (issue 17, item 5): the hand-written rules learn their utilities over the
curriculum with no model; the rules are copied unchanged, and clearing takes fewer steps
in the testing kitchen afterwards."""

import json

from click.testing import CliRunner

from cogagent.cli import main
from cogagent.evaluation.api import EvalRequest, evaluate
from cogagent.learn.practice import practice
from cogagent.productions.memory import ProceduralMemory, ruleset_path


def clear_steps(rules, out):
    res = evaluate(EvalRequest(out=out, rules=str(rules), tasks=["clear"]),
                   progress=lambda *a: None, log=lambda m: None)
    (row,) = res["results"]
    assert row["success"] == row["trials"] == 15
    return row["mean_steps"]


def test_practice_learns_utilities_only_and_shortens_clearing(tmp_path):
    eps = practice("handwritten", tmp_path / "p", attempts=4)
    assert len(eps) == 4 * 5 and all(e.ended_by == "done" for e in eps)
    before = ProceduralMemory.load(ruleset_path("handwritten"))
    after = ProceduralMemory.load(tmp_path / "p")
    assert {p.name: p.source_text() for p in before} == \
        {p.name: p.source_text() for p in after}
    assert all(p.utility == 1.0 and p.count == 0 for p in before)
    rewarded = [p for p in after if p.count > 0]
    assert len(rewarded) >= 10 and any(p.utility < 1.0 for p in rewarded)
    stored = json.loads((tmp_path / "p" / "utilities.json").read_text())
    assert stored["clear_put_away"]["count"] == after.productions["clear_put_away"].count
    from cogagent.evaluation.report import ruleset_label

    assert ruleset_label(tmp_path / "p") == "p (hand-written, utilities learned)"
    assert clear_steps(tmp_path / "p", tmp_path / "e2") < \
        clear_steps(ruleset_path("handwritten"), tmp_path / "e1")


def test_practice_command(tmp_path):
    r = CliRunner().invoke(main, ["practice", "--rules", "handwritten", "--out",
                                  str(tmp_path / "p"), "--attempts", "1", "--json"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.output)
    assert summary["episodes"] == 5 and summary["ended_by"] == {"done": 5}
    assert (tmp_path / "p" / "utilities.json").exists()
