"""`cogagent scenes` and `cogagent play`, run as a person would: a subprocess with actions
piped into standard input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from learn_helpers import cli

from cogagent.sim.scene_file import load_scene


def first(scene: str, type_: str) -> tuple[str, str]:
    """(id, where it starts) of the first object of a type in a shipped kitchen."""
    o = next(o for o in load_scene(scene).objects if o.type == type_)
    return o.id, o.parent


def test_play_json_one_object_per_action_and_eof_exits_0() -> None:
    apple, table = first("test_kitchen", "Apple")
    actions = [f"move to {table}", f"pick up {apple}", f"pick up {apple}", "dance", "",
               f"motor action: put {apple} on {table}"]
    out = cli("play", "--scene", "test_kitchen", "--json", stdin="\n".join(actions) + "\n")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert len(lines) == 5  # the blank line is skipped
    records = [json.loads(line) for line in lines]
    for r in records:
        assert set(r) == {"action", "success", "error", "observation"}
    assert [r["action"] for r in records] == [a for a in actions if a]
    assert [r["success"] for r in records] == [True, True, False, False, True]
    assert records[0]["error"] == "" and records[2]["error"] == f"{apple} is already in the gripper"
    assert records[3]["error"].startswith("cannot parse action 'dance'")
    assert records[0]["observation"]["location"] == table
    assert records[1]["observation"]["gripper"] == apple
    assert records[4]["observation"]["gripper"] is None
    seen = {o["id"] for o in records[0]["observation"]["objects"]}
    assert apple in seen


def test_play_text_mode() -> None:
    apple, table = first("test_kitchen", "Apple")
    out = cli("play", "--scene", "test_kitchen", stdin=f"move to {table}\nslice {apple}\n")
    assert out.returncode == 0, out.stderr
    text = out.stdout
    assert text.startswith("location: start position\ngripper: empty\n")
    assert f"move to {table}: ok" in text
    assert f"location: {table}" in text
    assert f"sees {apple} at {table}" in text
    assert f"slice {apple}: failed: a knife must be in the gripper to slice {apple}" in text


def test_play_empty_input_exits_0() -> None:
    out = cli("play", "--scene", "train_kitchen", "--json")
    assert (out.returncode, out.stdout) == (0, "")


def test_play_seed_shuffles_reproducibly() -> None:
    scene = "test_kitchen"
    counters = [r.id for r in load_scene(scene).receptacles]
    stdin = "".join(f"move to {r}\n" for r in counters)

    def seen(seed: str) -> list[list[str]]:
        out = cli("play", "--scene", scene, "--seed", seed, "--json", stdin=stdin)
        assert out.returncode == 0, out.stderr
        return [sorted(o["id"] + "@" + o["parent"] for o in json.loads(x)["observation"]["objects"])
                for x in out.stdout.splitlines()]

    assert seen("5") == seen("5")
    assert seen("5") != seen("6")


@pytest.mark.parametrize("scene,message", [
    ("no_such_kitchen", "unknown scene 'no_such_kitchen'"),
    ("/nonexistent/k.json", "/nonexistent/k.json: no such kitchen file"),
])
def test_play_bad_scene_is_a_clear_error(scene: str, message: str) -> None:
    out = cli("play", "--scene", scene, stdin="move to CounterTop_1e730913\n")
    assert out.returncode != 0
    assert message in out.stderr and "Traceback" not in out.stderr
    assert out.stdout == ""


def test_play_malformed_scene_file_names_the_error(tmp_path: Path) -> None:
    p = tmp_path / "bad.json"
    p.write_text(json.dumps({"name": "bad", "receptacles": [
        {"id": "Fridge_1234567", "type": "Fridge", "position": [0, 0, 0]}]}))
    out = cli("play", "--scene", str(p))
    assert out.returncode != 0
    assert f"{p}: receptacles[0].id: id 'Fridge_1234567' must look like" in out.stderr


def test_scenes_json_lists_both_kitchens() -> None:
    out = cli("scenes", "--json")
    assert out.returncode == 0, out.stderr
    data = {s["name"]: s for s in json.loads(out.stdout)}
    assert {"train_kitchen", "test_kitchen"} <= set(data)
    for name, s in data.items():
        sc = load_scene(name)
        assert [r["id"] for r in s["receptacles"]] == [r.id for r in sc.receptacles]
        assert [(o["id"], o["in"]) for o in s["objects"]] == [(o.id, o.parent) for o in sc.objects]
        assert s["receptacles"] and all(len(r["position"]) == 3 for r in s["receptacles"])


def test_scenes_text() -> None:
    out = cli("scenes")
    assert out.returncode == 0
    sc = load_scene("train_kitchen")
    assert f"train_kitchen: {sc.description}" in out.stdout
    assert f"receptacles ({len(sc.receptacles)})" in out.stdout


def test_scenes_check(tmp_path: Path) -> None:
    good = load_scene("train_kitchen").path
    out = cli("scenes", "--check", good, "--json")
    assert out.returncode == 0, out.stderr
    assert [s["name"] for s in json.loads(out.stdout)] == ["train_kitchen"]
    bad = tmp_path / "bad.json"
    bad.write_text('{"name": "x",\n "receptacles": [}\n')
    out = cli("scenes", "--check", str(bad))
    assert out.returncode != 0
    assert f"{bad}: line 2" in out.stderr and "not valid JSON" in out.stderr


@pytest.mark.parametrize("args", [(), ("scenes",), ("play",)])
def test_help(args: tuple[str, ...]) -> None:
    out = cli(*args, "--help")
    assert out.returncode == 0 and "Usage:" in out.stdout
