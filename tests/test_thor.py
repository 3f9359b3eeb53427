"""ThorEnv's mapping from AI2THOR to the Environment protocol, against a fake controller
that returns real ai2thor Events (the Unity build cannot be downloaded here), plus one test
against the real simulator where its build is cached and Vulkan is present."""

from __future__ import annotations

import re
import sys
from typing import Any

import pytest

pytest.importorskip("ai2thor.server")

from ai2thor.server import Event  # noqa: E402
from fake_thor import METADATA_KEYS, OBJECT_KEYS, FakeController, factory  # noqa: E402

from cogagent.sim.goals import check_goal  # noqa: E402
from cogagent.sim.kitchen import KitchenSim  # noqa: E402
from cogagent.sim.thor import (  # noqa: E402
    ThorEnv,
    ThorUnavailableError,
    cog_id,
    simulator_cached,
)
from cogagent.sim.types import GRIPPER, Observation  # noqa: E402


def make_env(**fake: Any) -> tuple[ThorEnv, FakeController]:
    make = factory(**fake)
    env = ThorEnv(controller_factory=make)
    env.reset("FloorPlan1")
    return env, make.made[0]


def rid(env: ThorEnv, otype: str, n: int = 0) -> str:
    """The n-th cogagent id of that type, in AI2THOR id order (x ascending here)."""
    ids = sorted((t for t in env._to_cog if t.split("|")[0] == otype),
                 key=lambda t: float(t.split("|")[1]))
    return env._to_cog[ids[n]]


def calls(fake: FakeController, action: str) -> list[dict[str, Any]]:
    return [args for name, args in fake.calls if name == action]


def ok(env: ThorEnv, action: str) -> Observation:
    r = env.step(action)
    assert r.success, (action, r.error)
    assert r.error == ""
    return r.observation


def fail(env: ThorEnv, action: str) -> str:
    r = env.step(action)
    assert not r.success, action
    assert r.error
    return r.error


# ------------------------------------------------------------------ the fake itself
def test_fake_returns_real_events_with_the_5_0_metadata_shape() -> None:
    fake = FakeController()
    e = fake.step(action="GetInteractablePoses", objectId=next(iter(fake.objects)))
    assert isinstance(e, Event)
    assert set(METADATA_KEYS) <= set(e.metadata)
    assert e.metadata["objects"]
    for o in e.metadata["objects"]:
        assert set(OBJECT_KEYS) <= set(o)
    with pytest.raises(ValueError):
        fake.step(action="Fly")


# ------------------------------------------------------------------ ids and perception
def test_ids_are_paper_style_and_map_both_ways() -> None:
    env, fake = make_env()
    obs = env.observe()
    assert cog_id("Apple|+00.50|+00.90|-01.20", "Apple") == cog_id(
        "Apple|+00.50|+00.90|-01.20", "Apple"
    )
    assert re.fullmatch(r"Apple_[0-9a-f]{8}", cog_id("Apple|+00.50|+00.90|-01.20", "Apple"))
    assert obs.receptacles and obs.objects and fake.objects
    for ident in [r.id for r in obs.receptacles] + [o.id for o in obs.objects]:
        assert re.fullmatch(r"[A-Za-z]+_[0-9a-f]{8}", ident)
        assert env._to_cog[env._to_thor[ident]] == ident
    for tid in fake.objects:
        assert env._to_thor[env._to_cog[tid]] == tid
    before = dict(env._to_cog)
    env.reset("FloorPlan1")
    assert env._to_cog == before  # stable across episodes


def test_large_receptacles_known_from_the_start_contents_only_when_perceived() -> None:
    env, _ = make_env()
    obs = env.observe()
    assert obs.location is None
    assert obs.gripper is None
    assert obs.position == (0.3, pytest.approx(0.9009991), 0.0)
    assert sorted(r.type for r in obs.receptacles) == [
        "Cabinet", "CounterTop", "CounterTop", "Drawer", "Fridge", "SinkBasin", "StoveBurner"
    ]  # Floor is not a receptacle the robot is told about
    for r in obs.receptacles:
        assert not r.visible and r.contents is None and r.is_open is None
    # Only the sponge on the floor is within 1.6 m; the window is nothing to act on.
    assert [o.type for o in obs.objects] == ["DishSponge"]


