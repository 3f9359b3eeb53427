"""Kitchen files: malformed ones are rejected naming the file, the field and the problem;
the two shipped kitchens are valid, different from each other, and solvable."""

from __future__ import annotations

import copy
import json
from collections import Counter
from pathlib import Path
from typing import Any

import pytest

from cogagent.sim import catalog
from cogagent.sim.kitchen import KitchenSim
from cogagent.sim.scene_file import (
    SceneError,
    load_scene,
    load_scene_file,
    parse_scene,
    shipped_scenes,
)

BASE: dict[str, Any] = {
    "name": "tiny",
    "description": "a test kitchen",
    "robot_start": [1.0, 0.9, 1.0],
    "receptacles": [
        {"id": "CounterTop_00000001", "type": "CounterTop", "position": [0.0, 0.9, 0.0]},
        {"id": "Fridge_00000002", "type": "Fridge", "position": [2.0, 0.9, 0.0]},
        {"id": "StoveBurner_00000003", "type": "StoveBurner", "position": [4.0, 0.9, 0.0]},
    ],
    "objects": [
        {"id": "Apple_00000004", "type": "Apple", "in": "Fridge_00000002"},
        {"id": "Bowl_00000005", "type": "Bowl", "in": "CounterTop_00000001"},
        {"id": "Egg_00000006", "type": "Egg", "in": "Bowl_00000005"},
        {"id": "Faucet_00000007", "type": "Faucet", "in": "CounterTop_00000001",
         "isToggled": True},
        {"id": "Kettle_00000008", "type": "Kettle", "in": "StoveBurner_00000003",
         "isOpen": True},
    ],
    "open": ["Fridge_00000002"],
}


def write(tmp_path: Path, data: Any, name: str = "kitchen.json") -> Path:
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else json.dumps(data, indent=1))
    return p


def rejected(tmp_path: Path, data: Any, field: str, problem: str) -> str:
    p = write(tmp_path, data)
    with pytest.raises(SceneError) as info:
        load_scene_file(p)
    msg = str(info.value)
    assert msg.startswith(f"{p}: "), msg
    assert field in msg and problem in msg, msg
    return msg


def edited(path: list[Any], value: Any) -> dict[str, Any]:
    """BASE with one field set (value DELETE removes it)."""
    data = copy.deepcopy(BASE)
    node = data
    for key in path[:-1]:
        node = node[key]
    if value is DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


DELETE = object()


def test_the_base_kitchen_is_valid(tmp_path: Path) -> None:
    sc = load_scene_file(write(tmp_path, BASE))
    assert sc.name == "tiny" and sc.robot_start == (1.0, 0.9, 1.0)
    assert [r.id for r in sc.receptacles] == [r["id"] for r in BASE["receptacles"]]
    eggs = [o for o in sc.objects if o.type == "Egg"]
    assert eggs[0].parent == "Bowl_00000005"
    assert sc.open == {"Fridge_00000002"}
    env = KitchenSim()
    obs = env.reset(sc)
    assert obs.receptacle("Fridge_00000002").is_open is True  # 1.41 m away: in view
    assert obs.receptacle("Fridge_00000002").contents == ("Apple_00000004",)
    env.step("move to StoveBurner_00000003")
    kettle = env.observe().object("Kettle_00000008")
    assert kettle.is_open and env.observe().object("Faucet_00000007") is None
    env.step("move to CounterTop_00000001")
    assert env.observe().object("Faucet_00000007").is_toggled


