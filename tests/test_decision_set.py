"""The labelled decision set (benchmarks/data/decisions.jsonl): its labels are the reference
policy's (recomputed here from the hand-written rules on each stored situation, not copied
from any model), it covers what the benchmark reports on, and the two option defects it
exposed stay fixed."""

from collections import Counter
from pathlib import Path

import pytest

from cogagent.engine.agent import Agent, DecisionRequest
from cogagent.learn.decision_set import (
    handwritten,
    item_request,
    label,
    load_items,
)
from cogagent.learn.selection import build_options
from cogagent.productions.base import DONE, QUIT, SUBTASK_PREFIX
from cogagent.sim.kitchen import KitchenSim

DECISION_SET = Path(__file__).resolve().parents[1] / "benchmarks" / "data" / "decisions.jsonl"
"""The set benchmarks/make_decisions.py writes (data of the source checkout, not installed)."""


@pytest.fixture(scope="module")
def items():
    return load_items(DECISION_SET)


def test_every_label_is_the_reference_policys(items):
    memory = handwritten()
    for it in items:
        got = label(item_request(it, memory))
        assert got["acceptable"] == it["acceptable"], it["id"]
        assert got["reference"] == it["reference"], it["id"]
        assert len(got["legal"]) == it["n_legal"], it["id"]
        # the engine's own choice is always among the acceptable ones
        assert set(got["reference"]) <= set(got["acceptable"]), it["id"]
        # no item where every legal option is right, none without a right one
        assert 0 < len(got["acceptable"]) < len(got["legal"]), it["id"]


def test_the_set_covers_families_kitchens_textworld_and_endings(items):
    assert len(items) >= 200
    fams = Counter(i["family"] for i in items)
    assert set(fams) == {"explore", "find", "place", "slice", "clear"}
    assert min(fams.values()) >= 30
    kinds = Counter(i["kind"] for i in items)
    assert kinds["done"] >= 50 and kinds["quit"] >= 5 and kinds["other"] >= 150
    for it in items:
        assert (DONE in it["acceptable"]) == (it["kind"] == "done")
    scenes = Counter(i["scene"] for i in items if i["env"] == "kitchen")
    assert scenes["train_kitchen"] >= 50 and scenes["test_kitchen"] >= 50
    assert sum(i["env"] == "textworld" for i in items) >= 50
    assert sum(i["off_trajectory"] for i in items) >= 50
    quick = [i for i in items if i["quick"]]
    assert {i["family"] for i in quick} == set(fams) and 15 <= len(quick) <= 40


def test_a_changed_label_is_caught(items):
    it = dict(next(i for i in items if i["kind"] == "other"))
    it["acceptable"] = [DONE]
    assert label(item_request(it))["acceptable"] != it["acceptable"]


def _request(task_stack, env):
    agent = Agent(handwritten())
    obs = env.reset("test_kitchen", 1)
    agent.env_knowledge.update(obs)
    for t in task_stack:
        agent.stack.push(t, agent.state())
    opts = agent.options(env)
    return DecisionRequest(agent.situation(), opts, [], "no_rule", agent)


def test_the_current_task_is_not_offered_as_its_own_subtask():
    env = KitchenSim()
    cab = sorted(r for r in env.reset("test_kitchen", 1) and env.world_state().receptacles
                 if r.startswith("Cabinet"))[0]
    req = _request(["find a/an apple", f"explore a/an {cab}"], env)
    legal = build_options(req, {}).legal
    assert SUBTASK_PREFIX + f"explore a/an {cab}" not in legal
    assert SUBTASK_PREFIX + "find a/an apple" not in legal  # a task below it, too
    other = sorted(r for r in req.agent.env_knowledge.receptacles if r != cab)[0]
    assert SUBTASK_PREFIX + f"explore a/an {other}" in legal
    # the recorded sections path keeps the options its recordings were made with
    assert SUBTASK_PREFIX + f"explore a/an {cab}" in build_options(req, {}, fixed=False).legal


def test_find_can_name_what_the_task_needs_before_it_is_seen():
    env = KitchenSim()
    req = _request(["slice a/an apple"], env)
    assert not any(o.type == "Apple" for o in req.agent.env_knowledge.objects.values())
    legal = build_options(req, {}).legal
    assert SUBTASK_PREFIX + "find a/an apple" in legal
    assert SUBTASK_PREFIX + "find a/an knife" in legal
    assert SUBTASK_PREFIX + "find a/an apple" not in build_options(req, {}, fixed=False).legal
    assert QUIT in legal and DONE in legal
