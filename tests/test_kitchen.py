"""The embedded kitchen, driven only by the paper's action strings: whole tasks, every
AI2THOR rule with its failure message, perception-only observations, legal actions and
the seeded shuffle."""

from __future__ import annotations

import copy
import re

import pytest

from cogagent.sim import catalog
from cogagent.sim.goals import check_goal
from cogagent.sim.kitchen import KitchenSim
from cogagent.sim.scene_file import Scene, load_scene, parse_scene
from cogagent.sim.types import GRIPPER, VISIBILITY_M, Observation, StepResult, distance

SCENES = ("train_kitchen", "test_kitchen")


# ------------------------------------------------------------------ helpers
def obj_id(scene: str | Scene, type_: str) -> str:
    """The first object of a type in the kitchen file (ids are looked up, not typed)."""
    sc = load_scene(scene) if isinstance(scene, str) else scene
    return next(o.id for o in sc.objects if o.type == type_)


def rec_id(scene: str | Scene, type_: str) -> str:
    sc = load_scene(scene) if isinstance(scene, str) else scene
    return next(r.id for r in sc.receptacles if r.type == type_)


def parent_of(scene: str, oid: str) -> str:
    return next(o.parent for o in load_scene(scene).objects if o.id == oid)


def ok(env: KitchenSim, action: str) -> StepResult:
    res = env.step(action)
    assert res.success, f"{action!r} failed: {res.error}"
    assert res.error == ""
    return res


def go(env: KitchenSim, rid: str) -> Observation:
    """Move to a receptacle unless the robot already stands there."""
    return env.observe() if env.location == rid else ok(env, f"move to {rid}").observation


def snapshot(env: KitchenSim) -> tuple[object, Observation, list[str]]:
    return env.world_state(), env.observe(), env.legal_actions()


def fails(env: KitchenSim, action: str, message: str) -> StepResult:
    """The action fails with an error matching `message` and changes nothing."""
    before = snapshot(env)
    legal = before[2]
    res = env.step(action)
    assert not res.success, f"{action!r} unexpectedly succeeded"
    assert re.search(message, res.error), f"{action!r}: error {res.error!r} !~ {message!r}"
    assert snapshot(env) == before, f"{action!r} failed but changed the world"
    assert res.observation == before[1]
    assert action not in legal
    return res


def visible_ids(obs: Observation) -> set[str]:
    return {o.id for o in obs.objects}


def explore_for(env: KitchenSim, type_: str) -> str:
    """Find an object of a type the way an agent must: visit each receptacle, opening
    what is closed, until it is in view. Uses only observations."""
    obs = env.observe()
    for r in obs.receptacles:
        hit = next((o.id for o in obs.objects if o.type == type_), None)
        if hit:
            return hit
        if env.location != r.id:
            obs = ok(env, f"move to {r.id}").observation
        view = obs.receptacle(r.id)
        assert view is not None and view.visible
        if view.openable and not view.is_open:
            obs = ok(env, f"open {r.id}").observation
    hit = next((o.id for o in obs.objects if o.type == type_), None)
    assert hit, f"no {type_} found anywhere"
    return hit


def where_is(obs: Observation, oid: str) -> str:
    view = obs.object(oid)
    assert view is not None, f"{oid} is not in view"
    return view.parent


def mini_scene(**overrides: object) -> Scene:
    """A tiny kitchen for distance rules: a counter exactly 1.6 m and one 1.61 m away."""
    data: dict = {
        "name": "mini",
        "robot_start": [0.0, 0.9, 0.0],
        "receptacles": [
            {"id": "CounterTop_00000001", "type": "CounterTop", "position": [1.6, 0.9, 0.0]},
            {"id": "CounterTop_00000002", "type": "CounterTop", "position": [0.0, 0.9, -1.61]},
            {"id": "Fridge_00000003", "type": "Fridge", "position": [-1.0, 0.9, 0.0]},
        ],
        "objects": [
            {"id": "Apple_00000004", "type": "Apple", "in": "CounterTop_00000001"},
            {"id": "Tomato_00000005", "type": "Tomato", "in": "CounterTop_00000002"},
            {"id": "Egg_00000006", "type": "Egg", "in": "Fridge_00000003"},
        ],
    }
    data.update(overrides)
    return parse_scene(data, "mini.json")