@pytest.mark.parametrize(
    "path,value,field,problem",
    [
        (["receptacles", 1, "type"], "Freezer", "receptacles[1].type",
         "unknown receptacle type 'Freezer'"),
        (["objects", 0, "type"], "Banana", "objects[0].type", "unknown object type 'Banana'"),
        (["receptacles", 0, "id"], "CounterTop_xyz", "receptacles[0].id",
         "id 'CounterTop_xyz' must look like 'CounterTop_1a2b3c4d'"),
        (["objects", 0, "id"], "Tomato_00000004", "objects[0].id",
         "must look like 'Apple_1a2b3c4d'"),
        (["objects", 0, "id"], "Fridge_00000002", "objects[0].id", "must look like"),
        (["objects", 1, "id"], "Bowl_0000005", "objects[1].id", "must look like"),
        (["objects", 0, "id"], "Apple_0000000A", "objects[0].id", "eight hex digits"),
        (["receptacles", 2, "position"], [4.0, 0.9], "receptacles[2].position",
         "must be a list of three numbers"),
        (["receptacles", 2, "position"], ["4", 0.9, 0], "receptacles[2].position",
         "three numbers"),
        (["receptacles", 2, "position"], [True, 0.9, 0], "receptacles[2].position",
         "three numbers"),
        (["receptacles", 2, "position"], [float("nan"), 0.9, 0], "receptacles[2].position",
         "three numbers"),
        (["receptacles", 2, "position"], DELETE, "receptacles[2]", "missing field 'position'"),
        (["robot_start"], "kitchen door", "robot_start", "three numbers"),
        (["objects", 0, "in"], "Cabinet_0000000f", "objects[0].in",
         "'Cabinet_0000000f' is not a receptacle of this kitchen"),
        (["objects", 0, "in"], "Kettle_00000008", "objects[0].in",
         "is not a receptacle of this kitchen"),
        (["objects", 0, "in"], "StoveBurner_00000003", "objects[0].in",
         "'StoveBurner_00000003' cannot hold 'Apple_00000004': a StoveBurner refuses Apple"),
        (["objects", 4, "in"], "Bowl_00000005", "objects[4].in", "a Bowl refuses Kettle"),
        (["objects", 0, "in"], DELETE, "objects[0]", "missing field 'in'"),
        (["objects", 0, "in"], "", "objects[0].in", "must be a non-empty string"),
        (["colour"], "red", "colour", "unknown field"),
        (["receptacles", 0, "size"], 2, "receptacles[0].size", "unknown field"),
        (["objects", 0, "parent"], "Fridge_00000002", "objects[0].parent", "unknown field"),
        (["objects", 0, "isopen"], True, "objects[0].isopen", "unknown field"),
        (["objects", 3, "isToggled"], "yes", "objects[3].isToggled", "must be true or false"),
        (["objects", 0, "isToggled"], True, "objects[0].isToggled", "cannot be toggled"),
        (["objects", 0, "isOpen"], True, "objects[0].isOpen", "cannot be open"),
        (["open"], ["CounterTop_00000001"], "open", "is not an openable receptacle"),
        (["open"], ["Fridge_0000000a"], "open", "is not an openable receptacle"),
        (["open"], "Fridge_00000002", "open", "must be a list of receptacle ids"),
        (["receptacles"], [], "receptacles", "must be a non-empty list"),
        (["receptacles", 1], "Fridge_00000002", "receptacles[1]", "must be an object"),
        (["objects"], {"Apple_00000004": "Fridge_00000002"}, "objects", "must be a list"),
        (["name"], DELETE, "top level", "missing field 'name'"),
        (["description"], 3, "description", "must be a string"),
    ],
)
def test_malformed_kitchen_is_rejected(
    tmp_path: Path, path: list[Any], value: Any, field: str, problem: str
) -> None:
    rejected(tmp_path, edited(path, value), field, problem)


def test_duplicate_id_is_rejected(tmp_path: Path) -> None:
    data = copy.deepcopy(BASE)
    data["objects"].append({"id": "Apple_00000004", "type": "Apple", "in": "Fridge_00000002"})
    rejected(tmp_path, data, "objects[5].id", "duplicate id 'Apple_00000004'")
    data = copy.deepcopy(BASE)
    data["receptacles"].append(dict(data["receptacles"][0]))
    rejected(tmp_path, data, "receptacles[3].id", "duplicate id 'CounterTop_00000001'")


