"""The learner against the replay backend, serving completions recorded from a real
run of Qwen2.5-Coder-1.5B-Instruct (tests/learner_scenarios.py records them). Each test
replays the exact requests recorded; a change to a prompt or a constraint is a replay
miss (re-record with `python tests/learner_scenarios.py`).

Learning a rule, revising it, discarding it and reusing it are proved on the recording of
the real bootstrap that made the shipped rule set (tests/test_bootstrap_qwen_replay.py)."""

from __future__ import annotations

import json

import learner_scenarios as sc
import pytest
from cogagent.backends import replay_backend

from cogagent.knowledge.world import WorldKnowledge, normalize_statement
from cogagent.learn.decide import PAPERS_WAY
from cogagent.productions.memory import ProceduralMemory

MODEL = "qwen2.5-coder-1.5b"


def replay(name: str):
    return replay_backend(sc.DATA / f"{name}.jsonl", MODEL, PAPERS_WAY)


def events(tmp_path) -> list[dict]:
    f = tmp_path / "logs" / "events.jsonl"
    return [json.loads(x) for x in f.read_text().splitlines()] if f.exists() else []


def test_a_replay_miss_is_loud(tmp_path):
    """Another memory makes other requests: the replay backend refuses to guess."""
    from cogagent.backends.replay import ReplayMiss

    with pytest.raises(ReplayMiss, match="no recorded completion"):
        sc.cycle_broken(replay("oracle_remembered"), tmp_path)


def test_an_oracle_query_is_answered_once_and_remembered(tmp_path):
    out = sc.oracle_remembered(replay("oracle_remembered"), tmp_path)
    assert out["first"] is True and out["second"] is True
    # The second wording normalises to the same statement: no second call.
    assert out["calls_after_first"] == out["calls"] == 1
    stored = json.loads((tmp_path / "world_knowledge.json").read_text())
    assert stored == {normalize_statement("Egg is commonly stored in Fridge"): True}
    # A later run reads it back with no oracle at all.
    assert WorldKnowledge.load(tmp_path / "world_knowledge.json").ask(
        "Egg is commonly stored in the Fridge.") is True
    (x,) = out["world"].asked
    assert x == normalize_statement("Egg is commonly stored in Fridge")


def test_a_cycle_is_broken_by_blacklisting_the_looping_option(tmp_path):
    out = sc.cycle_broken(replay("cycle_broken"), tmp_path)
    res = out["result"]
    loop = "motor action: move to CounterTop_1715b6aa"
    # The two looping rules ran until the state repeated; then the model was asked,
    # because of the cycle, with the looping option blacklisted.
    assert out["requests"] == [("cycle", [loop])]
    assert [r.production for r in res.trace[:4]] == ["loop_go_b", "loop_go_a"] * 2
    asked = res.trace[4]
    assert asked.llm and asked.production is None and asked.action != loop
    # Once away from the loop, the same rules apply again: only the state that closed the
    # circle was blacklisted (the recorded episode then runs out of steps).
    assert res.usage.calls == 1 and res.steps == 6 and res.ended_by == "max_steps"
    assert res.trace[5].production == "loop_go_b" and not res.trace[5].llm
    # The recorded request's constraint did not even allow the blacklisted option.
    rec = [json.loads(x) for x in (sc.DATA / "cycle_broken.jsonl").read_text().splitlines()]
    assert loop not in rec[0]["request"]["constraint"]["options"]
    assert loop in rec[0]["request"]["messages"][-1]["content"].split(
        "[Blacklisted Options]")[1]


def test_the_critic_writes_an_end_condition_and_removes_rules(tmp_path):
    """The recorded 1.5B critic removes the wrong rule planted among the hand-written
    find rules, and (harshly) three good ones too; what it says is applied and logged."""
    out = sc.critic_verdicts(replay("critic_verdicts"), tmp_path)
    crit, mem = out["critique"], out["memory"]
    assert crit.end_condition.startswith('When a task like "find a/an <object>" is finished')
    removed = sorted(n for n, (k, _) in crit.verdicts.items() if k == "remove")
    assert "find_quit_at_fridge" in removed
    kept = sorted(n for n, (k, _) in crit.verdicts.items() if k == "keep")
    assert set(removed) | set(kept) == {"find_done", "find_explore_nearest",
                                        "find_move_to_known", "find_quit",
                                        "find_quit_at_fridge"}
    for name in removed:
        assert name not in mem.productions
        assert not (tmp_path / "rules" / f"{name}.rule").exists()
    for name in kept:
        assert name in ProceduralMemory.load(tmp_path).productions
    # Rules of other families are not the critic's business here.
    assert "slice_done" in mem.productions
    logged = [e for e in events(tmp_path) if e["event"] == "rule_removed"]
    assert sorted(e["rule"] for e in logged) == removed
    # each removal says why (the grammar makes it); the wrong rule's reason is right
    assert all(e["reason"] == crit.verdicts[e["rule"]][1] != "" for e in logged)
    assert "should not quit" in crit.verdicts["find_quit_at_fridge"][1]