def test_move_uses_interactable_poses_and_teleports_to_the_nearest() -> None:
    env, fake = make_env()
    counter = rid(env, "CounterTop", 0)  # at (-1.0, 1.0)
    obs = ok(env, f"move to {counter}")
    assert calls(fake, "GetInteractablePoses")[-1]["objectId"] == env._to_thor[counter]
    tp = calls(fake, "TeleportFull")[-1]
    # poses offered at x = -1.0 + 1.25, -1.75, -0.25: the two 0.75 away tie, and the one
    # nearer the robot (at x=0.3) wins.
    assert tp["position"] == {"x": -0.25, "y": pytest.approx(0.9009991), "z": 1.0}
    assert tp["rotation"] == {"x": 0.0, "y": 270.0, "z": 0.0}
    assert tp["horizon"] == 30.0 and tp["standing"] is True
    assert obs.location == counter
    view = obs.receptacle(counter)
    assert view is not None and view.visible
    mug, plate, tomato = rid(env, "Mug"), rid(env, "Plate"), rid(env, "Tomato")
    assert view.contents == tuple(sorted([mug, plate]))  # the tomato lies on the plate
    t = obs.object(tomato)
    assert t is not None and t.parent == plate
    p = obs.object(plate)
    assert p is not None and p.contents == (tomato,) and p.receptacle
    # The cabinet above is perceived but closed: no contents, nothing inside seen.
    cab = obs.receptacle(rid(env, "Cabinet"))
    assert cab is not None and cab.visible and cab.is_open is False and cab.contents is None
    assert obs.object(rid(env, "SaltShaker")) is None
    assert fail(env, f"move to {counter}") == f"robot is already at {counter}"


def test_move_tries_the_next_pose_and_passes_teleport_errors_on() -> None:
    env, fake = make_env()
    counter = rid(env, "CounterTop", 0)
    fake.blocked = {(-0.25, 1.0)}
    obs = ok(env, f"move to {counter}")
    assert obs.position[0] == pytest.approx(-1.75)
    env2, fake2 = make_env()
    fake2.blocked = {(-0.25, 1.0), (-1.75, 1.0), (0.25, 1.0)}
    r = env2.step(f"move to {counter}")
    assert not r.success and r.error == "Teleport failed: agent would collide"
    assert r.observation.location is None
    assert fail(env2, f"move to {rid(env2, 'Mug')}").endswith(
        "is not a receptacle the robot can move to"
    )


def test_open_close_map_to_open_and_close_object() -> None:
    env, fake = make_env()
    cab = rid(env, "Cabinet")
    ok(env, f"move to {rid(env, 'CounterTop', 0)}")
    obs = ok(env, f"open {cab}")
    assert calls(fake, "OpenObject")[-1]["objectId"] == env._to_thor[cab]
    view = obs.receptacle(cab)
    assert view is not None and view.is_open and view.contents == (rid(env, "SaltShaker"),)
    assert obs.object(rid(env, "SaltShaker")) is not None
    assert fail(env, f"open {cab}") == f"{cab} is already open"
    obs = ok(env, f"close {cab}")
    assert calls(fake, "CloseObject")[-1]["objectId"] == env._to_thor[cab]
    assert obs.object(rid(env, "SaltShaker")) is None
    counter = rid(env, "CounterTop", 0)
    assert fail(env, f"open {counter}") == f"{counter} is not openable"