def test_bad_json_names_the_line(tmp_path: Path) -> None:
    text = json.dumps(BASE, indent=1).splitlines()
    bad_line = next(i for i, line in enumerate(text) if '"Freezer"' in line or '"Fridge"' in line)
    text[bad_line] = text[bad_line].rstrip(",")  # drop a comma
    msg = rejected(tmp_path, "\n".join(text), f"line {bad_line + 2}", "not valid JSON")
    assert "delimiter" in msg


def test_top_level_must_be_an_object(tmp_path: Path) -> None:
    rejected(tmp_path, "[1, 2]", "top level", "must be a JSON object")


def test_missing_and_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(SceneError, match="no such kitchen file"):
        load_scene_file(tmp_path / "absent.json")
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(SceneError, match=r"bin\.json: cannot read kitchen file"):
        load_scene_file(tmp_path / "bin.json")


def test_load_scene_by_name_or_path(tmp_path: Path) -> None:
    assert load_scene("test_kitchen").name == "test_kitchen"
    p = write(tmp_path, BASE)
    assert load_scene(str(p)).name == "tiny"
    with pytest.raises(SceneError, match="unknown scene 'moon_kitchen'.*test_kitchen"):
        load_scene("moon_kitchen")


def test_parse_scene_without_a_file_names_the_source() -> None:
    with pytest.raises(SceneError, match="^<scene>: receptacles: must be a non-empty list"):
        parse_scene({"name": "x", "receptacles": []})


# ------------------------------------------------------------------ shipped kitchens
def test_two_shipped_kitchens() -> None:
    assert {"train_kitchen", "test_kitchen"} <= set(shipped_scenes())
    for name in shipped_scenes():
        assert load_scene(name).name == name


def test_shipped_kitchens_differ_in_layout_receptacles_and_objects() -> None:
    train, test = load_scene("train_kitchen"), load_scene("test_kitchen")
    assert Counter(r.type for r in train.receptacles) != Counter(r.type for r in test.receptacles)
    assert len(train.receptacles) != len(test.receptacles)
    assert {r.id for r in train.receptacles}.isdisjoint({r.id for r in test.receptacles})
    assert {o.id for o in train.objects}.isdisjoint({o.id for o in test.objects})
    assert {o.type for o in train.objects} != {o.type for o in test.objects}
    layout = {(r.type, r.position) for r in train.receptacles}
    assert layout != {(r.type, r.position) for r in test.receptacles}
    fridge = {sc.name: next(r.position for r in sc.receptacles if r.type == "Fridge")
              for sc in (train, test)}
    assert fridge["train_kitchen"] != fridge["test_kitchen"]


@pytest.mark.parametrize("name", ["train_kitchen", "test_kitchen", "home_kitchen",
                                  "heldout_kitchen"])
def test_shipped_kitchen_is_solvable(name: str) -> None:
    """Every object can be brought into view by moving to and opening receptacles, a
    knife is there, and nothing is in view at the start (finding takes exploring)."""
    sc = load_scene(name)
    types = Counter(o.type for o in sc.objects)
    assert types["Knife"] + types["ButterKnife"] >= 1
    env = KitchenSim()
    obs = env.reset(sc)
    assert obs.objects == ()
    seen: set[str] = set()
    for r in obs.receptacles:
        env.step(f"move to {r.id}")
        if r.openable:
            assert env.step(f"open {r.id}").success
        seen |= {o.id for o in env.observe().objects}
    assert seen == {o.id for o in sc.objects}


def test_the_third_kitchen_has_what_the_others_lack() -> None:
    """A toaster, a coffee machine, a shelf, things nested in containers, two knives (and
    two mugs); the protocol's targets differ from the testing kitchen's."""
    from cogagent.evaluation.protocol import kitchen_targets

    sc = load_scene("home_kitchen")
    recs = Counter(r.type for r in sc.receptacles)
    assert recs["Toaster"] and recs["CoffeeMachine"] and recs["Shelf"]
    types = Counter(o.type for o in sc.objects)
    assert types["Knife"] >= 2 and types["Mug"] >= 2
    ids = {o.id: o for o in sc.objects}
    nested = {ids[o.parent].type for o in sc.objects if o.parent in ids}
    assert {"Bowl", "Plate", "Mug", "Cup"} <= nested
    tg = kitchen_targets("home_kitchen")
    assert tg.slice == ("Bread", "Egg", "Tomato", "Apple", "Potato")
    assert tg.find_present == ("Mug", "Bowl", "Plate", "SaltShaker")
    assert tg.find_absent == ("Lettuce",)
    assert tg != kitchen_targets("test_kitchen")


