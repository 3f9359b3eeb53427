"""Goal checkers score an episode from ground truth: find (in view or in the gripper),
slice (it is sliced), clear the countertops (how many relocated), pick and place."""

from __future__ import annotations

from pathlib import Path

import pytest

from cogagent.sim.goals import check_goal, object_exists
from cogagent.sim.kitchen import KitchenSim
from cogagent.sim.scene_file import load_scene
from cogagent.sim.world_state import WorldState

SC = load_scene("test_kitchen")


def oid(type_: str) -> str:
    return next(o.id for o in SC.objects if o.type == type_)


def rid(type_: str) -> str:
    return next(r.id for r in SC.receptacles if r.type == type_)


def parent(obj: str) -> str:
    return next(o.parent for o in SC.objects if o.id == obj)


def run(env: KitchenSim, *actions: str) -> WorldState:
    for a in actions:
        res = env.step(a)
        assert res.success, f"{a}: {res.error}"
    return env.world_state()


def test_find_needs_the_object_in_view(env: KitchenSim) -> None:
    start = env.world_state()
    assert not check_goal("find a/an apple", start, start).success
    end = run(env, f"move to {parent(oid('Apple'))}")
    assert check_goal("find a/an apple", start, end).success
    assert check_goal("find an apple", start, end).success
    assert check_goal("Find a Apple ", start, end).success
    assert not check_goal("find a/an tomato", start, end).success
    # walking away loses sight of it again
    end = run(env, f"move to {rid('Fridge')}")
    assert not check_goal("find a/an apple", start, end).success


def test_find_counts_the_gripper_and_not_a_closed_fridge(env: KitchenSim) -> None:
    start = env.world_state()
    tomato = oid("Tomato")
    fridge = parent(tomato)
    end = run(env, f"move to {fridge}")
    assert not check_goal("find a/an tomato", start, end).success  # shut away
    end = run(env, f"open {fridge}")
    assert check_goal("find a/an tomato", start, end).success
    end = run(env, f"pick up {tomato}", f"move to {rid('DiningTable')}")
    assert tomato not in end.visible or end.gripper == tomato
    assert check_goal("find a/an tomato", start, end).success
    assert check_goal("find a/an apple", start, end).success


def test_find_an_object_type_by_spaced_name(env: KitchenSim) -> None:
    start = env.world_state()
    shaker = oid("SaltShaker")
    end = run(env, f"move to {parent(shaker)}")
    assert check_goal("find a/an salt shaker", start, end).success


def test_slice_goal(env: KitchenSim) -> None:
    start = env.world_state()
    apple, knife = oid("Apple"), oid("Knife")
    counter = parent(knife)
    end = run(env, f"move to {parent(apple)}", f"pick up {apple}", f"move to {counter}",
              f"put {apple} on {counter}", f"pick up {knife}")
    assert not check_goal("slice a/an apple", start, end).success
    end = run(env, f"slice {apple}")
    assert check_goal("slice a/an apple", start, end) == check_goal("slice an apple", start, end)
    assert check_goal("slice a/an apple", start, end).success
    assert not check_goal("slice a/an tomato", start, end).success


def test_pick_and_place_goal(env: KitchenSim) -> None:
    start = env.world_state()
    apple, plate = oid("Apple"), oid("Plate")
    table = parent(apple)
    task = "pick and place a/an apple in/on a/an plate"
    end = run(env, f"move to {table}", f"pick up {apple}")
    assert not check_goal(task, start, end).success
    end = run(env, f"put {apple} on {plate}")
    assert check_goal(task, start, end).success
    assert check_goal("pick and place a/an apple in/on a/an dining table", start, end).success
    assert not check_goal("pick and place a/an apple in/on a/an fridge", start, end).success
    # holding the plate (with the apple on it) is not having placed it on the table
    end = run(env, f"pick up {plate}")
    assert not check_goal("pick and place a/an apple in/on a/an dining table", start, end).success


def _clear_env() -> tuple[KitchenSim, list[str]]:
    env = KitchenSim()
    env.reset("test_kitchen", seed=11, options={"countertop_objects": 3})
    counters = {r for r, t in env.world_state().receptacles.items() if t == "CounterTop"}
    on = sorted(o for o, (_, p, _) in env.world_state().objects.items() if p in counters)
    assert len(on) == 3
    return env, on


