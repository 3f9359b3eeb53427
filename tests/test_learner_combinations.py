"""Every learner combination the config accepts runs a bootstrap end to end, and every one
it refuses is refused with one line, before anything is written.

The model is the `baseline-first` backend (no weights: the first listed option, no rule
text), so each run takes a second or two; what is asserted is the machinery: the seams
the config chose are the ones that ran (who decided each recorded decision, who wrote
each rule), and the folder resumes as the same run.
"""

from __future__ import annotations

import itertools
import json

import pytest
from cogagent.backends import get_config, load_backend

from cogagent import api
from cogagent.learn.bootstrap import Bootstrap, BootstrapError
from cogagent.learn.config import LearnerConfig
from cogagent.learn.foresight import AGENT

FAMILIES = ["explore a/an <receptacle>", "find a/an <object>"]
LEARN = get_config("baseline-first").learn
AXES = {
    "model": [True, False],
    "teacher": ["", "handwritten"],
    "decider": [None, "", "lookahead"],
    "rule_writer": [None, "llm", "induce"],
    "goal_rules": [None, "", "rank", "state"],
    "critic": [None, True, False],
}


def _config(**kw) -> LearnerConfig:
    kw = {k: v for k, v in kw.items() if k != "model"}
    return LearnerConfig(curriculum=FAMILIES, max_attempts=1, max_steps=4, **kw)


def _combinations():
    accepted, refused, seen = [], [], set()
    for values in itertools.product(*AXES.values()):
        combo = dict(zip(AXES, values, strict=True))
        has_model = combo["model"]
        resolved = _config(**combo).resolved(has_model, LEARN if has_model else {})
        key = (has_model, resolved.teacher, resolved.decider, resolved.rule_writer,
               resolved.goal_rules, resolved.critic)
        if key in seen:
            continue  # the same behaviour spelt with a default
        seen.add(key)
        try:
            resolved.check(has_model)
        except BootstrapError as e:
            refused.append(pytest.param(combo, str(e), id="-".join(map(str, key))))
        else:
            accepted.append(pytest.param(combo, id="-".join(map(str, key))))
    return accepted, refused


ACCEPTED, REFUSED = _combinations()


def test_the_axes_give_both_kinds():
    assert len(ACCEPTED) >= 10 and len(REFUSED) >= 10


@pytest.mark.parametrize("combo", ACCEPTED)
def test_every_accepted_combination_bootstraps_end_to_end(combo, tmp_path):
    backend = load_backend("baseline-first") if combo["model"] else None
    b = Bootstrap(tmp_path, backend, _config(**combo))
    summary = b.run()
    s = b.settings
    assert summary["episodes"] == len(FAMILIES)
    assert set(summary["families"]) == set(FAMILIES)
    who = ("teacher:handwritten" if s.teacher else "lookahead" if s.decider
           else "baseline-first")
    lines = (tmp_path / "decisions.jsonl").read_text().splitlines() \
        if (tmp_path / "decisions.jsonl").exists() else []
    decisions = [d for d in map(json.loads, lines) if "decided_by" in d]  # not failed_key
    # where a move ends the task by what the robot knows, the agent decides (foresight)
    deciders = {who, AGENT} if who == "baseline-first" else {who}
    assert {d["decided_by"] for d in decisions} <= deciders
    if s.teacher:
        assert decisions, "a teacher answers every step its rules cover"
    utilities = json.loads((tmp_path / "utilities.json").read_text())
    # a teacher's steps are induced, and ranked goals give goal rules; the baseline
    # model writes no rule text and no stated goal
    assert utilities or not (s.teacher or s.goal_rules in ("rank", "compare"))
    for name, u in utilities.items():
        source = u["provenance"]["source"]
        assert source in {"induce", "llm", "goal"}, (name, u)
        assert source != "llm" or s.rule_writer == "llm" or name.endswith("_m")
        assert source != "induce" or (s.rule_writer == "induce"
                                      and u["provenance"]["decided_by"] in deciders)
        assert source != "goal" or s.goal_rules
    if s.decider == "lookahead" or s.teacher:
        assert summary["llm_calls"] == 0 or s.goal_rules or s.critic
    again = Bootstrap(tmp_path, backend, _config(**combo)).run()  # resumes as the same run
    assert again["episodes"] == summary["episodes"]


