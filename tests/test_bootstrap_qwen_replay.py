"""The real bootstrap on the paper's path (the model decides every step and writes every
rule), replayed: Qwen2.5-Coder-1.5B-Instruct on the default curriculum, the rule set
shipped as `bootstrapped` until the look-ahead's replaced it (its folder is now
tests/data/bootstrap/paper_run/, whose README has the command; the recording is
tests/data/bootstrap/qwen2.5-coder-1.5b.jsonl).

Replaying it reproduces that folder exactly, which proves where each of its rules came
from; and it shows, on a real model's replies, a rule learned after a revision that
then serves a new task in the other kitchen without the model, rules discarded after
failing their replay check with the chosen action still taken, and the critic writing
end conditions and keeping the two correct rules. What the 1.5B model chose is often
wrong (see benchmarks/RESULTS.md); these tests assert the learner's handling of it.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from cogagent.backends import replay_backend

from cogagent.learn.bootstrap import Bootstrap, Settings
from cogagent.learn.curriculum import load_curriculum, load_descriptions
from cogagent.learn.decide import PAPERS_WAY
from cogagent.learn.runner import run_task
from cogagent.productions.memory import ProceduralMemory
from cogagent.sim.kitchen import KitchenSim

DATA = Path(__file__).parent / "data" / "bootstrap"
MODEL = "qwen2.5-coder-1.5b"
SHIPPED = DATA / "paper_run"


CURRICULUM = DATA / "curriculum_with_goals.txt"
"""The default curriculum of the recording's day (its descriptions said when a task is
achieved; the default's no longer do)."""


def settings() -> Settings:
    """Exactly that run's command line (its README)."""
    return Settings(scene="train_kitchen", model=MODEL, curriculum=load_curriculum(CURRICULUM),
                    descriptions=load_descriptions(CURRICULUM),
                    seed=0, max_attempts=1, max_steps=4, max_revisions=1,
                    reward="env",  # made before the agent's own done was the default
                    # and before revisits were left out and detours dropped
                    avoid_revisits=False, drop_detours=False,
                    refit_forgotten=False, foresight=False, typed_arguments=False)


