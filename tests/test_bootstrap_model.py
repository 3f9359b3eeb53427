"""Short real bootstraps: one task family, one attempt, a step or two.

SmolLM2-135M (the test default, ~1 min) is far too small to write useful rules, so what
is asserted is what it can honestly meet: the run completes, every reply obeyed its
constraint or was caught, every call is in the ledger and the exchange log, and whatever
rules it left behind compile and serve `cogagent run`. The same run on the bootstrap
default, Qwen2.5-Coder-1.5B (marked slow: ~4 minutes on 2 cores; skipped where its GGUF
is not installed, as in CI), asserts what that model meets too: asked to explore a
cabinet from the starting position, it moves to that cabinet."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner
from cogagent.backends import BOOTSTRAP_MODEL, TokenLedger
from cogagent.backends.config import availability, get_config

from cogagent.cli import main
from cogagent.productions.memory import ProceduralMemory

pytestmark = pytest.mark.model
EXPLORE = "explore a/an <receptacle>"


def short_bootstrap(tmp_path, model: str, steps: int) -> tuple[dict, list[dict], list[dict]]:
    """Bootstrap the explore family on the paper's path (`--decider model --rule-writer
    llm --decide sections --critic`: the bootstrap model's config chooses induction, ranked
    goals and a shorter way of asking); check the run's bookkeeping; return
    its episode, its steps and its learning events."""
    ok, why = availability(get_config(model))
    if not ok:
        pytest.skip(why)
    cur = tmp_path / "curriculum.txt"
    cur.write_text(EXPLORE + "\n")
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["bootstrap", "--curriculum", str(cur), "--model", model,
                                  "--out", str(out), "--max-attempts", "1",
                                  "--max-steps", str(steps), "--decider", "model",
                                  "--rule-writer", "llm", "--decide", "sections", "--critic",
                                  "--json"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["episodes"] == 1 and summary["llm_calls"] >= 1
    state = json.loads((out / "state.json").read_text())
    (ep,) = state["episodes"]
    assert ep["family"] == EXPLORE
    assert ep["task"].startswith("explore a/an ") and ep["steps"] <= steps
    ledger = TokenLedger.load(out / "ledger.jsonl")
    exchanges = [json.loads(x) for x in (out / "logs/llm.jsonl").read_text().splitlines()]
    assert len(ledger.entries) == len(exchanges) == summary["llm_calls"]
    assert all(e.prompt_tokens > 0 and e.model == model for e in ledger.entries)
    assert exchanges[0]["purpose"] == "action_selection"
    # A constrained action selection names one legal option, verbatim.
    steps_log = [json.loads(x) for x in (out / "logs/steps.jsonl").read_text().splitlines()]
    assert steps_log and steps_log[0]["llm"] and steps_log[0]["action"].split(":")[0] in (
        "motor action", "special action", "attend to subtask")
    mem = ProceduralMemory.load(out)  # whatever was learned compiles
    assert all(p.provenance.get("model") == model for p in mem)
    r = CliRunner().invoke(main, ["run", ep["task"], "--scene", "train_kitchen", "--rules",
                                  str(out), "--json"])
    events = [json.loads(x) for x in (out / "logs/events.jsonl").read_text().splitlines()]
    if not len(mem):  # every rule was discarded or rejected: the folder is refused, saying so
        assert r.exit_code == 1 and "no rule" in r.output, r.output
        assert events and all(e["event"] != "rule_learned" for e in events)
        return ep, steps_log, events
    assert r.exit_code == (0 if json.loads(r.stdout)["ended_by"] == "done" else 3), r.output
    assert json.loads(r.stdout)["llm_calls"] == 0
    return ep, steps_log, events


def test_short_real_bootstrap_on_smollm2(tmp_path):
    short_bootstrap(tmp_path, "smollm2-135m", 2)


@pytest.mark.slow
def test_short_real_bootstrap_on_the_bootstrap_model(tmp_path):
    ep, steps, events = short_bootstrap(tmp_path, BOOTSTRAP_MODEL, 1)
    target = ep["task"].removeprefix("explore a/an ")
    assert steps[0]["action"] == f"motor action: move to {target}"
    # The model's choice went through rule generation, whatever came of it.
    assert [e["event"] for e in events][:1] in (
        ["rule_learned"], ["rule_discarded"], ["rule_no_reply"], ["rule_duplicate"])
