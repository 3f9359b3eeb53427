"""`cogagent run --model` at test time: where the rules run out the bootstrapped agent
asks the model for one immediate action and learns nothing. Replays a real SmolLM2 run
(tests/data/run/README.md) through a replay model config, as a user would pass one."""

from __future__ import annotations

import json
from pathlib import Path

from click.testing import CliRunner
from learner_scenarios import handwritten_without

from cogagent.cli import main
from cogagent.cli_engine import EXIT_NOT_SUCCEEDED

DATA = Path(__file__).parent / "data" / "run"


def test_run_asks_the_model_where_no_rule_applies_and_learns_nothing(tmp_path):
    rules = tmp_path / "rules-dir"
    rules.mkdir()
    handwritten_without(rules, "explore_done")
    before = sorted(p.name for p in (rules / "rules").iterdir())
    utilities = (rules / "utilities.json").read_text()
    cfg = tmp_path / "replay.toml"
    cfg.write_text(f'id = "replay-smollm2"\nbackend = "replay"\n[options]\n'
                   f'path = "{DATA / "smollm2.jsonl"}"\nmodel = "smollm2-135m"\n')
    args = ["run", "explore a/an Fridge_d90c928b", "--scene", "train_kitchen", "--seed", "1",
            "--rules", str(rules), "--model", str(cfg), "--max-steps", "6"]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == EXIT_NOT_SUCCEEDED, r.output  # no goal reached
    lines = r.output.strip().splitlines()
    # The rules act first; the model fills in only where none applies.
    assert "explore_move: motor action: move to Fridge_d90c928b -> ok" in lines[0]
    assert "explore_open: motor action: open Fridge_d90c928b -> ok" in lines[1]
    assert " LLM: " in lines[2]
    assert lines[-1].startswith("ended by max_steps after 6 steps") and "2 LLM calls" in lines[-1]
    summary = json.loads(CliRunner().invoke(main, [*args, "--json"]).stdout)
    assert summary["llm_calls"] == 2 and summary["prompt_tokens"] > 0
    # Nothing learned: the rules folder is exactly as it was.
    assert sorted(p.name for p in (rules / "rules").iterdir()) == before
    assert (rules / "utilities.json").read_text() == utilities
    assert not (rules / "world_knowledge.json").exists()


def test_run_without_a_model_ends_with_no_rule_where_rules_run_out(tmp_path):
    rules = tmp_path / "rules-dir"
    rules.mkdir()
    handwritten_without(rules, "explore_done")
    r = CliRunner().invoke(main, ["run", "explore a/an Fridge_d90c928b", "--scene",
                                  "train_kitchen", "--seed", "1", "--rules", str(rules),
                                  "--json"])
    assert r.exit_code == EXIT_NOT_SUCCEEDED, r.output  # no goal reached
    s = json.loads(r.stdout)
    assert s["ended_by"] == "no_rule" and s["steps"] == 2 and s["llm_calls"] == 0
