"""Bootstrapping the default curriculum from the hand-written rules as teacher, with the
induce rule writer: no model call, and a rule set of its own that solves the evaluation
protocol in the testing kitchen and in generated TextWorld games (issue 15, part 4).

What the induced rules cannot do is said here too: the training kitchen always has a
cabinet, so `clear the countertops` learns to put things in a cabinet, and TextWorld's
kitchens have none (benchmarks/RESULTS.md)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cogagent.evaluation.api import EvalRequest, evaluate
from cogagent.learn.bootstrap import Bootstrap, Settings
from cogagent.learn.curriculum import load_curriculum
from cogagent.productions.memory import ProceduralMemory, ruleset_path

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def learned(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("teacher-bootstrap")
    s = Settings(scene="train_kitchen", curriculum=load_curriculum(), seed=0,
                 rule_writer="induce", teacher="handwritten")
    summary = Bootstrap(out, None, s).run()
    assert summary["llm_calls"] == 0 and summary["prompt_tokens"] == 0
    return out


def rates(results: dict) -> dict[str, tuple[int, int]]:
    return {r["task"]: (r["success"], r["trials"]) for r in results["results"]}


def test_the_rules_are_induced_not_copied(learned):
    teacher = {(p.rule.conditions, p.rule.action) for p in
               ProceduralMemory.load(ruleset_path("handwritten"))}
    mine = list(ProceduralMemory.load(learned))
    assert len(mine) >= 10
    assert all(p.provenance["source"] == "induce" for p in mine)
    assert not {(p.rule.conditions, p.rule.action) for p in mine} & teacher
    decided = [json.loads(x) for x in (learned / "decisions.jsonl").read_text().splitlines()]
    assert decided and all(d.get("decided_by", "").startswith("teacher:")
                           for d in decided if "family" in d)


def test_the_induced_rules_solve_the_kitchen_protocol(learned, tmp_path):
    got = rates(evaluate(EvalRequest(out=tmp_path / "eval", rules=str(learned)),
                         progress=lambda *a: None))
    solved = sum(s for s, _ in got.values())
    total = sum(n for _, n in got.values())
    assert solved >= 0.95 * total, got


def test_the_induced_rules_solve_textworld_games_but_clearing(learned, tmp_path):
    pytest.importorskip("textworld")
    from cogagent.sim.tw_games import DEFAULT_OPTIONS, generate_games

    games = tmp_path / "games"
    generate_games([DEFAULT_OPTIONS], list(range(1, 21)), games)
    got = rates(evaluate(EvalRequest(out=tmp_path / "eval", rules=str(learned),
                                     env="textworld", games=str(games)),
                         progress=lambda *a: None))
    clear = got.pop("clear the countertops")
    solved = sum(s for s, _ in got.values())
    total = sum(n for _, n in got.values())
    assert solved >= 0.95 * total, got
    assert clear[0] < clear[1]  # the known gap; when it closes, update RESULTS.md
