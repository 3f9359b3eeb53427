"""`cogagent run --env` and `cogagent eval --env` (issue 30): the names `bootstrap --env`
takes (envs.env_kind: a shipped kind, a registered name, an installed package's entry
point, `module:Class`) work for one episode and for the protocol, whose targets come from
the adapter's world as AI2THOR's do; `--learn` learns in the adapter as in the kitchen; a
bad name is one error line and writes nothing. The adapter is the README's example
(examples/fridge_env.py); no model with weights: the hand-written rules, baseline-first
and scripted backends."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from cogagent.backends import get_config
from learn_helpers import error_line, invoke, untimed
from scripted import ScriptedBackend

from cogagent import api
from cogagent.envs import ENVS, EnvEntry, register_env
from cogagent.sim.world_state import WorldState

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
ENTRY = "fridge_env:FridgeWorld"
DONE = "special action: 'done'"
PLACE = "pick and place a/an mug in/on a/an fridge"


@pytest.fixture(autouse=True)
def examples_importable(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLES))


@pytest.fixture
def registered():
    """The example adapter registered as `fridgetest` for one test (gone after it)."""
    saved = dict(ENVS)
    register_env("fridgetest", EnvEntry(ENTRY))
    yield "fridgetest"
    ENVS.clear()
    ENVS.update(saved)


def summary_of(output: str) -> dict:
    return json.loads(next(x for x in output.splitlines() if x.startswith("{")))


# ------------------------------------------------------------------------------ run
def test_run_in_the_example_adapter_with_the_hand_written_rules():
    r = invoke("run", PLACE, "--env", ENTRY, "--rules", "handwritten")
    assert r.exit_code == 0, r.output
    # the rules' `put Mug_1 in Fridge_1` is the adapter's `put Mug_1 in/on Fridge_1`
    assert "place_put: motor action: put Mug_1 in Fridge_1 -> ok" in r.output
    assert "ended by done after" in r.output and "goal reached; 0 LLM calls" in r.output
    r = invoke("run", "find a/an fork", "--env", ENTRY, "--rules", "handwritten", "--json")
    s = summary_of(r.output)
    assert r.exit_code == 0 and s["ended_by"] == "quit" and s["success"] is True  # no fork


def test_run_in_the_example_adapter_with_the_baseline_agent_asking_the_model():
    r = invoke("run", "explore a/an Fridge_1", "--env", ENTRY, "--agent", "action-only",
               "--model", "baseline-first", "--max-steps", "3")
    assert r.exit_code == 3, r.output  # baseline-first never ends it: the step limit does
    steps = [x for x in r.output.splitlines() if "[explore a/an Fridge_1] LLM:" in x]
    # every step the model's, among the adapter's own legal actions
    assert [x.split("LLM: ", 1)[1] for x in steps] == [
        "motor action: move to Fridge_1 -> ok", "motor action: move to Fridge_1 -> ok",
        "motor action: open Fridge_1 -> ok"]
    assert "ended by max_steps after 3 steps; goal not reached; 3 LLM calls" in r.output


def test_run_learn_in_the_example_adapter_and_the_next_episode_asks_no_model(tmp_path):
    learn = tmp_path / "learn"
    # baseline-first's id: the command line below goes on in the folder with that model
    config = dataclasses.replace(get_config("baseline-first"), backend="scripted")
    first = api.run_episode("find a/an mug", env=ENTRY,
                            model=ScriptedBackend([lambda c: DONE], config=config),
                            learn=learn)
    assert first.ended_by == "done" and first.usage.calls == 1
    (rule,) = (learn / "rules").glob("*.rule")
    assert DONE in rule.read_text()
    # the rule ends the next episode; the model, with no reply left, is never asked
    second = api.run_episode("find a/an mug", env=ENTRY,
                             model=ScriptedBackend([], config=config), learn=learn)
    assert second.ended_by == "done" and second.usage.calls == 0
    assert second.trace[0].production == rule.stem
    state = json.loads((learn / "state.json").read_text())
    assert [(e["llm_calls"], e["rules"]) for e in state["episodes"]] == [(1, 1), (0, 1)]
    # the command line: the folder goes on, in the same adapter
    r = invoke("run", "find a/an mug", "--env", ENTRY, "--model", "baseline-first",
               "--learn", str(learn), "--json")
    assert r.exit_code == 3, r.output  # done before the mug was seen: not succeeded
    s = summary_of(r.output)
    assert (s["ended_by"], s["steps"], s["llm_calls"], s["success"]) == ("done", 1, 0, False)
    assert f"learning in {learn}: 1 rules after 3 episodes" in r.output


def test_run_opens_a_registered_name(registered):
    r = invoke("run", "find a/an bottle", "--env", registered.upper(), "--rules",
               "handwritten", "--json")
    assert r.exit_code == 0, r.output
    s = summary_of(r.output)
    assert s["ended_by"] == "done" and s["success"] is True


# ----------------------------------------------------------------------------- eval
def _rows(res: dict) -> dict[str, tuple]:
    return {r["task"]: (r["success"], r["trials"], r["mean_tokens"]) for r in res["results"]}


def test_eval_in_the_example_adapter_poses_what_its_world_holds(tmp_path):
    out = tmp_path / "out"
    args = ["eval", "--env", ENTRY, "--rules", "handwritten", "--trials", "1", "--out",
            str(out), "--json"]
    r = invoke(*args)
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout)
    assert res["settings"]["env"] == ENTRY and res["settings"]["scene"] == ""
    # the targets are the types the adapter's world holds; one the catalog has but it
    # lacks is the absent target (the right ending is quit); nothing to slice
    assert res["protocol"] == {"find": ["Bottle", "Mug"], "find_absent": ["Apple"],
                               "slice": []}
    assert "slice is not posed" in r.stderr
    assert _rows(res) == {"find a/an <object>": (3, 3, 0), "clear the countertops": (1, 1, 0)}
    records = sorted((out / "episodes" / "bootstrapped").rglob("*.json"))
    ends = {json.loads(p.read_text())["task"]: json.loads(p.read_text())["ended_by"]
            for p in records}
    assert ends == {"find a/an bottle": "done", "find a/an mug": "done",
                    "find a/an apple": "quit", "clear the countertops": "done"}
    assert "The paper's figures" not in (out / "results.md").read_text()
    # the same command again resumes: every episode already done
    again = invoke(*args)
    assert again.exit_code == 0 and again.stderr.count("(already done)") == 4
    assert untimed(json.loads(again.stdout)["results"]) == untimed(res["results"])


def test_eval_learn_in_the_example_adapter(tmp_path, monkeypatch):
    """`eval --learn` in the adapter: a scripted model that ends the task at once decides
    the first episode; the rule it left ends the later ones unasked (a further call would
    find no reply)."""
    import cogagent.evaluation.execute as execute

    config = dataclasses.replace(get_config("baseline-first"), backend="scripted")
    model = ScriptedBackend([lambda c: DONE], config=config)
    monkeypatch.setattr(execute, "make_backend", lambda settings, tag="main": model)
    learn = tmp_path / "learn"
    res = api.evaluate(tmp_path / "out", model="baseline-first", env=ENTRY, learn=str(learn),
                       tasks=["find"], trials=1, max_steps=6).to_dict()
    curve = res["learning"]
    assert [c["task"] for c in curve] == ["find a/an bottle", "find a/an mug",
                                          "find a/an apple"]
    assert all(c["ended_by"] == "done" for c in curve)
    assert curve[0]["llm_calls"] == 1 and [c["llm_calls"] for c in curve[1:]] == [0, 0]
    state = json.loads((learn / "state.json").read_text())
    assert len(state["episodes"]) == 3 and (learn / "rules").is_dir()
    assert res["settings"]["learn"] == str(learn.resolve())


def test_eval_in_a_registered_adapter_runs_in_spawned_workers(tmp_path, registered):
    """A spawned worker knows nothing this process registered: it opens the adapter by
    its module:Class, and the results are those of one worker."""
    one = api.evaluate(tmp_path / "one", rules="handwritten", env=registered, trials=1,
                       tasks=["find"]).to_dict()
    two = api.evaluate(tmp_path / "two", rules="handwritten", env=registered, trials=1,
                       tasks=["find"], workers=2).to_dict()
    assert one["settings"]["env"] == registered
    assert untimed(two["results"]) == untimed(one["results"])
    assert one["results"][0]["success"] == 3


def _no_catalog_class():
    """The example's world holding a thing of a type the catalog does not know."""
    from fridge_env import FridgeWorld

    class World(FridgeWorld):
        def world_state(self):
            ws = super().world_state()
            return WorldState(ws.receptacles, {"Widget_1": ("Widget", "CounterTop_1", False)},
                              None, frozenset(), location=ws.location, open=ws.open)

    return World