def test_objects_in_a_closed_receptacle_are_not_visible() -> None:
    env, fake = make_env()
    fridge, apple = rid(env, "Fridge"), rid(env, "Apple")
    ok(env, f"move to {fridge}")
    assert env.observe().object(apple) is None
    assert fail(env, f"pick up {apple}") == f"{apple} is not visible: {fridge} is closed"
    assert not calls(fake, "PickupObject")
    ok(env, f"open {fridge}")
    obs = ok(env, f"pick up {apple}")
    assert calls(fake, "PickupObject")[-1] == {"objectId": env._to_thor[apple]}
    assert obs.gripper == apple
    a = obs.object(apple)
    assert a is not None and a.parent == GRIPPER
    fridge_view = obs.receptacle(fridge)
    assert fridge_view is not None and fridge_view.contents == ()
    far = rid(env, "Bread")
    assert fail(env, f"pick up {far}") == f"{far} is not visible from here (farther than 1.6 m)"


def test_one_object_in_the_gripper() -> None:
    env, fake = make_env()
    mug, plate = rid(env, "Mug"), rid(env, "Plate")
    ok(env, f"move to {rid(env, 'CounterTop', 0)}")
    ok(env, f"pick up {mug}")
    n = len(calls(fake, "PickupObject"))
    assert fail(env, f"pick up {plate}") == f"gripper is not empty: it holds {mug}"
    assert fail(env, f"pick up {mug}") == f"{mug} is already in the gripper"
    assert len(calls(fake, "PickupObject")) == n  # refused before AI2THOR was asked


def test_put_names_the_receptacle_as_object_id() -> None:
    env, fake = make_env()
    mug = rid(env, "Mug")
    counter1, counter2 = rid(env, "CounterTop", 0), rid(env, "CounterTop", 1)
    ok(env, f"move to {counter1}")
    assert fail(env, f"put {mug} on {counter1}") == "gripper is empty"
    ok(env, f"pick up {mug}")
    ok(env, f"move to {counter2}")
    obs = ok(env, f"put {mug} on {counter2}")
    assert calls(fake, "PutObject")[-1] == {
        "objectId": env._to_thor[counter2], "forceAction": False, "placeStationary": True
    }
    assert obs.gripper is None
    m = obs.object(mug)
    assert m is not None and m.parent == counter2
    view = obs.receptacle(counter2)
    assert view is not None and mug in (view.contents or ())
    # Into a closed drawer: refused by the adapter, as in the kitchen.
    drawer = rid(env, "Drawer")
    ok(env, f"pick up {mug}")
    assert fail(env, f"put {mug} in {drawer}") == f"{drawer} is closed"
    assert fail(env, f"put {rid(env, 'Bread')} on {counter2}") == (
        f"{rid(env, 'Bread')} is not in the gripper"
    )


def test_ai2thor_errors_are_passed_on_with_cogagent_ids() -> None:
    env, fake = make_env()
    mug, stove = rid(env, "Mug"), rid(env, "StoveBurner")
    ok(env, f"move to {rid(env, 'CounterTop', 0)}")
    fake.occluded.add(env._to_thor[mug])
    r = env.step(f"pick up {mug}")
    assert not r.success
    assert r.error == f"{mug} is not interactable and (perhaps it is occluded by something)."
    assert "|" not in r.error
    fake.occluded.clear()
    ok(env, f"pick up {mug}")
    ok(env, f"move to {stove}")
    assert f"put {mug} on {stove}" not in env.legal_actions()  # the catalog knows
    r = env.step(f"put {mug} on {stove}")
    assert not r.success and r.error == "No valid positions to place object found"
    assert r.observation.gripper == mug


def test_controller_exceptions_become_failed_steps(monkeypatch: pytest.MonkeyPatch) -> None:
    env, fake = make_env()
    ok(env, f"move to {rid(env, 'CounterTop', 0)}")

    def refuse(action: Any = None, **args: Any) -> Any:
        raise ValueError("InvalidArgument: openness must be in [0:1]")

    monkeypatch.setattr(fake, "step", refuse)
    r = env.step(f"open {rid(env, 'Cabinet')}")
    assert not r.success and "openness" in r.error


