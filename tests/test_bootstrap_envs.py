"""`cogagent bootstrap --env` (issue 30, item 1): the learner in any environment adapter.
The example adapter of the README (examples/fridge_env.py), named as `module:Class`, by a
registered name and by an installed package's entry point, bootstraps with a model that
needs no weights (baseline-first) and with a scripted one: the model decides, induction
writes the rules, a family the world cannot pose is reported, the folder resumes from its
checkpoint. TextWorld learns from its games' own tasks; the look-ahead, which needs
copies of the world, is refused where the world cannot be copied."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from cogagent.backends import get_config
from learn_helpers import error_line, invoke
from scripted import ScriptedBackend

from cogagent import api
from cogagent.envs import ENVS, EnvEntry, register_env
from cogagent.learn.bootstrap import BootstrapError

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
ENTRY = "fridge_env:FridgeWorld"
CURRICULUM = ("explore a/an <receptacle>\nfind a/an <object>\nslice a/an <object>\n"
              "clear the countertops\n")
DONE = "special action: 'done'"


@pytest.fixture(autouse=True)
def examples_importable(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLES))


def files(d: Path) -> dict[str, bytes]:
    return {str(f.relative_to(d)): f.read_bytes() for f in sorted(d.rglob("*")) if f.is_file()}


def test_the_example_adapter_keeps_the_environment_contract():
    from fridge_env import FridgeWorld

    from cogagent.sim.checker import check_env

    check_env(FridgeWorld(), "")
    # the README shows its heart verbatim: the docs cannot drift from what is tested
    readme = (EXAMPLES.parent / "README.md").read_text()
    section = readme[readme.index("## Bootstrapping in any environment"):]
    shown = section.split("```python\n", 1)[1].split("```", 1)[0]
    assert "def step(self, action):" in shown
    assert shown in (EXAMPLES / "fridge_env.py").read_text()


def test_the_example_adapter_bootstraps_with_the_model_deciding_and_resumes(tmp_path):
    out = tmp_path / "boot"
    args = ["bootstrap", "--env", ENTRY, "--model", "baseline-first", "--out", str(out),
            "--max-attempts", "3", "--max-steps", "12", "--json"]
    r = invoke(*args)
    assert r.exit_code == 0, r.output
    summary = json.loads(r.output.splitlines()[-1])
    fams = summary["families"]
    assert fams["explore a/an <receptacle>"]["result"] == "learned"
    assert fams["clear the countertops"]["result"] == "learned"
    # no sliceable thing in the fridge world: the family is not posed, and says why
    assert fams["slice a/an <object>"] == {
        "result": "not_posed",
        "why": "the scene has no object to pose 'slice a/an <object>' on (in this "
               "environment)"}
    rules = sorted((out / "rules").glob("*.rule"))
    assert rules and summary["rules"] == len(rules)
    decisions = [json.loads(x) for x in (out / "decisions.jsonl").read_text().splitlines()]
    assert {d["decided_by"] for d in decisions if "decided_by" in d} == {"baseline-first"}
    induced = json.loads((out / "induced.json").read_text())
    assert induced  # the rules were induced from the model's decisions
    state = json.loads((out / "state.json").read_text())
    assert state["settings"]["env"] == ENTRY and state["settings"]["scene"] == ""
    tasks = [e["task"] for e in state["episodes"]]
    assert "explore a/an Fridge_1" in tasks or "explore a/an CounterTop_1" in tasks
    finds = [(e["attempt"], e["task"]) for e in state["episodes"]
             if e["task"].startswith("find")]
    # filled from what the world holds; every third attempt a thing it lacks (quit)
    assert all((t in ("find a/an mug", "find a/an bottle")) == (a % 3 != 0) for a, t in finds)
    # the same command again: resumed from the checkpoint, nothing run twice
    before = files(out)
    r = invoke(*args)
    assert r.exit_code == 0, r.output
    assert json.loads(r.output.splitlines()[-1])["episodes"] == summary["episodes"]
    after = files(out)
    assert json.loads(after.pop("state.json")) == json.loads(before.pop("state.json"))
    assert {k: v for k, v in after.items() if not k.startswith("logs/")} == \
        {k: v for k, v in before.items() if not k.startswith("logs/")}
    # the folder holds this environment's run: another is refused, not mixed in
    r = invoke("bootstrap", "--model", "baseline-first", "--out", str(out), "--max-attempts", "3",
             "--max-steps", "12")
    assert r.exit_code == 1 and "holds a bootstrap with other settings" in error_line(r.output)


def test_a_scripted_model_decides_once_and_the_rule_finishes_the_next_attempt(tmp_path):
    """The learner, unchanged, in the adapter: a model that ends the task at once decides
    the first attempt; the induced rule ends the second with no model call."""
    curriculum = tmp_path / "curriculum.txt"
    curriculum.write_text("clear the countertops\n")
    config = dataclasses.replace(get_config("baseline-first"), id="scripted-done",
                                 backend="scripted")
    model = ScriptedBackend([lambda c: DONE], config=config)
    summary = api.bootstrap(tmp_path / "boot", model=model, env=ENTRY, curriculum=curriculum,
                            goal_rules="", max_attempts=3, max_steps=5).to_dict()
    assert len(model.prompts) == 1  # asked once; a second call would find no reply
    assert summary["families"] == {"clear the countertops": {"result": "learned"}}
    state = json.loads((tmp_path / "boot" / "state.json").read_text())
    assert [(e["ended_by"], e["decisions"]) for e in state["episodes"]] == [("done", 1),
                                                                             ("done", 0)]
    (rule,) = (tmp_path / "boot" / "rules").glob("*.rule")
    assert DONE in rule.read_text()


def test_with_settle_a_family_is_learned_after_that_many_attempts_in_a_row_on_the_rules(
        tmp_path):
    """`settle`: one attempt on the rules alone no longer ends a family's practice; that
    many in a row do, and a family that never gets there is left at its budget."""
    curriculum = tmp_path / "curriculum.txt"
    curriculum.write_text("clear the countertops\n")
    config = dataclasses.replace(get_config("baseline-first"), id="scripted-done",
                                 backend="scripted")

    def run(out, settle, attempts):
        lines: list[str] = []
        model = ScriptedBackend([lambda c: DONE], config=config)
        summary = api.bootstrap(tmp_path / out, model=model, env=ENTRY,
                                curriculum=curriculum, goal_rules="", settle=settle,
                                max_attempts=attempts, max_steps=5,
                                progress=lines.append).to_dict()
        state = json.loads((tmp_path / out / "state.json").read_text())
        return (summary["families"]["clear the countertops"]["result"],
                [e["decisions"] for e in state["episodes"]], lines)
    assert run("two", 2, 5)[:2] == ("learned", [1, 0, 0])
    result, decisions, lines = run("three", 3, 3)
    assert (result, decisions) == ("budget", [1, 0, 0])
    assert any("no 3 attempts in a row finished on the rules alone" in x for x in lines)
    with pytest.raises(BootstrapError, match="settle must be at least 1"):
        api.bootstrap(tmp_path / "none", model="baseline-first", env=ENTRY, settle=0)


def test_settled_run_counts_the_last_attempts_in_a_row_on_the_rules_alone():
    from cogagent.learn.bootstrap import EpisodeRecord, settled_run
    from cogagent.usage import Usage

    def ep(ended_by, decisions):
        return EpisodeRecord(family="f", attempt=1, task="t", ended_by=ended_by, steps=1,
                             usage=Usage(), seconds=0.0, success=None, rules_learned=0,
                             rules_total=0, decisions=decisions)
    assert settled_run([]) == 0
    assert settled_run([ep("done", 0), ep("done", 2), ep("quit", 0), ep("done", 0)]) == 2
    assert settled_run([ep("done", 0), ep("max_steps", 0)]) == 0


def test_a_registered_name_and_an_installed_entry_point_open_the_same_adapter(tmp_path,
                                                                              monkeypatch):
    from fridge_env import FridgeWorld

    from cogagent.envs import open_env

    dist = tmp_path / "site" / "fridge_plugin-1.0.dist-info"  # an installed package
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: fridge-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(f"[cogagent.envs]\npluggedfridge = {ENTRY}\n")
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    saved = dict(ENVS)
    try:
        register_env("Fridge", EnvEntry(ENTRY))
        with pytest.raises(ValueError, match="already registered"):
            register_env("fridge", EnvEntry(ENTRY))
        assert type(open_env("fridge")) is FridgeWorld
        assert type(open_env("pluggedfridge")) is FridgeWorld
        for name in ("fridge", "pluggedfridge"):
            s = api.bootstrap(tmp_path / name, model="baseline-first", env=name,
                              curriculum=_curriculum(tmp_path), max_attempts=1, max_steps=4)
            assert s.episodes == 3  # explore, find, clear; slice not posed
            state = json.loads((tmp_path / name / "state.json").read_text())
            assert state["settings"]["env"] == name
    finally:
        ENVS.clear()
        ENVS.update(saved)


def _curriculum(tmp: Path) -> Path:
    p = tmp / "curriculum.txt"
    p.write_text(CURRICULUM)
    return p


@pytest.mark.parametrize("args, says", [
    (["--env", "minecraft"], "--env: unknown environment 'minecraft'"),
    (["--env", "no_such_module:World"], "cannot import the environment no_such_module:World"),
    (["--env", "fridge_env:NoSuchClass"], "fridge_env:NoSuchClass: the module has no such"),
    (["--env", "fridge_env:PLACES"], "is not an environment adapter"),
    (["--env", ENTRY, "--decider", "lookahead"],
     f"the {ENTRY} environment cannot be copied (it declares no copy())"),
    (["--env", ENTRY, "--teacher", "lookahead"], "searches in copies of the world"),
    (["--env", "textworld"], "--env textworld learns in TextWorld games: give --games DIR"),
    (["--env", "kitchen", "--games", "."], "--games is the task source of --env textworld"),
    (["--env", "ai2thor"], "--env ai2thor: give the training scene"),
])
def test_bootstrap_env_refusals_are_one_line_before_anything_is_written(tmp_path, args, says):
    out = tmp_path / "boot"
    r = invoke("bootstrap", *args, "--model", "baseline-first", "--out", str(out))
    assert r.exit_code == 1 and says in error_line(r.output), r.output
    assert not out.exists()


def test_textworld_lookahead_is_refused_with_one_line(tmp_path):
    games = tmp_path / "games"
    games.mkdir()
    (games / "g.z8").write_bytes(b"")  # never read: refused before
    r = invoke("bootstrap", "--env", "textworld", "--games", str(games), "--decider",
             "lookahead", "--model", "baseline-first", "--out", str(tmp_path / "boot"))
    assert r.exit_code == 1, r.output
    assert ("the textworld environment cannot be copied (its world is the state of "
            "TextWorld's Frotz process)") in error_line(r.output)
    assert not (tmp_path / "boot").exists()


@pytest.mark.slow  # a whole bootstrap in generated games, ~9 s
def test_textworld_bootstraps_from_its_games_own_tasks(tmp_path):
    pytest.importorskip("textworld")
    from cogagent.sim.tw_games import game_tasks, make_game

    games = tmp_path / "games"
    games.mkdir()
    game = make_game("--recipe 2 --take 2 --open --cut --go 1", 3, games)
    listed = game_tasks(game)
    out = tmp_path / "boot"
    s = api.bootstrap(out, model="baseline-first", env="textworld", games=games,
                      curriculum=_curriculum(tmp_path), max_attempts=2, max_steps=6)
    state = json.loads((out / "state.json").read_text())
    assert state["settings"]["env"] == "textworld"
    assert state["settings"]["scene"] == str(games.resolve())
    posed = [e["task"] for e in state["episodes"]]
    finds = [t for t in posed if t.startswith("find")]
    assert finds and finds[0] in listed.find  # a task the game itself lists
    slices = [t for t in posed if t.startswith("slice")]
    assert all(t in listed.slice + listed.impossible for t in slices)
    assert s.rules == len(list((out / "rules").glob("*.rule"))) and s.rules > 0
    # the run's seed shuffles the games' tasks (every seed had had seed 0's order)
    from cogagent.learn.tasks import GameTasks
    for seed in (0, 5):
        source = api._bootstrap_env("textworld", None, games, seed)[2]()
        assert source.seed == seed
        assert source.listed == GameTasks([game], seed).listed


def test_ai2thor_bootstraps_in_its_scene_with_a_fake_controller(tmp_path, monkeypatch):
    """AI2THOR's scene is the task source (against the fake controller that returns real
    ai2thor Events); the model decides, nothing is copied."""
    pytest.importorskip("ai2thor.server")
    from fake_thor import factory

    import cogagent.envs as envs
    from cogagent.sim.thor import ThorEnv

    real = envs.open_env
    monkeypatch.setattr(envs, "open_env", lambda kind="kitchen", **kw: ThorEnv(
        controller_factory=factory()) if kind == "ai2thor" else real(kind, **kw))
    curriculum = tmp_path / "curriculum.txt"
    curriculum.write_text("find a/an <object>\n")
    s = api.bootstrap(tmp_path / "boot", model="baseline-first", env="ai2thor",
                      scene="FloorPlan1", curriculum=curriculum, max_attempts=2, max_steps=4)
    state = json.loads((tmp_path / "boot" / "state.json").read_text())
    assert state["settings"]["env"] == "ai2thor" and state["settings"]["scene"] == "FloorPlan1"
    assert s.episodes == 2 and all(e["task"].startswith("find a/an ")
                                   for e in state["episodes"])


def test_a_learner_switch_off_its_default_is_part_of_the_runs_identity(tmp_path):
    """`--no-foresight` (api.bootstrap's `foresight=False`) reaches the learner, and a
    folder learned so is not resumed with the default way."""
    out = tmp_path / "boot"
    kw = {"model": "baseline-first", "curriculum": _curriculum(tmp_path), "max_attempts": 1,
          "max_steps": 4}
    api.bootstrap(out, foresight=False, **kw)
    state = json.loads((out / "state.json").read_text())
    assert state["switches"] == {"foresight": False}
    with pytest.raises(BootstrapError, match="switches"):
        api.bootstrap(out, **kw)
    api.bootstrap(tmp_path / "default", **kw)
    assert "switches" not in json.loads((tmp_path / "default" / "state.json").read_text())
