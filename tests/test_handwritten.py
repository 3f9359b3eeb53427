"""The hand-written example rules complete every evaluation task family in both shipped
kitchens, for several objects and seeds, with zero LLM calls. This proves engine and
simulator together; it is not the learned agent."""

import json

import pytest
from learn_helpers import cli

from cogagent.engine.episode import run_episode
from cogagent.productions.memory import ProceduralMemory, ruleset_path
from cogagent.sim.goals import check_goal
from cogagent.sim.kitchen import KitchenSim
from cogagent.usage import Usage

MEM_DIR = ruleset_path("handwritten")
TASKS = ["find a/an apple", "find a/an egg", "find a/an knife", "slice a/an tomato",
         "slice a/an bread", "slice a/an potato", "clear the countertops",
         "pick and place a/an apple in/on a/an sinkbasin"]


@pytest.mark.parametrize("scene", ["train_kitchen", "test_kitchen", "home_kitchen"])
@pytest.mark.parametrize("seed", [None, 1, 2, 3])
@pytest.mark.parametrize("task", TASKS)
def test_handwritten_rules_solve_the_task(scene, seed, task):
    env = KitchenSim()
    res = run_episode(env, scene, task, ProceduralMemory.load(MEM_DIR), seed=seed,
                      max_steps=150)
    assert res.ended_by == "done", res.detail
    assert res.success is True
    assert res.usage == Usage()


@pytest.mark.parametrize("scene", ["train_kitchen", "test_kitchen"])
def test_missing_object_ends_in_quit(scene):
    env = KitchenSim()
    res = run_episode(env, scene, "find a/an winebottle", ProceduralMemory.load(MEM_DIR),
                      max_steps=150)
    assert res.ended_by == "quit" and res.success is True  # quit is right: it is absent


@pytest.mark.parametrize("seed", [4, 5, 6])
def test_clearing_five_countertop_objects(seed):
    env = KitchenSim()
    res = run_episode(env, "test_kitchen", "clear the countertops",
                      ProceduralMemory.load(MEM_DIR), seed=seed, max_steps=200,
                      options={"countertop_objects": 5})
    g = check_goal("clear the countertops", env.start_state, env.world_state())
    assert (g.achieved, g.total) == (5, 5) and res.ended_by == "done"


def test_same_seed_same_run():
    def trace(agent_seed):
        env = KitchenSim()
        return [r.action for r in run_episode(env, "test_kitchen", "clear the countertops",
                                              ProceduralMemory.load(MEM_DIR), seed=7,
                                              agent_seed=agent_seed).trace]
    assert trace(0) == trace(0)


def test_cli_run_json_summary():
    out = cli("run", "slice a/an apple", "--scene", "test_kitchen", "--rules", "handwritten",
              "--json")
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert summary["task"] == "slice a/an apple"
    assert summary["success"] is True and summary["ended_by"] == "done"
    assert summary["llm_calls"] == 0 and summary["prompt_tokens"] == 0
    assert summary["completion_tokens"] == 0 and summary["steps"] > 5


def test_cli_run_prints_each_step():
    out = cli("run", "find a/an egg", "--scene", "train_kitchen", "--rules", str(MEM_DIR),
              "--max-steps", "3")
    assert out.returncode == 3, out.stderr  # the episode did not succeed
    lines = out.stdout.rstrip().splitlines()
    assert lines[0].startswith("  1 [find a/an egg]")
    assert "ended by max_steps after 3 steps" in lines[-1]


def test_cli_run_refuses_an_id_the_kitchen_does_not_have():
    out = cli("run", "explore a/an Fridge_d90c928b", "--scene", "test_kitchen")
    assert out.returncode == 1
    assert ("the task names Fridge_d90c928b, which the kitchen test_kitchen does not have"
            in out.stderr)
    out = cli("run", "explore a/an Fridge_d90c928b", "--scene", "train_kitchen", "--json")
    assert out.returncode == 0 and json.loads(out.stdout)["ended_by"] == "done"


def test_cli_run_with_no_rules_is_an_error(tmp_path):
    (tmp_path / "rules").mkdir()  # it would only end every episode with no_rule
    out = cli("run", "find a/an egg", "--rules", str(tmp_path), "--json")
    assert out.returncode == 1 and out.stdout == ""
    assert out.stderr.strip() == f"Error: {tmp_path}: no rule in this rules folder (rules/*.rule)"


def test_cli_rules_show_and_tree():
    show = cli("rules", "show", str(MEM_DIR), "--json")
    rules = json.loads(show.stdout)
    assert {r["name"] for r in rules} >= {"find_done", "slice_with_knife", "clear_done"}
    assert all({"description", "utility", "count"} <= set(r) for r in rules)
    dot = cli("rules", "tree", str(MEM_DIR), "--format", "dot").stdout
    assert dot.startswith("digraph rules {") and 'label="find a/an <object>"' in dot
    assert "find_done" in dot and "task hierarchy" in dot
    mer = cli("rules", "tree", "handwritten", "--format", "mermaid").stdout
    assert mer.startswith("flowchart TD")
    # the hierarchy: slicing uses finding, finding uses exploring
    assert "slice a/an #lt;object#gt;" in mer