@pytest.mark.parametrize("keep_original", [True, False])
def test_slice_needs_a_knife_in_the_gripper(keep_original: bool) -> None:
    env, fake = make_env(keep_sliced_original=keep_original)
    bread, knife, drawer = rid(env, "Bread"), rid(env, "Knife"), rid(env, "Drawer")
    counter2 = rid(env, "CounterTop", 1)
    ok(env, f"move to {counter2}")
    assert fail(env, f"slice {bread}") == f"a knife must be in the gripper to slice {bread}"
    assert not calls(fake, "SliceObject")  # AI2THOR would have sliced it bare-handed
    ok(env, f"open {drawer}")
    ok(env, f"pick up {knife}")
    assert fail(env, f"slice {knife}") == f"{knife} is not sliceable"
    obs = ok(env, f"slice {bread}")
    assert calls(fake, "SliceObject")[-1] == {"objectId": env._to_thor[bread]}
    slices = [o for o in obs.objects if o.type == "BreadSliced"]
    assert len(slices) == 3 and all(s.parent == counter2 for s in slices)
    assert all(re.fullmatch(r"BreadSliced_[0-9a-f]{8}", s.id) for s in slices)
    if keep_original:
        b = obs.object(bread)
        assert b is not None and b.is_sliced and not b.pickupable
        assert fail(env, f"slice {bread}") == f"{bread} is already sliced"
    assert env.start_state is not None
    assert check_goal("slice a bread", env.start_state, env.world_state()).success
    assert not check_goal("slice an apple", env.start_state, env.world_state()).success


def test_toggle_maps_to_toggle_object_on_and_off() -> None:
    env, fake = make_env()
    faucet = rid(env, "Faucet")
    ok(env, f"move to {rid(env, 'SinkBasin')}")
    obs = ok(env, f"toggle on {faucet}")
    assert calls(fake, "ToggleObjectOn")[-1] == {"objectId": env._to_thor[faucet]}
    f = obs.object(faucet)
    assert f is not None and f.toggleable and f.is_toggled
    assert fail(env, f"toggle on {faucet}") == f"{faucet} is already on"
    ok(env, f"toggle off {faucet}")
    assert calls(fake, "ToggleObjectOff")[-1] == {"objectId": env._to_thor[faucet]}
    ok(env, f"move to {rid(env, 'CounterTop', 0)}")
    assert fail(env, f"toggle on {rid(env, 'Mug')}") == f"{rid(env, 'Mug')} is not toggleable"


def test_bad_actions_fail_cleanly() -> None:
    env, fake = make_env()
    r = env.step("fly to the moon")
    assert not r.success and r.error.startswith("cannot parse action")
    r = env.step("motor action: open Fridge_00000000")
    assert not r.success
    assert r.error == "unknown object id 'Fridge_00000000': there is no such object in this kitchen"
    # AI2THOR's own ids are understood too, but answered in cogagent ids.
    fridge = rid(env, "Fridge")
    obs = ok(env, f"move to {env._to_thor[fridge]}")
    assert obs.location == fridge
    assert fail(env, f"pick up {fridge}") == f"{fridge} is a receptacle; it cannot be picked up"


def test_legal_actions_are_those_that_succeed() -> None:
    history = [
        "move to {CounterTop0}", "open {Cabinet}", "pick up {Mug}",
    ]
    env, _ = make_env()
    names = {"CounterTop0": rid(env, "CounterTop", 0), "Cabinet": rid(env, "Cabinet"),
             "Mug": rid(env, "Mug")}
    for i in range(len(history) + 1):
        env, _ = make_env()
        for h in history[:i]:
            ok(env, h.format(**names))
        legal = env.legal_actions()
        assert legal
        for action in legal:
            env2, _ = make_env()
            for h in history[:i]:
                ok(env2, h.format(**names))
            ok(env2, action)
    # Holding the mug next to the open cabinet and the countertop: both put forms appear.
    assert f"put {names['Mug']} in {names['Cabinet']}" in legal
    assert f"put {names['Mug']} on {names['CounterTop0']}" in legal
    assert f"open {names['Cabinet']}" not in legal