@pytest.fixture
def no_catalog(monkeypatch):
    import fridge_env

    monkeypatch.setattr(fridge_env, "WidgetWorld", _no_catalog_class(), raising=False)
    return "fridge_env:WidgetWorld"


def test_eval_in_a_world_with_nothing_to_pose_says_what_the_adapter_must_hold(tmp_path,
                                                                               no_catalog):
    out = tmp_path / "out"
    r = invoke("eval", "--env", no_catalog, "--rules", "handwritten", "--out", str(out))
    assert r.exit_code == 1
    line = error_line(r.output)
    assert "no find or slice target in scene ''" in line and "world_state()" in line
    assert "cogagent.sim.catalog" in line and "Traceback" not in r.output
    assert not out.exists()


# ------------------------------------------------------------------------ refusals
@pytest.mark.parametrize("env, says", [
    ("minecraft", "--env: unknown environment 'minecraft'; choose one of kitchen, "),
    ("no_such_module:World", "cannot import the environment no_such_module:World"),
    ("fridge_env:NoSuchClass", "fridge_env:NoSuchClass: the module has no such class"),
    ("fridge_env:PLACES", "fridge_env:PLACES is not an environment adapter"),
])
@pytest.mark.parametrize("command", ["run", "eval"])
def test_a_bad_env_is_one_error_line_and_writes_nothing(tmp_path, env, says, command):
    out, learn = tmp_path / "out", tmp_path / "learn"
    args = (["run", "find a/an mug", "--model", "baseline-first", "--learn", str(learn)]
            if command == "run" else ["eval", "--rules", "handwritten", "--out", str(out)])
    r = invoke(*args, "--env", env)
    assert r.exit_code == 1, r.output
    assert says in error_line(r.output) and "Traceback" not in r.output
    if env == "minecraft":  # refused before anything else is said
        assert r.stderr.strip().splitlines() == [error_line(r.output)]
    assert not out.exists() and not learn.exists()
