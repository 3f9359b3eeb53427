"""TextWorldEnv on small tw-cooking games generated at test time, driven by the paper's
motor action strings: observations from facts, closed containers hiding their contents,
the one-object gripper, slicing with the knife, a lost game surfaced, goal checks."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from cogagent.sim.goals import check_goal
from cogagent.sim.types import GRIPPER, VISIBILITY_M, distance

textworld = pytest.importorskip("textworld")

from cogagent.sim.textworld_env import TextWorldEnv  # noqa: E402
from cogagent.sim.tw_games import game_file, game_tasks, make_game  # noqa: E402

# Seed 1 of these options: fridge (closed, 4 foods inside), oven (closed), counter with a
# knife and foods, table with the cookbook, stove; the recipe dices the tomato.
OPTIONS = "--recipe 3 --take 3 --open --cut --go 1"
SEED = 1


@pytest.fixture(scope="module")
def game(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_game(OPTIONS, SEED, tmp_path_factory.mktemp("tw_games"))


@pytest.fixture
def env(game: Path) -> TextWorldEnv:
    e = TextWorldEnv()
    e.reset(str(game))
    yield e
    e.close()


def ids(env: TextWorldEnv) -> dict[str, str]:
    """TextWorld name -> id, for picking objects by name in tests."""
    return {env.tw_name(i): i for i in env.world_state().receptacles} | {
        env.tw_name(i): i for i in env.world_state().objects
    }


def ok(env: TextWorldEnv, action: str) -> None:
    r = env.step(action)
    assert r.success, (action, r.error)


def test_textworld_is_imported_lazily() -> None:
    code = ("import sys, cogagent.sim.textworld_env, cogagent.sim.tw_games; "
            "assert 'textworld' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_observation_from_facts(env: TextWorldEnv, game: Path) -> None:
    obs = env.observe()
    types = {r.type for r in obs.receptacles}
    assert {"Fridge", "CounterTop", "DiningTable", "StoveBurner", "Microwave"} <= types
    for view in (*obs.receptacles, *obs.objects):
        assert re.fullmatch(r"[A-Z][A-Za-z]*_[0-9a-f]{8}", view.id), view.id
    # One room: everything within sight of every receptacle.
    for a in obs.receptacles:
        assert a.visible
        for b in obs.receptacles:
            assert distance(a.position, b.position) <= VISIBILITY_M
    fridge = next(r for r in obs.receptacles if r.type == "Fridge")
    assert fridge.openable and fridge.is_open is False and fridge.contents is None
    assert not [o for o in obs.objects if o.parent == fridge.id]
    counter = next(r for r in obs.receptacles if r.type == "CounterTop")
    assert counter.contents and not counter.openable and counter.is_open is None
    knife = next(o for o in obs.objects if o.type == "Knife")
    assert knife.parent == counter.id and knife.pickupable and not knife.sliceable
    tomato = next(o for o in obs.objects if o.type == "Tomato")
    assert tomato.sliceable and not tomato.is_sliced
    # Ids are stable: another episode of the same game, the same ids.
    again = TextWorldEnv()
    assert again.reset(str(game)) == obs
    again.close()


def test_closed_fridge_hides_contents_until_opened(env: TextWorldEnv) -> None:
    n = ids(env)
    fridge = n["fridge"]
    ok(env, f"move to {fridge}")
    ok(env, f"open {fridge}")
    obs = env.observe()
    inside = obs.receptacle(fridge).contents
    assert inside and n["parsley"] in inside
    assert obs.object(n["parsley"]).parent == fridge
    ok(env, f"close {fridge}")
    assert env.observe().receptacle(fridge).contents is None
    assert env.observe().object(n["parsley"]) is None


def test_one_object_gripper_and_put(env: TextWorldEnv) -> None:
    n = ids(env)
    ok(env, f"pick up {n['tomato']}")
    assert env.observe().gripper == n["tomato"]
    assert env.observe().object(n["tomato"]).parent == GRIPPER
    r = env.step(f"pick up {n['knife']}")
    assert not r.success and "gripper is not empty" in r.error
    # TextWorld's own refusal comes back with its message.
    r = env.step(f"put {n['tomato']} in {n['fridge']}")
    assert not r.success and "closed" in r.error
    assert r.info["commands"] == ["insert tomato into fridge"]
    ok(env, f"open {n['fridge']}")
    ok(env, f"put {n['tomato']} in {n['fridge']}")
    obs = env.observe()
    assert obs.gripper is None and obs.object(n["tomato"]).parent == n["fridge"]
    r = env.step(f"open {n['fridge']}")
    assert not r.success and "already open" in r.error
    assert "unknown object id" in env.step("pick up Apple_00000000").error
    ok(env, f"move to {n['table']}")
    assert env.observe().location == n["table"]
    assert "already at" in env.step(f"move to {n['table']}").error
    assert not env.step("fly to the moon").success


def test_legal_actions_all_succeed(env: TextWorldEnv, game: Path) -> None:
    legal = env.legal_actions()
    assert any(a.startswith("pick up ") for a in legal)
    assert f"open {ids(env)['fridge']}" in legal
    assert not any(a.startswith(("slice ", "put ")) for a in legal)
    for action in legal:
        env.reset(str(game))
        r = env.step(action)
        assert r.success, (action, r.error)
    env.reset(str(game))
    ok(env, f"pick up {ids(env)['knife']}")
    legal = env.legal_actions()
    assert f"slice {ids(env)['tomato']}" in legal
    assert f"put {ids(env)['knife']} on {ids(env)['table']}" in legal
    assert not any(a.startswith("pick up ") for a in legal)


def test_slice_needs_the_knife_and_puts_the_object_back(env: TextWorldEnv) -> None:
    n = ids(env)
    safe = env.safe_to_slice()
    pepper = n["red hot pepper"]  # a distractor on the counter: safe to cut
    assert pepper in safe and n["tomato"] not in safe  # the recipe dices the tomato
    r = env.step(f"slice {pepper}")
    assert not r.success and "knife must be in the gripper" in r.error
    start = env.start_state
    assert not check_goal("slice a/an red hot pepper", start, env.world_state()).success
    ok(env, f"pick up {n['knife']}")
    r = env.step(f"slice {pepper}")
    assert r.success and not r.done, r.error
    assert r.info["commands"] == ["take red hot pepper from counter",
                                  "slice red hot pepper with knife",
                                  "put red hot pepper on counter"]
    view = r.observation.object(pepper)
    assert view.is_sliced and view.parent == n["counter"]
    assert r.observation.gripper == n["knife"]
    assert check_goal("slice a/an red hot pepper", start, env.world_state()).success
    r = env.step(f"slice {pepper}")  # TextWorld will not cut it twice
    assert not r.success and r.observation.object(pepper).parent == n["counter"]


def test_lost_game_is_surfaced_and_fails_the_goal(env: TextWorldEnv) -> None:
    n = ids(env)
    ok(env, f"pick up {n['knife']}")
    r = env.step(f"slice {n['tomato']}")  # the recipe says dice: TextWorld ends the game
    assert r.done and not r.success and r.info["lost"]
    assert "You lost" in r.error
    end = env.world_state()
    assert end.lost and end.objects[n["tomato"]][2]
    assert not check_goal("slice a/an tomato", env.start_state, end).success
    r = env.step(f"move to {n['table']}")
    assert r.done and not r.success
    assert env.legal_actions() == []


def test_find_place_and_clear_goals(env: TextWorldEnv) -> None:
    n = ids(env)
    start = env.start_state
    assert not check_goal("find a/an parsley", start, env.world_state()).success
    ok(env, f"open {n['fridge']}")
    assert check_goal("find a/an parsley", start, env.world_state()).success
    assert check_goal("find a/an apple", start, env.world_state()).success  # green apple
    task = "pick and place a/an tomato in/on a/an fridge"
    assert not check_goal(task, start, env.world_state()).success
    ok(env, f"pick up {n['tomato']}")
    assert not check_goal(task, start, env.world_state()).success
    ok(env, f"put {n['tomato']} in {n['fridge']}")
    assert check_goal(task, start, env.world_state()).success
    clear = check_goal("clear the countertops", start, env.world_state())
    assert not clear.success and clear.achieved == 1 and clear.total == 5
    counter_items = env.observe().receptacle(n["counter"]).contents
    for oid in counter_items:
        ok(env, f"pick up {oid}")
        ok(env, f"put {oid} on {n['table']}")
    assert check_goal("clear the countertops", start, env.world_state()).success


def test_game_cache_and_valid_tasks(game: Path) -> None:
    assert game == game_file(OPTIONS, SEED, game.parent) and game.with_suffix(".json").exists()
    mtime = game.stat().st_mtime_ns
    assert make_game(OPTIONS, SEED, game.parent) == game and game.stat().st_mtime_ns == mtime
    tasks = game_tasks(game)
    assert "find a/an tomato" in tasks.find and "find a/an parsley" in tasks.find
    assert "slice a/an tomato" not in tasks.slice  # the recipe dices it
    assert "slice a/an red hot pepper" in tasks.slice
    assert "slice a/an apple" in tasks.slice  # a distractor
    assert "pick and place a/an tomato in/on a/an fridge" in tasks.place
    assert "pick and place a/an tomato in/on a/an counter top" not in tasks.place  # starts there
    assert tasks.clear == ("clear the countertops",)
    with pytest.raises(ValueError):
        make_game(OPTIONS + " --seed 3", SEED, game.parent)


def test_every_posed_slice_task_can_be_done_without_losing(env: TextWorldEnv, game: Path) -> None:
    assert game_tasks(game).slice
    for task in game_tasks(game).slice:
        env.reset(str(game))
        n = ids(env)
        ok(env, f"open {n['fridge']}")
        ok(env, f"pick up {n['knife']}")
        target = task.removeprefix("slice a/an ")
        oid = next(o.id for o in env.observe().objects
                   if re.sub(r"[^a-z]", "", o.type.lower()) == target.replace(" ", ""))
        r = env.step(f"slice {oid}")
        assert r.success and not r.done, (task, r.error)
        assert check_goal(task, env.start_state, env.world_state()).success


def test_slicing_without_a_knife_is_posed_as_impossible_and_quit_is_right(
        tmp_path: Path) -> None:
    """Without --cut a game has no knife: its slice tasks are impossible, counted apart,
    and the hand-written rules end them with `quit`, which is the success."""
    from cogagent.engine.agent import Agent
    from cogagent.evaluation.protocol import textworld_protocol
    from cogagent.productions.memory import ProceduralMemory, ruleset_path
    from cogagent.sim.goals import score_episode

    path = make_game("--recipe 2 --take 2 --open --go 1", SEED, tmp_path)
    tasks = game_tasks(path)
    assert not tasks.slice and tasks.impossible
    assert all(t.startswith("slice ") for t in tasks.impossible)
    specs = textworld_protocol([path])
    assert {s.task for s in specs if s.possible is False} == set(tasks.impossible)
    env = TextWorldEnv()
    for task in tasks.impossible[:2]:
        obs = env.reset(str(path))
        agent = Agent(ProceduralMemory.load(ruleset_path("handwritten")), learn_utilities=False)
        result = agent.run(env, task, max_steps=60, observation=obs)
        scored = score_episode(task, result.ended_by, env.start_state, env.world_state())
        assert result.ended_by == "quit" and scored["success"] is True, result.detail
        assert scored["possible"] is False
        assert score_episode(task, "no_rule", env.start_state,
                             env.world_state())["success"] is False
    env.close()


def test_starting_inventory_is_put_on_the_counter(tmp_path: Path) -> None:
    # --take below --recipe starts an ingredient in the player's inventory; without
    # --open the fridge starts open.
    path = make_game("--recipe 2 --take 1 --cut --go 1", SEED, tmp_path)
    env = TextWorldEnv()
    obs = env.reset(str(path))
    assert obs.gripper is None and GRIPPER not in {o.parent for o in obs.objects}
    assert not [n for n, h in env.facts.holder.items() if h == "I"]
    fridge = next(r for r in obs.receptacles if r.type == "Fridge")
    assert fridge.is_open and fridge.contents
    env.close()


def test_handwritten_rules_run_on_textworld(env: TextWorldEnv, game: Path) -> None:
    """The unchanged engine and hand-written rules, zero LLM calls, on a TextWorld game."""
    from cogagent.engine.agent import Agent
    from cogagent.productions.memory import ProceduralMemory, ruleset_path

    tasks = game_tasks(game)
    # clear: the one room has no cabinet; the rules put things away elsewhere
    chosen = [*tasks.find, *tasks.slice, *tasks.place[:8], "clear the countertops"]
    assert len(tasks.find) >= 3 and tasks.slice and tasks.place
    assert not any(env.world_state().type_of(r) == "Cabinet"
                   for r in env.world_state().receptacles)
    for task in chosen:
        obs = env.reset(str(game))
        agent = Agent(ProceduralMemory.load(ruleset_path("handwritten")), learn_utilities=False)
        result = agent.run(env, task, max_steps=60, observation=obs)
        goal = check_goal(task, env.start_state, env.world_state())
        assert goal.success, (task, result.ended_by, result.detail)
        assert result.ended_by == "done" and result.usage.calls == 0


def test_cli_run_on_a_textworld_game(game: Path) -> None:
    """`cogagent run TASK --env textworld --game PATH` works as with the kitchen."""
    import json

    from click.testing import CliRunner

    from cogagent.cli import main

    task = game_tasks(game).find[0]
    r = CliRunner().invoke(main, ["run", task, "--env", "textworld", "--game", str(game),
                                  "--json"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)
    assert summary["task"] == task and summary["success"] is True
    assert summary["ended_by"] == "done" and summary["llm_calls"] == 0
    r = CliRunner().invoke(main, ["run", task, "--env", "textworld", "--game",
                                  str(game.parent / "missing.z8")])
    assert r.exit_code == 1 and "Error" in r.output