# ------------------------------------------------------------------ whole tasks
@pytest.mark.parametrize("scene", SCENES)
def test_whole_slice_task_by_action_strings(scene: str) -> None:
    env = KitchenSim()
    env.reset(scene)
    start = env.world_state()
    assert not check_goal("find a/an apple", start, env.world_state()).success

    # find the apple
    apple = explore_for(env, "Apple")
    assert check_goal("find a/an apple", start, env.world_state()).success
    assert env.observe().object(apple) is not None

    # put it on a countertop
    ok(env, f"pick up {apple}")
    assert env.observe().gripper == apple
    assert where_is(env.observe(), apple) == GRIPPER
    counter = rec_id(scene, "CounterTop")
    ok(env, f"move to {counter}")
    ok(env, f"put {apple} on {counter}")
    assert env.observe().gripper is None
    assert where_is(env.observe(), apple) == counter
    assert check_goal("pick and place a/an apple in/on a/an countertop", start,
                      env.world_state()).success

    # find the knife (the search leaves the robot elsewhere), come back, slice
    knife = explore_for(env, "Knife")
    ok(env, f"pick up {knife}")
    assert not check_goal("slice a/an apple", start, env.world_state()).success
    go(env, counter)
    res = ok(env, f"slice {apple}")
    view = res.observation.object(apple)
    assert view is not None and view.is_sliced and not view.pickupable
    slices = [o for o in res.observation.objects if o.type == "AppleSliced"]
    assert slices and all(o.parent == counter for o in slices)
    assert all(re.fullmatch(r"AppleSliced_[0-9a-f]{8}", o.id) for o in slices)
    assert check_goal("slice a/an apple", start, env.world_state()).success
    assert res.observation.gripper == knife


@pytest.mark.parametrize("scene", SCENES)
def test_whole_clear_the_countertops_task(scene: str) -> None:
    env = KitchenSim()
    obs = env.reset(scene, seed=3, options={"countertop_objects": 3})
    start = env.world_state()
    assert check_goal("clear the countertops", start, start).total == 3
    counters = [r.id for r in obs.receptacles if r.type == "CounterTop"]
    moved = 0
    for counter in counters:
        obs = ok(env, f"move to {counter}").observation
        view = obs.receptacle(counter)
        assert view is not None and view.contents is not None
        for oid in view.contents:
            ok(env, f"pick up {oid}")
            # store it in the nearest cabinet that takes it: legal_actions says which
            cabinet = min((r for r in obs.receptacles if r.type == "Cabinet"),
                          key=lambda r: r.distance)
            obs = ok(env, f"move to {cabinet.id}").observation
            if not obs.receptacle(cabinet.id).is_open:
                ok(env, f"open {cabinet.id}")
            put = f"put {oid} in {cabinet.id}"
            assert put in env.legal_actions()
            ok(env, put)
            ok(env, f"close {cabinet.id}")
            moved += 1
            result = check_goal("clear the countertops", start, env.world_state())
            assert (result.achieved, result.total) == (moved, 3)
            obs = ok(env, f"move to {counter}").observation
    assert moved == 3
    assert check_goal("clear the countertops", start, env.world_state()).success


# ------------------------------------------------------------------ the rules
def test_gripper_holds_one_object(env: KitchenSim) -> None:
    apple = obj_id("test_kitchen", "Apple")
    plate = obj_id("test_kitchen", "Plate")
    table = parent_of("test_kitchen", apple)
    assert parent_of("test_kitchen", plate) == table
    ok(env, f"move to {table}")
    ok(env, f"pick up {apple}")
    fails(env, f"pick up {plate}", rf"^gripper is not empty: it holds {apple}$")
    fails(env, f"pick up {apple}", "already in the gripper")
    ok(env, f"put {apple} on {table}")
    ok(env, f"pick up {plate}")


def test_slicing_needs_a_knife_in_the_gripper(env: KitchenSim) -> None:
    apple = obj_id("test_kitchen", "Apple")
    plate = obj_id("test_kitchen", "Plate")
    table = parent_of("test_kitchen", apple)
    ok(env, f"move to {table}")
    fails(env, f"slice {apple}", f"^a knife must be in the gripper to slice {apple}$")
    ok(env, f"pick up {plate}")
    fails(env, f"slice {apple}", "knife must be in the gripper")