@pytest.fixture(scope="module")
def replayed(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("qwen-bootstrap")
    Bootstrap(out, replay_backend(DATA / f"{MODEL}.jsonl", MODEL, PAPERS_WAY), settings()).run()
    return out


def lines(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text(encoding="utf-8").splitlines()]


def test_replaying_the_recording_reproduces_the_shipped_rule_set(replayed):
    def rules(folder: Path) -> dict[str, str]:
        return {p.name: p.source_text() for p in ProceduralMemory.load(folder)}

    assert rules(replayed) == rules(SHIPPED) and rules(SHIPPED)
    for name in ("end_conditions.json", "utilities.json"):
        assert json.loads((replayed / name).read_text()) == json.loads(
            (SHIPPED / name).read_text()), name
    ours = json.loads((replayed / "state.json").read_text())
    shipped = json.loads((SHIPPED / "state.json").read_text())
    assert ours["settings"] == shipped["settings"] and ours["families"] == shipped["families"]
    # `decisions` (steps the model decided) was added to the record after that run, and
    # exploring had no goal checker then (success None); it is judged now
    def same(e: dict) -> dict:
        return {k: v for k, v in e.items() if k not in ("seconds", "decisions")
                and not (k == "success" and e["family"].startswith("explore"))}

    assert [same(e) for e in ours["episodes"]] == [same(e) for e in shipped["episodes"]]
    assert [e["success"] for e in shipped["episodes"] if e["family"].startswith("explore")
            ] == [None]
    # the shipped logs are the run's own: every exchange, in order
    assert [x["reply"] for x in lines(replayed / "logs" / "llm.jsonl")] == \
        [x["reply"] for x in lines(SHIPPED / "logs" / "llm.jsonl")]


def test_a_rule_learned_after_a_revision_serves_a_new_task_without_the_model(replayed):
    learned = [e for e in lines(replayed / "logs" / "events.jsonl")
               if e["event"] == "rule_learned"]
    revised = [e for e in learned if e["errors"]]
    assert revised, "the run learned no rule after a revision"
    e = revised[0]
    assert e["errors"][0].startswith("precondition does not hold")  # the replay check
    mem = ProceduralMemory.load(replayed)
    (p,) = [p for p in mem if p.provenance.get("english") == e["english"]]
    assert p.provenance["revisions"] == len(e["errors"]) and p.provenance["model"] == MODEL
    steps = lines(replayed / "logs" / "steps.jsonl")
    fired = [s for s in steps if s["production"] == p.name]
    assert fired[0]["llm"]  # the step that learned it took its action
    # Another task of the family, in the other kitchen, on the learned rules alone.
    obs = KitchenSim().reset("test_kitchen", 0)
    target = next(r.id for r in obs.receptacles if r.type == "Fridge")
    result = run_task(KitchenSim(), "test_kitchen", f"explore a/an {target}",
                      rules_dir=replayed, seed=0, max_steps=5)
    first = result.trace[0]
    assert (first.production, first.action, first.success, first.llm) == (
        p.name, f"motor action: move to {target}", True, False)
    # then the open rule (learned at step 2, kept by the critic) opens it; no rule says
    # done, so the rules run out there
    second = result.trace[1]
    assert (second.production, second.action, second.success, second.llm) == (
        "explore_a_an_receptacle_2", f"motor action: open {target}", True, False)
    assert (result.ended_by, result.steps, result.usage.calls) == ("no_rule", 2, 0)


def test_discarded_rules_leave_memory_alone_and_their_action_is_taken(replayed):
    events = lines(replayed / "logs" / "events.jsonl")
    discarded = [e for e in events if e["event"] == "rule_discarded"]
    assert discarded
    settings_ = settings()
    checked = ("precondition does not hold", "precondition holds, action", "RuleError",
               "expected exactly one rule")
    for e in discarded:
        # one attempt and max_revisions revisions, each failing the replay check; or a
        # reply that broke the rule grammar on every retry (cut off by max_tokens)
        *failed, last = e["errors"]
        assert all(x.startswith(checked) for x in failed)
        assert (len(e["errors"]) == settings_.max_revisions + 1 and last.startswith(checked)
                ) or last == "the rule reply broke its format"
    assert sum(len(e["errors"]) == 2 for e in discarded) >= 10  # mostly revised, then out
    steps = lines(replayed / "logs" / "steps.jsonl")
    llm_steps = [(s["task"], s["action"]) for s in steps if s["llm"]]
    lost = [e for e in events if e["event"] in ("rule_discarded", "rule_no_reply")]
    for e in lost:  # the model's choice was taken all the same
        assert (e["task"], e["action"]) in llm_steps
    n_learned = sum(e["event"] == "rule_learned" for e in events)
    n_removed = sum(e["event"] == "rule_removed" for e in events)
    assert len(ProceduralMemory.load(replayed)) == n_learned - n_removed


def test_every_call_is_logged_and_the_critic_wrote_end_conditions(replayed):
    ledger = lines(replayed / "ledger.jsonl")
    exchanges = lines(replayed / "logs" / "llm.jsonl")
    assert len(ledger) == len(exchanges) > 0
    assert {x["purpose"] for x in ledger} >= {"action_selection", "rule_description",
                                              "rule_code", "revision", "critic"}
    ends = json.loads((replayed / "end_conditions.json").read_text())
    assert ends and all(f in load_curriculum() and text for f, text in ends.items())
    assert not any(re.search(r"_[0-9a-f]{8}\b", text) for text in ends.values()), ends
    # The critic, asked for a reason with each removal, kept both explore rules (in the
    # run before, asked for a bare verdict, it removed the correct open rule); the find
    # family learned no rule, so it had nothing to judge there.
    events = lines(replayed / "logs" / "events.jsonl")
    assert not [e for e in events if e["event"] in ("rule_removed", "rule_modified")]
    learned = {e["family"] for e in events if e["event"] == "rule_learned"}
    assert set(ends) == learned == {"explore a/an <receptacle>"}
    assert [x["purpose"] for x in ledger].count("critic") == len(learned)
    state = json.loads((replayed / "state.json").read_text())
    assert sorted(state["families"]) == sorted(load_curriculum())
    assert all(f["critic_done"] for f in state["families"].values())