def test_seed_shuffles_with_initial_random_spawn() -> None:
    env, fake = make_env()
    assert not calls(fake, "InitialRandomSpawn")
    env.reset("FloorPlan1", seed=7)
    spawn = calls(fake, "InitialRandomSpawn")[-1]
    assert spawn["randomSeed"] == 7
    first = env.world_state()
    assert env.start_state == first
    env.reset("FloorPlan1", seed=7)
    assert env.world_state() == first
    env.reset("FloorPlan1", seed=8)
    assert env.world_state() != first


def test_world_state_serves_the_goal_checkers() -> None:
    env, _ = make_env()
    start = env.world_state()
    counter1, counter2 = rid(env, "CounterTop", 0), rid(env, "CounterTop", 1)
    assert start.objects[rid(env, "Tomato")][1] == rid(env, "Plate")
    assert start.top(rid(env, "Tomato")) == counter1
    sponge = rid(env, "DishSponge")
    assert start.type_of(start.objects[sponge][1]) == "Floor"
    assert start.visible == {sponge}
    ok(env, f"move to {counter1}")
    assert check_goal("find a mug", start, env.world_state()).success
    ok(env, f"pick up {rid(env, 'Mug')}")
    ok(env, f"move to {counter2}")
    ok(env, f"put {rid(env, 'Mug')} on {counter2}")
    assert check_goal("pick and place a mug in/on a countertop", start, env.world_state()).success


def test_the_agent_cannot_tell_it_from_the_kitchen() -> None:
    """Same id style and the same wording for the rules both enforce."""
    env, _ = make_env()
    kitchen = KitchenSim()
    kobs = kitchen.reset("train_kitchen")
    for r in kobs.receptacles:
        assert re.fullmatch(r"[A-Za-z]+_[0-9a-f]{8}", r.id)
    assert type(env.observe()) is type(kobs)
    for action in ("fly away", "open Fridge_00000000", "pick up Apple_00000000"):
        assert env.step(action).error == kitchen.step(action).error
    k_fridge = next(r.id for r in kobs.receptacles if r.type == "Fridge")
    t_fridge = rid(env, "Fridge")
    assert env.step(f"open {t_fridge}").error.replace(t_fridge, "X") == (
        kitchen.step(f"open {k_fridge}").error.replace(k_fridge, "X")
    )


# ------------------------------------------------------------------ unavailable
def test_without_ai2thor_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ai2thor.controller", None)
    with pytest.raises(ThorUnavailableError, match=r"pip install 'cogagent\[ai2thor\]'"):
        ThorEnv()


def test_without_the_build_a_clear_error_not_invalid_commit_id(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import ai2thor.controller

    def no_build(**kwargs: Any) -> Any:
        raise ValueError("Invalid commit_id: f0825767 - no build exists for arch=Linux "
                         "platforms=Linux64")

    monkeypatch.setattr(ai2thor.controller, "Controller", no_build)
    env = ThorEnv()
    with pytest.raises(ThorUnavailableError, match="Vulkan") as info:
        env.reset("FloorPlan1")
    assert "simulator build" in str(info.value)

    def bad_scene(**kwargs: Any) -> Any:
        raise ValueError("\nScene 'FloorPlan9999' not contained in build")

    monkeypatch.setattr(ai2thor.controller, "Controller", bad_scene)
    with pytest.raises(ValueError, match="not contained in build"):
        ThorEnv().reset("FloorPlan9999")


def test_step_before_reset() -> None:
    env = ThorEnv(controller_factory=factory())
    assert env.legal_actions() == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step("move to CounterTop_00000000")


# ------------------------------------------------------------------ the real simulator
@pytest.mark.slow
@pytest.mark.skipif(not simulator_cached(), reason="AI2THOR build not cached or no Vulkan")
def test_real_simulator_floorplan1() -> None:
    env = ThorEnv()
    try:
        obs = env.reset("FloorPlan1")
        counters = [r.id for r in obs.receptacles if r.type == "CounterTop"]
        assert counters
        obs = env.step(f"move to {counters[0]}").observation
        assert obs.location == counters[0]
        assert obs.receptacle(counters[0]).contents is not None  # type: ignore[union-attr]
        for action in env.legal_actions()[:5]:
            env.step(action)
    finally:
        env.close()