def test_butter_knife_slices_too_and_egg_cracks(env: KitchenSim) -> None:
    bk = obj_id("test_kitchen", "ButterKnife")
    egg = obj_id("test_kitchen", "Egg")
    ok(env, f"move to {parent_of('test_kitchen', bk)}")
    ok(env, f"open {parent_of('test_kitchen', bk)}")
    ok(env, f"pick up {bk}")
    fridge = parent_of("test_kitchen", egg)
    ok(env, f"move to {fridge}")
    ok(env, f"open {fridge}")
    obs = ok(env, f"slice {egg}").observation
    assert [o.type for o in obs.objects if o.parent == fridge and o.type == "EggCracked"] == [
        "EggCracked"
    ]
    fails(env, f"slice {egg}", f"^{egg} is already sliced$")


def test_not_visible_beyond_1_6_m() -> None:
    env = KitchenSim()
    obs = env.reset(mini_scene())
    near, far = "CounterTop_00000001", "CounterTop_00000002"
    assert distance(obs.position, obs.receptacle(near).position) == pytest.approx(VISIBILITY_M)
    assert obs.receptacle(near).visible and not obs.receptacle(far).visible
    assert visible_ids(obs) == {"Apple_00000004"}
    assert obs.receptacle(near).contents == ("Apple_00000004",)
    assert obs.receptacle(far).contents is None
    fails(env, "pick up Tomato_00000005", r"^Tomato_00000005 is not visible from here")
    ok(env, "pick up Apple_00000004")
    fails(env, f"put Apple_00000004 on {far}", rf"^{far} is not visible from here")
    ok(env, f"move to {far}")
    assert visible_ids(env.observe()) == {"Tomato_00000005", "Apple_00000004"}


def test_far_receptacle_cannot_be_opened(env: KitchenSim) -> None:
    fridge = rec_id("test_kitchen", "Fridge")
    assert not env.observe().receptacle(fridge).visible
    fails(env, f"open {fridge}", f"^{fridge} is not visible from here")


def test_closed_receptacle_hides_contents_and_blocks_taking(env: KitchenSim) -> None:
    tomato = obj_id("test_kitchen", "Tomato")
    fridge = parent_of("test_kitchen", tomato)
    obs = ok(env, f"move to {fridge}").observation
    view = obs.receptacle(fridge)
    assert view.visible and view.is_open is False and view.contents is None
    assert tomato not in visible_ids(obs)
    fails(env, f"pick up {tomato}", f"^{tomato} is not visible: {fridge} is closed$")
    obs = ok(env, f"open {fridge}").observation
    assert obs.receptacle(fridge).is_open is True
    assert tomato in obs.receptacle(fridge).contents
    assert tomato in visible_ids(obs)
    ok(env, f"pick up {tomato}")
    ok(env, f"close {fridge}")
    fails(env, f"put {tomato} in {fridge}", f"^{fridge} is closed$")
    ok(env, f"open {fridge}")
    ok(env, f"put {tomato} in {fridge}")
    obs = ok(env, f"close {fridge}").observation
    assert tomato not in visible_ids(obs) and obs.receptacle(fridge).contents is None


def test_not_openable_pickupable_sliceable_toggleable(env: KitchenSim) -> None:
    faucet = obj_id("test_kitchen", "Faucet")
    sink = parent_of("test_kitchen", faucet)
    mug = obj_id("test_kitchen", "Mug")
    assert parent_of("test_kitchen", mug) == sink
    ok(env, f"move to {sink}")
    fails(env, f"open {sink}", f"^{sink} is not openable$")
    fails(env, f"open {mug}", f"^{mug} is not openable$")
    fails(env, f"pick up {faucet}", f"^{faucet} is not pickupable$")
    fails(env, f"slice {mug}", f"^{mug} is not sliceable$")
    fails(env, f"toggle on {mug}", f"^{mug} is not toggleable$")
    fails(env, f"pick up {sink}", f"^{sink} is a receptacle")
    fails(env, f"toggle on {sink}", f"^{sink} is a receptacle")


def test_already_open_closed_on_off(env: KitchenSim) -> None:
    fridge = rec_id("test_kitchen", "Fridge")
    faucet = obj_id("test_kitchen", "Faucet")
    ok(env, f"move to {fridge}")
    fails(env, f"close {fridge}", f"^{fridge} is already closed$")
    ok(env, f"open {fridge}")
    fails(env, f"open {fridge}", f"^{fridge} is already open$")
    ok(env, f"move to {parent_of('test_kitchen', faucet)}")
    fails(env, f"toggle off {faucet}", f"^{faucet} is already off$")
    obs = ok(env, f"toggle on {faucet}").observation
    assert obs.object(faucet).is_toggled
    fails(env, f"toggle on {faucet}", f"^{faucet} is already on$")
    ok(env, f"toggle off {faucet}")