@pytest.mark.parametrize("combo,error", REFUSED)
def test_every_refused_combination_is_one_line_before_anything_is_written(combo, error,
                                                                          tmp_path):
    backend = load_backend("baseline-first") if combo["model"] else None
    with pytest.raises(BootstrapError) as e:
        Bootstrap(tmp_path / "out", backend, _config(**combo))
    assert str(e.value) == error and "\n" not in error
    assert not (tmp_path / "out").exists()


def test_the_api_refuses_before_loading_the_model(tmp_path, monkeypatch):
    def no_load(*_a, **_k):
        raise AssertionError("the model was loaded before the settings were checked")

    monkeypatch.setattr(api, "load_model", no_load)
    with pytest.raises(BootstrapError, match="look-ahead"):
        api.bootstrap(tmp_path, model="baseline-first", decider="lookahead",
                      rule_writer="llm")
    with pytest.raises(BootstrapError, match="critic is a model"):
        api.bootstrap(tmp_path, teacher="handwritten", critic=True)


@pytest.mark.parametrize("reward,asked", [(None, False), ("agent", False), ("env", True)])
def test_the_goal_checker_is_asked_in_training_only_with_environment_reward(
        reward, asked, tmp_path, monkeypatch):
    import cogagent.engine.episode as episode

    calls = []
    real = episode.score_episode
    monkeypatch.setattr(episode, "score_episode",
                        lambda *a, **k: calls.append(a) or real(*a, **k))
    b = Bootstrap(tmp_path, load_backend("baseline-first"),
                  LearnerConfig(curriculum=FAMILIES, max_attempts=2, max_steps=4,
                                reward=reward))
    summary = b.run()
    assert summary["reward"] == (reward or "agent")
    assert bool(calls) == asked and summary["episodes"] == 4
    state = json.loads((tmp_path / "state.json").read_text())
    assert len(state["episodes"]) == 4
    assert all((e["success"] is None) != asked for e in state["episodes"])
    assert state["settings"].get("reward") == (None if asked else "agent")


def test_rules_show_says_where_every_rule_came_from():
    from click.testing import CliRunner

    from cogagent.cli import main

    r = CliRunner().invoke(main, ["rules", "show", "lookahead"])
    assert r.exit_code == 0, r.output
    assert "from: induced from lookahead's decisions" in r.output
    assert "from: goals from qwen2.5-coder-1.5b" in r.output
    assert r.output.rstrip().endswith(
        "25 rules: 16 induced from lookahead's decisions; 9 goals from qwen2.5-coder-1.5b")
    shown = json.loads(CliRunner().invoke(main, ["rules", "show", "lookahead",
                                                 "--json"]).output)
    assert {x["provenance_label"] for x in shown} == {
        "induced from lookahead's decisions", "goals from qwen2.5-coder-1.5b"}
    assert all(x["provenance"]["decided_by"] == "lookahead" for x in shown
               if x["provenance"]["source"] == "induce")
    hand = CliRunner().invoke(main, ["rules", "show", "handwritten"]).output
    assert "from: hand-written" in hand and "from: induced" not in hand


def test_the_lookahead_teacher_with_the_model_deciding_is_refused():
    """`--teacher lookahead --decider model` took the teacher and said nothing."""
    with pytest.raises(BootstrapError, match="give one of them"):
        _config(teacher="lookahead", decider="model").resolved(True, LEARN)
    assert _config(teacher="lookahead").resolved(True, LEARN).decider == "lookahead"