def _fetch(env: KitchenSim, obj: str) -> None:
    place = env.world_state().objects[obj][1]
    if env.location != place:
        run(env, f"move to {place}")
    run(env, f"pick up {obj}")


def test_clear_counts_relocated_objects() -> None:
    env, on = _clear_env()
    start = env.world_state()
    task = "clear the countertops"
    r = check_goal(task, start, start)
    assert (r.success, r.achieved, r.total) == (False, 0, 3)
    sink = next(r for r, t in start.receptacles.items() if t == "SinkBasin")
    _fetch(env, on[0])
    r = check_goal(task, start, env.world_state())
    assert (r.achieved, r.total) == (0, 3)  # in the gripper is not put away
    run(env, f"move to {sink}", f"put {on[0]} in {sink}")
    r = check_goal(task, start, env.world_state())
    assert (r.success, r.achieved, r.total) == (False, 1, 3)
    for obj in on[1:]:
        _fetch(env, obj)
        run(env, f"move to {sink}", f"put {obj} in {sink}")
    r = check_goal(task, start, env.world_state())
    assert (r.success, r.achieved, r.total) == (True, 3, 3)
    assert check_goal("put things on the countertops away", start, env.world_state()).success


def test_clear_moving_between_countertops_does_not_count() -> None:
    env, on = _clear_env()
    start = env.world_state()
    here = start.objects[on[0]][1]
    other = next(r for r, t in start.receptacles.items() if t == "CounterTop" and r != here)
    _fetch(env, on[0])
    run(env, f"move to {other}", f"put {on[0]} on {other}")
    assert check_goal("clear the countertops", start, env.world_state()).achieved == 0


def test_clear_onto_a_plate_still_on_the_counter_does_not_count() -> None:
    env = KitchenSim()  # a countertop with an apple and a faucet, a cabinet with a plate
    env.reset(str(Path(__file__).parent / "data" / "plate_kitchen.json"))
    start = env.world_state()
    # only the apple: the faucet cannot be carried away, the plate starts in the cabinet
    assert check_goal("clear the countertops", start, start).total == 1
    end = run(env, "move to CounterTop_00000001", "open Cabinet_00000002",
              "pick up Plate_00000004", "put Plate_00000004 on CounterTop_00000001",
              "pick up Apple_00000003", "put Apple_00000003 on Plate_00000004")
    r = check_goal("clear the countertops", start, end)
    assert (r.success, r.achieved, r.total) == (False, 0, 1)
    end = run(env, "pick up Plate_00000004", "put Plate_00000004 in Cabinet_00000002")
    r = check_goal("clear the countertops", start, end)
    assert (r.success, r.achieved, r.total) == (True, 1, 1)  # the apple rode along


def test_unknown_task_and_object_exists() -> None:
    env = KitchenSim()
    env.reset("test_kitchen")
    s = env.world_state()
    with pytest.raises(ValueError, match="no goal checker"):
        check_goal("make coffee", s, s)
    assert object_exists("find a/an apple", s)
    assert not object_exists("find a/an watermelon", s)
    assert object_exists("slice a/an bread", s)
    assert object_exists("clear the countertops", s)
    assert not check_goal("explore the kitchen", s, s).success


def test_exploring_is_judged_where_the_robot_ends_in_front_of_the_open_receptacle():
    from cogagent.sim.goals import score_episode
    from cogagent.sim.kitchen import KitchenSim

    env = KitchenSim()
    env.reset("train_kitchen", 0)
    start = env.world_state()
    cab = next(r for r, t in start.receptacles.items() if t == "Cabinet")
    task = f"explore a/an {cab}"
    assert env.step(f"move to {cab}").success
    assert score_episode(task, "done", start, env.world_state())["success"] is False  # closed
    assert env.step(f"open {cab}").success
    assert score_episode(task, "done", start, env.world_state())["success"] is True
    counter = next(r for r, t in start.receptacles.items() if t == "CounterTop")
    assert env.step(f"move to {counter}").success  # a countertop does not close
    assert score_episode(f"explore a/an {counter}", "done", start,
                         env.world_state())["success"] is True
    assert score_episode(task, "done", start, env.world_state())["success"] is False
    # where the world state says nothing of what is open (TextWorld), it stays unjudged
    from dataclasses import replace
    blind = replace(env.world_state(), open=None)
    assert score_episode(task, "done", start, blind)["success"] is None