def test_openable_object_kettle(env: KitchenSim) -> None:
    kettle = obj_id("test_kitchen", "Kettle")
    ok(env, f"move to {parent_of('test_kitchen', kettle)}")
    fails(env, f"close {kettle}", "already closed")
    assert ok(env, f"open {kettle}").observation.object(kettle).is_open


def test_receptacle_refuses_an_object_type() -> None:
    env = KitchenSim()
    env.reset("train_kitchen")
    pan = obj_id("train_kitchen", "Pan")
    burner = parent_of("train_kitchen", pan)
    drawer = min(
        (r for r in env.observe().receptacles if r.type == "Drawer"),
        key=lambda r: distance(r.position, env.observe().receptacle(burner).position),
    )
    ok(env, f"move to {burner}")
    assert env.observe().receptacle(drawer.id).visible
    ok(env, f"pick up {pan}")
    ok(env, f"open {drawer.id}")
    fails(env, f"put {pan} in {drawer.id}",
          f"^{drawer.id} cannot hold {pan}: no valid position to place a Pan in a Drawer$")
    ok(env, f"put {pan} on {burner}")
    apple = obj_id("train_kitchen", "Apple")
    fridge = parent_of("train_kitchen", apple)
    ok(env, f"move to {fridge}")
    ok(env, f"open {fridge}")
    ok(env, f"pick up {apple}")
    ok(env, f"move to {burner}")
    fails(env, f"put {apple} on {burner}", "no valid position to place a Apple in a StoveBurner")
    ok(env, f"put {apple} in {pan}")  # a Pan takes food, and the apple now sits in it
    assert where_is(env.observe(), apple) == pan


def test_put_rules(env: KitchenSim) -> None:
    apple = obj_id("test_kitchen", "Apple")
    plate = obj_id("test_kitchen", "Plate")
    table = parent_of("test_kitchen", apple)
    ok(env, f"move to {table}")
    fails(env, f"put {apple} on {table}", "^gripper is empty$")
    ok(env, f"pick up {plate}")
    fails(env, f"put {apple} on {table}", f"^{apple} is not in the gripper$")
    fails(env, f"put {plate} on {plate}", "cannot put .* into itself")
    fails(env, f"put {plate} on {apple}", f"^{apple} is not a receptacle$")
    ok(env, f"put {plate} on {table}")
    ok(env, f"pick up {apple}")
    ok(env, f"put {apple} on {plate}")
    # carrying the plate carries the apple on it
    ok(env, f"pick up {plate}")
    obs = env.observe()
    assert obs.object(plate).contents == (apple,) and obs.object(apple).parent == plate
    counter = rec_id("test_kitchen", "CounterTop")
    obs = ok(env, f"move to {counter}").observation
    assert apple in visible_ids(obs)
    assert env.world_state().top(apple) == GRIPPER


def test_move_rules(env: KitchenSim) -> None:
    apple = obj_id("test_kitchen", "Apple")
    counter = rec_id("test_kitchen", "CounterTop")
    fails(env, f"move to {apple}", f"^{apple} is not a receptacle the robot can move to$")
    obs = ok(env, f"move to {counter}").observation
    assert obs.location == counter
    assert obs.position == obs.receptacle(counter).position
    assert obs.receptacle(counter).distance == 0.0
    fails(env, f"move to {counter}", f"^robot is already at {counter}$")


@pytest.mark.parametrize(
    "action",
    ["", "   ", "fly to the moon", "pick up", "open", "put Apple_41b9df74",
     "put Apple_41b9df74 under CounterTop_1e730913", "slice  ", "toggle Faucet_46d71496",
     "move to", "open the fridge", "pick up Äpfel_1", "motor action:", "PICK UP Apple_41b9df74",
     "move to CounterTop_1e730913 now", "\x00", "pick up 123"],
)
def test_unparseable_action_is_an_error_not_an_exception(env: KitchenSim, action: str) -> None:
    fails(env, action, "^cannot parse action .*; expected one of: move to <receptacle>")


