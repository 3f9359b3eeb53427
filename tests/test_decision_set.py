"""The labelled decision sets, the benchmark's `dev` split (benchmarks/data/decisions.jsonl)
and its `test` split (decisions_test.jsonl): their labels are the reference policy's
(recomputed here from the hand-written rules on each stored situation, not copied from
any model), they cover what the benchmark reports on, the test split shares no kitchen,
game or situation with dev, and the two option defects dev exposed stay fixed."""

import re
from collections import Counter

import pytest
from learn_helpers import DECISION_SETS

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

SPLITS = DECISION_SETS
DECISION_SET = SPLITS["dev"]
KITCHENS = {"dev": {"train_kitchen", "test_kitchen"}, "test": {"heldout_kitchen"}}
GAME_SEEDS = {"dev": {1, 2, 3, 4}, "test": {101, 102, 103, 104}}
"""The tw-cooking seeds of each split's games (make_decisions.py's docstring)."""
GAME = re.compile(r"tw-cooking-[0-9a-f]{8}-s(\d+)\.z8")


@pytest.fixture(scope="module", params=sorted(SPLITS))
def split(request):
    return request.param, load_items(SPLITS[request.param])


def test_every_label_is_the_reference_policys(split):
    memory = handwritten()
    assert split[1]
    for it in split[1]:
        got = label(item_request(it, memory))
        assert got["acceptable"] == it["acceptable"], it["id"]
        assert got["reference"] == it["reference"], it["id"]
        assert len(got["legal"]) == it["n_legal"], it["id"]
        # the engine's own choice is always among the acceptable ones
        assert set(got["reference"]) <= set(got["acceptable"]), it["id"]
        # no item where every legal option is right, none without a right one
        assert 0 < len(got["acceptable"]) < len(got["legal"]), it["id"]


def test_each_split_covers_families_its_kitchens_textworld_and_endings(split):
    name, items = split
    assert len(items) >= 200
    fams = Counter(i["family"] for i in items)
    assert set(fams) == {"explore", "find", "place", "slice", "clear"}
    assert min(fams.values()) >= 30
    kinds = Counter(i["kind"] for i in items)
    assert kinds["done"] >= 50 and kinds["quit"] >= 5 and kinds["other"] >= 150
    for it in items:
        assert (DONE in it["acceptable"]) == (it["kind"] == "done")
    scenes = Counter(i["scene"] for i in items if i["env"] == "kitchen")
    assert set(scenes) == KITCHENS[name] and min(scenes.values()) >= 50
    games = Counter(i["scene"] for i in items if i["env"] == "textworld")
    assert {int(GAME.fullmatch(g).group(1)) for g in games} == GAME_SEEDS[name]
    assert sum(games.values()) >= 50
    assert sum(i["off_trajectory"] for i in items) >= 50
    quick = [i for i in items if i["quick"]]
    assert {i["family"] for i in quick} == set(fams) and 15 <= len(quick) <= 40


def test_the_test_split_shares_no_kitchen_game_or_situation_with_dev():
    """Nothing of the test split was seen while tuning on dev: its kitchen, its games and
    its situations are others; the things its kitchen items know are the held-out
    kitchen's alone (no id of a dev kitchen)."""
    from cogagent.sim.scene_file import load_scene

    dev, test = load_items(SPLITS["dev"]), load_items(SPLITS["test"])
    assert {i["scene"] for i in dev}.isdisjoint({i["scene"] for i in test})
    assert {i["id"] for i in dev}.isdisjoint({i["id"] for i in test})

    def situation(it):
        return repr((it["task"], it["stack"], it["knowledge"], it["options"]))
    assert {situation(i) for i in dev}.isdisjoint({situation(i) for i in test})
    held = load_scene("heldout_kitchen")
    held_ids = {r.id for r in held.receptacles} | {o.id for o in held.objects}
    dev_ids = {x for k in KITCHENS["dev"] for sc in [load_scene(k)]
               for x in [r.id for r in sc.receptacles] + [o.id for o in sc.objects]}
    kitchen_items = 0
    for it in test:
        if it["env"] != "kitchen":
            continue
        kitchen_items += 1
        known = {r["id"] for r in it["knowledge"]["receptacles"]} | \
            {o["id"] for o in it["knowledge"]["objects"]}
        assert known and known.isdisjoint(dev_ids), it["id"]
        # twins (the clearing start options) are made with new ids, of types it has
        assert {r["id"] for r in it["knowledge"]["receptacles"]} <= held_ids, it["id"]
    assert kitchen_items  # the held-out kitchen's items were there to check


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
