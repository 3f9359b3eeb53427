"""The real bootstrap that made the shipped `lookahead` rule set, replayed: Qwen2.5-Coder-
1.5B-Instruct ranks each family's goal condition (30 scoring calls), the look-ahead
teacher finds the steps in the training kitchen, induction writes the rules, and the
kitchen's goal checker is the reward (`--teacher lookahead --reward env`;
examples/rules/lookahead/README.md has the command, the recording is
tests/data/bootstrap/qwen2.5-coder-1.5b-lookahead.jsonl).

Replaying it through the command line, with a config that serves the recording, reproduces
the shipped folder: where every shipped rule came from. The shipped rules then solve the
testing kitchen's protocol with no model; they are not the default rule set (a teacher
that sees the kitchen's hidden state taught them).
"""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest
from click.testing import CliRunner

from cogagent.cli import main
from cogagent.evaluation.api import EvalRequest, evaluate
from cogagent.productions.memory import DEFAULT_RULESET, ProceduralMemory, ruleset_path

DATA = Path(__file__).parent / "data" / "bootstrap"
MODEL = "qwen2.5-coder-1.5b"
RECORDING = DATA / f"{MODEL}-lookahead.jsonl"
SHIPPED = ruleset_path("lookahead")


@pytest.fixture(scope="module")
def replayed(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("qwen-lookahead")
    cfg = tmp / "qwen-replay.toml"
    cfg.write_text(f'id = "{MODEL}"\nbackend = "replay"\n[options]\npath = "{RECORDING}"\n'
                   f'model = "{MODEL}"\n[learn]\ncritic = false\n', encoding="utf-8")
    out = tmp / "out"
    r = CliRunner().invoke(main, ["bootstrap", "--scene", "train_kitchen", "--model",
                                  str(cfg), "--out", str(out), "--seed", "0",
                                  "--curriculum", str(DATA / "curriculum_with_goals.txt"),
                                  "--teacher", "lookahead", "--reward", "env",
                                  "--goal-rules", "rank"])
    assert r.exit_code == 0, r.output
    return out


def lines(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text(encoding="utf-8").splitlines()]


def ledger_of(folder: Path) -> list[dict]:
    return lines(folder / "ledger.jsonl")


@pytest.mark.slow
def test_replaying_the_recording_reproduces_the_shipped_rule_set(replayed):
    def rules(folder: Path) -> dict[str, str]:
        return {p.name: p.source_text() for p in ProceduralMemory.load(folder)}

    assert rules(replayed) == rules(SHIPPED) and len(rules(SHIPPED)) >= 20
    for name in ("end_conditions.json", "utilities.json", "induced.json"):
        assert json.loads((replayed / name).read_text()) == json.loads(
            (SHIPPED / name).read_text()), name
    ours = json.loads((replayed / "state.json").read_text())
    shipped = json.loads((SHIPPED / "state.json").read_text())
    # the path: the look-ahead, induction, ranked goals; environment reward (no key)
    assert shipped["settings"]["decider"] == "lookahead"
    assert shipped["settings"]["rule_writer"] == "induce"
    assert shipped["settings"]["goal_rules"] == "rank"
    assert ours["settings"] == shipped["settings"] and ours["families"] == shipped["families"]

    def same(e: dict) -> dict:
        return {k: v for k, v in e.items() if k != "seconds"}

    assert [same(e) for e in ours["episodes"]] == [same(e) for e in shipped["episodes"]]
    assert [d["action"] for d in lines(replayed / "decisions.jsonl")] == \
        [d["action"] for d in lines(SHIPPED / "decisions.jsonl")]
    # the model was asked for goals only (no critic: [learn]), every call in the ledger
    ledger = ledger_of(SHIPPED)
    assert ledger and {x["purpose"] for x in ledger} == {"goal"}
    assert len(ledger_of(replayed)) == len(ledger)


def test_the_look_ahead_set_is_not_the_default_and_solves_the_testing_kitchen_with_no_model(
        tmp_path):
    assert DEFAULT_RULESET == "handwritten"
    assert not any(p.provenance.get("source") == "python" for p in ProceduralMemory.load(SHIPPED))
    results = evaluate(EvalRequest(out=tmp_path / "eval", rules="lookahead"),
                       progress=lambda *a: None)["results"]
    got = {r["task"]: (r["success"], r["trials"]) for r in results}
    assert got["find a/an <object>"] == (15, 15), got  # the absent targets included
    assert sum(s for s, _ in got.values()) >= 41, got  # >= 90% of the protocol
    assert all(r["mean_tokens"] == 0 for r in results)


def test_the_quick_starts_first_command_runs_the_shipped_rules_and_succeeds():
    readme = (Path(__file__).parent.parent / "README.md").read_text(encoding="utf-8")
    first = re.search(r"```\n(.*?)\n", readme).group(1)
    assert first.startswith("pip install . && cogagent run "), first
    args = shlex.split(first.split("&& cogagent ", 1)[1])
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output  # 3 where the episode did not succeed
    assert "goal reached" in r.output and "0 LLM calls" in r.output, r.output[-500:]