@pytest.mark.parametrize(
    "action",
    ["pick up Apple_00000000", "move to Fridge_deadbeef", "open Cabinet_00000000",
     "slice Tomato_12345678", "toggle on Faucet_00000000",
     "put Apple_41b9df74 on CounterTop_00000000"],
)
def test_unknown_id_is_an_error(env: KitchenSim, action: str) -> None:
    fails(env, action, r"^unknown object id '\w+': there is no such object in this kitchen$")


def test_motor_action_prefix_is_accepted(env: KitchenSim) -> None:
    counter = rec_id("test_kitchen", "CounterTop")
    assert env.step(f"motor action: move to {counter}").success
    assert env.location == counter


def test_step_before_reset_is_a_programming_error() -> None:
    with pytest.raises(RuntimeError, match="reset"):
        KitchenSim().step("move to CounterTop_1e730913")
    assert KitchenSim().legal_actions() == []


# ------------------------------------------------------------------ perception
@pytest.mark.parametrize("scene", SCENES)
def test_observation_is_perception_only(scene: str) -> None:
    """Receptacle names and positions are known from the start; contents and objects only
    within 1.6 m and not shut away. Checked against the kitchen file, at every place."""
    sc = load_scene(scene)
    env = KitchenSim()
    obs = env.reset(scene)
    assert obs.location is None and obs.gripper is None and obs.position == sc.robot_start
    assert {(r.id, r.type, r.position) for r in obs.receptacles} == {
        (r.id, r.type, r.position) for r in sc.receptacles
    }
    pos = {r.id: r.position for r in sc.receptacles}
    openable = {r.id for r in sc.receptacles if catalog.RECEPTACLE_TYPES[r.type]}
    for place in [None, *pos]:
        if place is not None:
            obs = ok(env, f"move to {place}").observation
        near = {rid for rid, p in pos.items() if distance(obs.position, p) <= VISIBILITY_M}
        for r in obs.receptacles:
            assert r.visible == (r.id in near)
            assert r.distance == pytest.approx(distance(obs.position, r.position), abs=0.01)
            if r.id not in near:
                assert r.contents is None and r.is_open is None
            elif r.id in openable:
                assert r.is_open is False and r.contents is None  # all start closed
            else:
                assert r.is_open is None
                assert set(r.contents) == {o.id for o in sc.objects if o.parent == r.id}
        expected = {o.id for o in sc.objects if o.parent in near - openable}
        assert visible_ids(obs) == expected
        assert env.world_state().visible == expected
    obs.to_dict()  # plain data


def test_observation_serialises_to_plain_json(env: KitchenSim) -> None:
    import json

    counter = rec_id("test_kitchen", "CounterTop")
    d = ok(env, f"move to {counter}").observation.to_dict()
    assert set(d) == {"location", "position", "gripper", "receptacles", "objects"}
    json.dumps(d)


# ------------------------------------------------------------------ legal actions
def _all_candidates(env: KitchenSim) -> list[str]:
    ids = sorted(env._rec_type) + sorted(env._objs)
    out = []
    for i in ids:
        out += [f"move to {i}", f"open {i}", f"close {i}", f"pick up {i}", f"slice {i}",
                f"toggle on {i}", f"toggle off {i}"]
    held = [env.gripper] if env.gripper else []
    for t in held + [obj_id("test_kitchen", "Mug")]:
        for r in ids:
            out += [f"put {t} in {r}", f"put {t} on {r}"]
    return out


def _states() -> list[tuple[str, KitchenSim]]:
    env = KitchenSim()
    env.reset("test_kitchen")
    out = [("start", copy.deepcopy(env))]
    apple = obj_id("test_kitchen", "Apple")
    knife = obj_id("test_kitchen", "Knife")
    fridge = rec_id("test_kitchen", "Fridge")
    for action, label in [
        (f"move to {parent_of('test_kitchen', apple)}", "at table"),
        (f"pick up {apple}", "holding apple"),
        (f"move to {fridge}", "at fridge"),
        (f"open {fridge}", "fridge open"),
        (f"move to {parent_of('test_kitchen', knife)}", None),
        (f"put {apple} on {parent_of('test_kitchen', knife)}", None),
        (f"pick up {knife}", "holding knife"),
        (f"slice {apple}", "sliced"),
    ]:
        ok(env, action)
        if label:
            out.append((label, copy.deepcopy(env)))
    return out