def test_cli_bad_rules_folder_is_a_clear_error():
    out = cli("run", "find a/an egg", "--rules", "/nonexistent/rules")
    assert out.returncode != 0 and "no rules folder" in out.stderr


def _kitchen(tmp_path, name, receptacles, objects):
    """A small kitchen file: receptacles [(type, id hex)], objects [(type, hex, in)]."""
    recs = [{"id": f"{t}_{h}", "type": t, "position": [2.0 * i, 0.9, 0.0]}
            for i, (t, h) in enumerate(receptacles)]
    objs = [{"id": f"{t}_{h}", "type": t, "in": parent} for t, h, parent in objects]
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps({"name": name, "receptacles": recs, "objects": objs}))
    return str(path)


@pytest.mark.parametrize("other_cup", ["Cabinet_00000002", "CounterTop_00000001"])
def test_clearing_twins_does_not_loop(tmp_path, other_cup):
    """Two cups: with the other one already in a cabinet, 'a cup in a cabinet' held at
    once; with both on the counter and nowhere typed apart, the nearest cup taken was the
    one just put away. The subtask names the very cup, so both end put away."""
    scene = _kitchen(tmp_path, "twins", [("CounterTop", "00000001"), ("Cabinet", "00000002"),
                                         ("Shelf", "00000003")],
                     [("Cup", "0000000a", "CounterTop_00000001"),
                      ("Cup", "0000000b", other_cup),
                      ("Apple", "0000000c", "CounterTop_00000001")])
    env = KitchenSim()
    res = run_episode(env, scene, "clear the countertops", ProceduralMemory.load(MEM_DIR),
                      max_steps=100)
    g = check_goal("clear the countertops", env.start_state, env.world_state())
    assert res.ended_by == "done" and g.success, (res.ended_by, res.detail)
    assert g.total == (3 if other_cup.startswith("CounterTop") else 2)


def test_clearing_twins_without_a_cabinet_does_not_loop(tmp_path):
    """TextWorld's case: no cabinet, two potatoes on the counter; each goes elsewhere."""
    scene = _kitchen(tmp_path, "twins2", [("CounterTop", "00000001"),
                                          ("SinkBasin", "00000003"),
                                          ("DiningTable", "00000004")],
                     [("Potato", "0000000a", "CounterTop_00000001"),
                      ("Potato", "0000000b", "CounterTop_00000001")])
    env = KitchenSim()
    res = run_episode(env, scene, "clear the countertops", ProceduralMemory.load(MEM_DIR),
                      max_steps=100)
    g = check_goal("clear the countertops", env.start_state, env.world_state())
    assert res.ended_by == "done" and (g.achieved, g.total) == (2, 2), res.detail


@pytest.mark.parametrize("task", ["slice a/an egg", "find a/an egg",
                                  "pick and place a/an egg in/on a/an sinkbasin"])
def test_an_egg_in_a_bowl_in_the_fridge(tmp_path, task):
    """Things inside a container inside a large receptacle are gone back to."""
    scene = _kitchen(tmp_path, "nested", [("CounterTop", "00000001"), ("Fridge", "00000002"),
                                          ("SinkBasin", "00000003"), ("Drawer", "00000004")],
                     [("Bowl", "0000000a", "Fridge_00000002"),
                      ("Egg", "0000000b", "Bowl_0000000a"),
                      ("Mug", "0000000c", "Drawer_00000004"),
                      ("Knife", "0000000d", "Mug_0000000c")])
    env = KitchenSim()
    res = run_episode(env, scene, task, ProceduralMemory.load(MEM_DIR), max_steps=100)
    assert res.ended_by == "done" and res.success is True, res.detail


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4, 5])
@pytest.mark.parametrize("task", ["slice a/an egg", "slice a/an bread", "find a/an egg",
                                  "clear the countertops"])
def test_handwritten_rules_with_nesting_and_twins(seed, task):
    """The protocol's shuffles: nested objects and a twin, the seed deciding."""
    env = KitchenSim()
    opts = {"nesting": True, "twins": 1}
    if task.startswith("clear"):
        opts["countertop_objects"] = 5
    res = run_episode(env, "test_kitchen", task, ProceduralMemory.load(MEM_DIR), seed=seed,
                      max_steps=150, options=opts)
    assert res.ended_by == "done" and res.success is True, res.detail


def test_handwritten_rules_solve_the_protocol_in_the_third_kitchen(tmp_path):
    """The protocol in home_kitchen (its own targets, nesting and twins on top of the
    file's): every task instance, rules alone."""
    from cogagent.evaluation.api import EvalRequest, evaluate

    res = evaluate(EvalRequest(out=tmp_path / "ev", rules="handwritten",
                               scene="home_kitchen"), progress=lambda *a: None,
                   log=lambda m: None)
    assert res["protocol"]["find_absent"] == ["Lettuce"]
    assert [(r["family"], r["success"], r["trials"]) for r in res["results"]] == [
        ("find", 15, 15), ("slice", 15, 15), ("clear", 15, 15)]