HELDOUT = "heldout_kitchen"
"""The decision benchmark's test split's kitchen (benchmarks/make_decisions.py)."""
HELDOUT_MAY_NAME = {"cogagent/sim/scenes/heldout_kitchen.json", "cogagent/sim/scenes/README.md",
                    "benchmarks/make_decisions.py", "benchmarks/data/decisions_test.jsonl",
                    "benchmarks/RESULTS.md", "benchmarks/notes/decision-quality.md"}
"""The only files outside tests/ (and the READMEs) that may name it or its things."""


def test_the_heldout_kitchen_differs_from_every_other_in_layout_ids_and_placement() -> None:
    held = load_scene(HELDOUT)
    recs = Counter(r.type for r in held.receptacles)
    def where(sc):  # what lies in what kind of place (Apple in a Bowl, ...)
        return {(o.type, o.parent.split("_")[0]) for o in sc.objects
                if catalog.OBJECT_TYPES[o.type].pickupable}

    for other in ("train_kitchen", "test_kitchen", "home_kitchen"):
        sc = load_scene(other)
        assert recs != Counter(r.type for r in sc.receptacles), other
        assert len(held.receptacles) != len(sc.receptacles), other
        assert {r.id for r in held.receptacles}.isdisjoint({r.id for r in sc.receptacles})
        assert {o.id for o in held.objects}.isdisjoint({o.id for o in sc.objects}), other
        layout = {(r.type, r.position) for r in sc.receptacles}
        assert layout.isdisjoint({(r.type, r.position) for r in held.receptacles}), other
        assert held.robot_start != sc.robot_start, other
        assert len(where(held) & where(sc)) < len(where(held)) / 2, other


def test_the_heldout_kitchen_is_named_only_by_the_test_split() -> None:
    """Nothing is tuned or trained in it: no code, prompt, model config, rule set or
    other benchmark data names it or any of its things (the bootstrap, the examples, the
    dev split never saw it); only its file, the split and the docs of them do."""
    root = Path(__file__).resolve().parents[1]
    held = load_scene(HELDOUT)
    names = [HELDOUT, *(r.id for r in held.receptacles), *(o.id for o in held.objects)]
    searched = 0
    for top in ("cogagent", "backends", "benchmarks", "examples", "grammars", "models",
                "prompts", "docs"):
        for f in sorted((root / top).rglob("*")):
            rel = f.relative_to(root).as_posix()
            if not f.is_file() or rel in HELDOUT_MAY_NAME or "__pycache__" in rel:
                continue
            text = f.read_bytes().decode("utf-8", "replace")
            searched += 1
            assert not [n for n in names if n in text], rel
    assert searched > 100


def test_testing_kitchen_has_the_six_sliceable_foods() -> None:
    sc = load_scene("test_kitchen")
    sliceable = {o.type for o in sc.objects if catalog.OBJECT_TYPES[o.type].sliceable}
    assert sliceable == {"Apple", "Tomato", "Lettuce", "Potato", "Bread", "Egg"}


def test_shipped_files_use_only_documented_fields() -> None:
    """The README documents every field; the shipped files use nothing else."""
    readme = (Path(load_scene("test_kitchen").path).parent / "README.md").read_text()
    assert shipped_scenes()
    for name, path in shipped_scenes().items():
        data = json.loads(path.read_text())
        keys = set(data)
        for section in ("receptacles", "objects"):
            for entry in data[section]:
                keys |= set(entry)
        for key in keys:
            assert f"`{key}`" in readme, f"{name}: field {key} is not documented"