@pytest.mark.parametrize("label,state", _states(), ids=lambda x: x if isinstance(x, str) else "")
def test_legal_actions_are_exactly_the_ones_that_succeed(label: str, state: KitchenSim) -> None:
    legal = state.legal_actions()
    assert legal and len(legal) == len(set(legal))
    obs = state.observe()
    seen = {r.id for r in obs.receptacles if r.visible} | visible_ids(obs)
    succeeded = set()
    for action in _all_candidates(state):
        trial = copy.deepcopy(state)
        if trial.step(action).success:
            succeeded.add(action)
    # put X in/on Y: either preposition works; legal_actions names the natural one
    canonical = {a.replace(" on ", " in ") if a.startswith("put ") else a for a in succeeded}
    assert {a.replace(" on ", " in ") if a.startswith("put ") else a for a in legal} == canonical
    for action in legal:
        assert copy.deepcopy(state).step(action).success
        if not action.startswith("move to "):
            assert set(action.split()) & seen, f"{action} names something not perceived"


def test_legal_actions_are_forgotten_after_every_step_and_reset() -> None:
    """legal_actions() is remembered per state: after each step (failed ones too) and each
    reset it equals a fresh computation, in the same order, and a caller's edits to the
    list it returned do not reach the next caller."""
    env = KitchenSim()
    env.reset("test_kitchen")
    apple = obj_id("test_kitchen", "Apple")
    fridge = rec_id("test_kitchen", "Fridge")

    def check() -> None:
        first = env.legal_actions()
        assert first == env._compute_legal_actions()
        first.clear()
        assert env.legal_actions() == env._compute_legal_actions() != []

    check()
    for action in [f"move to {parent_of('test_kitchen', apple)}", f"pick up {apple}",
                   f"pick up {apple}", f"move to {fridge}", f"open {fridge}",
                   f"put {apple} in {fridge}", f"close {fridge}", "fly away"]:
        env.step(action)
        check()
    for seed in (None, 3, 4):
        env.reset("test_kitchen", seed, options={"countertop_objects": 4})
        check()


def _crowded_kitchen() -> Scene:
    """The testing kitchen with 120 more apples on its countertops: a move shows or hides
    dozens of things at once."""
    import json

    from cogagent.sim.scene_file import shipped_scenes

    data = json.loads(shipped_scenes()["test_kitchen"].read_text())
    counters = [r["id"] for r in data["receptacles"] if r["type"] == "CounterTop"]
    data["objects"] += [{"id": f"Apple_{0x10000000 + i:08x}", "type": "Apple",
                         "in": counters[i % len(counters)]} for i in range(120)]
    return parse_scene(data)


@pytest.mark.parametrize("scene", ["test_kitchen", "train_kitchen", "home_kitchen", "crowded"])
def test_kept_up_to_date_listing_equals_a_listing_from_scratch(scene: str) -> None:
    """legal_actions() is kept up to date step by step (what the robot's move shows and
    hides, one object moved, sliced, toggled, opened); after random walks through every
    shipped kitchen (nested objects and twins included) and a crowded one, with failed
    steps and with steps between which nobody asked, it equals the listing from scratch,
    in the same order."""
    import random

    verbs = set()
    for seed in (1, 2, 3):
        rng = random.Random(seed)
        env = KitchenSim()
        if scene == "crowded":  # no shuffle: the apples stay on the countertops
            env.reset(_crowded_kitchen())
        else:
            env.reset(scene, seed, options={"nesting": True, "twins": 1})
        for _ in range(300):
            legal = env._compute_legal_actions()
            if rng.random() < 0.7:
                assert env.legal_actions() == legal
                assert env._vis == env.world_state().visible
                assert {(p, o) for p, kids in env._children.items() for o in kids} == {
                    (o.parent, o.id) for o in env._objs.values()}  # what _contents reads
            if rng.random() < 0.1:  # one that fails: the state stays, the listing too
                action = rng.choice(_all_candidates(env))
            else:  # moves are most of the legal actions: take the others more often
                others = [a for a in legal if not a.startswith("move to ")]
                action = rng.choice(others if others and rng.random() < 0.6 else legal)
            if env.step(action).success:
                verbs.add(action.split()[0])
        assert env.legal_actions() == env._compute_legal_actions()
    assert verbs == {"move", "open", "close", "pick", "put", "slice", "toggle"}


def _assert_indexes_as_from_scratch(k) -> None:
    """What the knowledge keeps up to date step by step (objects by place and type, the
    state key's parts) and what a decision reads from it (objects nearest first, of a
    type) equal what is computed anew."""
    from cogagent.knowledge.environment import _Index
    from cogagent.knowledge.world import WorldKnowledge
    from cogagent.productions.base import Situation
    from cogagent.sim.catalog import normalize_type

    assert k.state_key() == k.state_key_from_scratch()
    assert k._indexed() == _Index.of(k)
    s = Situation("t", k, WorldKnowledge())

    def far(o: str) -> float:
        place = k.objects[o].location
        return round(k.distance_to(o if place in (None, GRIPPER) else place), 3)
    nearest = sorted(k.objects, key=lambda o: (far(o), o))
    assert s.objects_by_distance == nearest
    for t in {normalize_type(o.type) for o in k.objects.values()}:
        assert s.objects_of_type(t) == [
            o for o in nearest if normalize_type(k.objects[o].type) == t]


@pytest.mark.parametrize("scene", ["test_kitchen", "train_kitchen", "home_kitchen", "crowded"])
def test_kept_observation_equals_an_observation_from_scratch(scene: str) -> None:
    """observe() keeps each object's view until a step changes it (its own state, what
    lies in it, where it lies); after every step
    of random walks through every shipped kitchen (nested objects and twins included)
    and a crowded one, failed steps, repeated observations, look-ahead copies and
    listings asked or not included, it equals an observation made from scratch. The
    knowledge taken in from it (which skips the views it took in last time) is the
    knowledge taken in from the observations made from scratch."""
    import random

    from cogagent.knowledge.environment import EnvironmentKnowledge, knowledge_to_dict

    verbs = set()
    for seed in (1, 2, 3):
        rng = random.Random(seed)
        env = KitchenSim()
        if scene == "crowded":  # no shuffle: the apples stay on the countertops
            obs = env.reset(_crowded_kitchen())
        else:
            obs = env.reset(scene, seed, options={"nesting": True, "twins": 1})
        kept, fresh = EnvironmentKnowledge(), EnvironmentKnowledge()
        for _ in range(300):
            assert obs == env._compute_observation()
            kept.update(obs)
            fresh._applied, fresh._shown = {}, None  # as if new: all hidden, every view taken in
            fresh.update(env._compute_observation())
            assert knowledge_to_dict(kept) == knowledge_to_dict(fresh)
            assert {o.id for o in kept.objects.values() if o.visible} == {
                v.id for v in obs.objects}
            for k in (kept, fresh):
                _assert_indexes_as_from_scratch(k)
            if rng.random() < 0.2:
                assert env.observe() == obs
            if rng.random() < 0.05:
                env, kept = copy.deepcopy(env), copy.deepcopy(kept)
            legal = env.legal_actions() if rng.random() < 0.5 else env._compute_legal_actions()
            if rng.random() < 0.1:  # one that fails: the state stays, the observation too
                action = rng.choice(_all_candidates(env))
            else:  # moves are most of the legal actions: take the others more often
                others = [a for a in legal if not a.startswith("move to ")]
                action = rng.choice(others if others and rng.random() < 0.6 else legal)
            res = env.step(action)
            obs = res.observation
            if res.success:
                verbs.add(action.split()[0])
        assert obs == env._compute_observation()
    assert verbs == {"move", "open", "close", "pick", "put", "slice", "toggle"}

def test_a_move_remakes_no_view() -> None:
    """A view carries no distance, so a move leaves every view of what stays in view the
    very view it was (with ~5,000 things in view a move re-makes and the knowledge
    re-reads none of them), and the knowledge still gives each thing's distance from
    where the robot now stands."""
    from cogagent.knowledge.environment import EnvironmentKnowledge

    env = KitchenSim()
    obs = env.reset(_crowded_kitchen())
    k = EnvironmentKnowledge()
    k.update(obs)
    moves = [a for a in env.legal_actions() if a.startswith("move to ")]
    kept = 0
    for action in moves[:8]:
        before = {v.id: v for v in obs.objects}
        far = {v.id: k.distance_to(v.id) for v in obs.objects}
        obs = env.step(action).observation
        stayed = [v for v in obs.objects if v.id in before]
        assert all(v is before[v.id] for v in stayed)
        k.update(obs)
        kept += sum(k.distance_to(v.id) != far[v.id] for v in stayed)
        for v in obs.objects:
            if v.parent in k.receptacles:
                assert k.distance_to(v.id) == pytest.approx(
                    distance(obs.position, obs.receptacle(v.parent).position))
    assert kept > 20  # views kept by moves that changed how far they are


# ------------------------------------------------------------------ seeded shuffle
def _placement(scene: str, seed: int | None, **kw: int) -> dict[str, str]:
    env = KitchenSim()
    env.reset(scene, seed, options=kw)
    return {oid: parent for oid, (_, parent, _) in env.world_state().objects.items()}


@pytest.mark.parametrize("scene", SCENES)
def test_same_seed_same_world_different_seeds_differ(scene: str) -> None:
    assert _placement(scene, 7) == _placement(scene, 7)
    worlds = {tuple(sorted(_placement(scene, s).items())) for s in range(5)}
    assert len(worlds) == 5
    as_written = {o.id: o.parent for o in load_scene(scene).objects}
    assert _placement(scene, None) == as_written
    assert _placement(scene, 7) != as_written


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("seed", range(6))
def test_shuffle_obeys_placement_rules(scene: str, seed: int) -> None:
    sc = load_scene(scene)
    rtype = {r.id: r.type for r in sc.receptacles}
    fixed = {o.id: o.parent for o in sc.objects if not catalog.OBJECT_TYPES[o.type].pickupable}
    placement = _placement(scene, seed)
    assert placement.keys() - fixed  # things that were shuffled, to check
    for oid, parent in placement.items():
        otype = catalog.type_of(oid)
        if oid in fixed:
            assert parent == fixed[oid]  # faucets and knobs do not move
        else:
            assert rtype[parent] in catalog.SPAWN[otype] and catalog.accepts(rtype[parent], otype)


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("n", [0, 1, 3, 5])
def test_countertop_objects_puts_exactly_n_on_countertops(scene: str, n: int) -> None:
    sc = load_scene(scene)
    counters = {r.id for r in sc.receptacles if r.type == "CounterTop"}
    for seed in (0, 1, 2):
        on = [o for o, p in _placement(scene, seed, countertop_objects=n).items() if p in counters]
        assert len(on) == n
    assert _placement(scene, 4, countertop_objects=n) == _placement(scene, 4, countertop_objects=n)


def test_countertop_objects_too_many_is_refused() -> None:
    env = KitchenSim()
    with pytest.raises(ValueError, match="can start on the countertops"):
        env.reset("test_kitchen", 0, options={"countertop_objects": 1000})


def test_reset_restores_the_kitchen(env: KitchenSim) -> None:
    first = env.world_state()
    counter = rec_id("test_kitchen", "CounterTop")
    ok(env, f"move to {counter}")
    env.reset("test_kitchen")
    assert env.world_state() == first
    assert env.observe().location is None


def test_twins_and_nesting_are_decided_by_the_seed() -> None:
    """Reset options of the protocol's shuffles: a twin (a second thing of a type the
    kitchen has, its own id) and objects inside containers; the same seed, the same world;
    without the options, the world of the seed alone."""
    env = KitchenSim()
    env.reset("test_kitchen", 3)
    plain = env.world_state().objects
    opts = {"nesting": True, "twins": 1, "countertop_objects": 5}
    worlds = []
    for seed in range(6):
        env.reset("test_kitchen", seed, options=opts)
        worlds.append(env.world_state())
    env.reset("test_kitchen", 3, options=opts)
    assert env.world_state().objects == worlds[3].objects
    env.reset("test_kitchen", 3)
    assert env.world_state().objects == plain
    nested = 0
    for w in worlds:
        extra = set(w.objects) - set(plain)
        assert len(extra) == 1
        twin = extra.pop()
        assert sum(t == w.objects[twin][0] for t, _, _ in w.objects.values()) == 2
        on_counter = [o for o in w.objects if w.receptacles.get(w.top(o)) == "CounterTop"]
        assert len(on_counter) == 5
        for _oid, (otype, parent, _) in w.objects.items():
            if parent in w.objects:
                nested += 1
                assert catalog.accepts(w.objects[parent][0], otype)
    assert nested >= len(worlds)  # about a third of the small objects fit somewhere
    assert any(w.receptacles.get(w.top(t)) == "CounterTop" for w in worlds
               for t in set(w.objects) - set(plain))


def test_an_unknown_reset_option_is_an_error() -> None:
    with pytest.raises(ValueError, match="unknown reset option 'twin'"):
        KitchenSim().reset("test_kitchen", 0, options={"twin": 1})
