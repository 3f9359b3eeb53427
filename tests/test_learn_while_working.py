"""Learning while working (`cogagent run|eval --model M --learn DIR`, learn.working): the
model's decisions are chunked into DIR's rules and the next episode uses them without
the model; `--rules A --learn B` learns on a copy of A; a killed `eval --learn` resumes
with no rule lost and no decision counted twice; the refusals. No real model: scripted
backends only."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cogagent.backends import Backend, BackendEntry, Completion, get_config
from cogagent.backends.registry import BACKENDS
from learn_helpers import error_line, invoke
from scripted import ScriptedBackend

from cogagent import api

DONE = "special action: 'done'"
TASK = "find a/an apple"
TESTS = Path(__file__).resolve().parent


def _config(model_id: str = "scripted-learn"):
    """baseline-first's way of asking (one option, a Choice), under another id."""
    return dataclasses.replace(get_config("baseline-first"), id=model_id, backend="scripted")


def done_backend(n: int) -> ScriptedBackend:
    """A model that ends every task at once, `n` times at most (a further call fails)."""
    return ScriptedBackend([lambda c: DONE] * n, config=_config())


class StepsBackend(Backend):
    """The first option twice, then done: a function of the prompt only (its last
    actions), so that a killed and resumed run is asked and answers as an uninterrupted
    one. $STEPS_DELAY: seconds a call; $STEPS_KILL_AT: the process kills itself with
    SIGKILL at that call (its decisions so far on disk, the episode unfinished)."""

    name = "steps"
    calls = 0

    def generate_once(self, messages, constraint, params) -> Completion:
        StepsBackend.calls += 1
        if StepsBackend.calls == int(os.environ.get("STEPS_KILL_AT", 0)):
            os.kill(os.getpid(), signal.SIGKILL)
        time.sleep(float(os.environ.get("STEPS_DELAY", 0)))
        text = [m.content for m in messages if m.role == "user"][-1]
        last = text.split("Last actions:", 1)[-1].split("\n\n", 1)[0]
        steps = sum(line.startswith(" * ") for line in last.splitlines())
        options = list(constraint.options)
        reply = DONE if steps >= 2 and DONE in options else options[0]
        return Completion(reply, 10, 1, 0, 0.0, "stop", self.config.id, self.name)


STEPS_TOML = """id = "steps"
backend = "steps"
description = "tests: the first option twice, then done"
context_length = 1000000

[generation]
temperature = 0.0
seed = 0
max_tokens = 768

[decide]
way = "option"
prompt = "examples"
"""


def steps_config(tmp: Path) -> Path:
    p = tmp / "steps.toml"
    p.write_text(STEPS_TOML)
    return p


@pytest.fixture
def steps_registered(monkeypatch):
    """The steps backend in the registry for one test (gone after it)."""
    monkeypatch.setitem(BACKENDS, "steps", BackendEntry("test_learn_while_working:StepsBackend"))


def files(d: Path) -> dict[str, bytes]:
    return {str(f.relative_to(d)): f.read_bytes() for f in sorted(d.rglob("*")) if f.is_file()}


def decision_keys(d: Path) -> list[str]:
    from cogagent.learn.history import DecisionRecord

    lines = (d / "decisions.jsonl").read_text().splitlines()
    return [DecisionRecord.from_dict(json.loads(x)).key for x in lines
            if x.strip() and "failed_key" not in json.loads(x)]


# ---------------------------------------------------------------- run --learn
def test_a_rule_is_learned_from_one_decision_and_the_next_episode_asks_no_model(tmp_path):
    learn = tmp_path / "learn"
    model = done_backend(1)
    first = api.run_episode(TASK, scene="test_kitchen", model=model, learn=learn)
    assert first.ended_by == "done" and first.usage.calls == 1 and len(model.prompts) == 1
    rules = sorted((learn / "rules").glob("*.rule"))
    assert len(rules) == 1 and DONE in rules[0].read_text()
    assert len(decision_keys(learn)) == 1
    # the next episode, in a fresh process's objects: the rule fires, no model call (a
    # call would fail: the scripted model has no reply left)
    second = api.run_episode(TASK, scene="test_kitchen", model=done_backend(0), learn=learn)
    assert second.ended_by == "done" and second.usage.calls == 0
    assert second.trace[0].production == rules[0].stem and not second.trace[0].llm
    state = json.loads((learn / "state.json").read_text())
    assert [(e["key"], e["llm_calls"], e["rules"]) for e in state["episodes"]] == [
        ("run:1", 1, 1), ("run:2", 0, 1)]
    assert (learn / "made_by.txt").read_text() == "learn\n"


def test_rules_then_learn_copies_the_set_once_and_never_touches_it(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    api.run_episode(TASK, scene="test_kitchen", model=done_backend(1), learn=a)
    before = files(a)
    a_rules = {f.name: f.read_text() for f in (a / "rules").glob("*.rule")}
    got = api.run_episode("slice a/an apple", scene="test_kitchen", model=done_backend(1),
                          rules=str(a), learn=b)
    assert got.usage.calls == 1  # no rule of A's for slicing: the model decided
    assert files(a) == before  # A byte-identical
    b_rules = {f.name: f.read_text() for f in (b / "rules").glob("*.rule")}
    assert set(a_rules) < set(b_rules) and len(b_rules) == len(a_rules) + 1
    assert all(b_rules[n] == t for n, t in a_rules.items())
    # A's rule serves in B with no model call; B goes on from itself, not copied again
    again = api.run_episode(TASK, scene="test_kitchen", model=done_backend(0), rules=str(a),
                            learn=b)
    assert again.usage.calls == 0
    assert {f.name for f in (b / "rules").glob("*.rule")} == set(b_rules)
    assert files(a) == before
    # a B started from another set is not silently reseeded
    with pytest.raises(ValueError, match="was started from"):
        api.run_episode(TASK, scene="test_kitchen", model=done_backend(0),
                        rules="handwritten", learn=b)


def test_run_learn_on_the_command_line_keeps_no_rule_from_an_unfinished_episode(tmp_path):
    """`cogagent run --learn`: the decisions are recorded, but an episode that did not end
    with done or quit is no evidence (the bootstrap's reward): its rules are removed."""
    learn = tmp_path / "learn"
    r = invoke("run", TASK, "--model", "baseline-first", "--learn", str(learn), "--max-steps",
             "3", "--json")
    assert r.exit_code == 3, r.output  # not succeeded: it ran out of steps
    summary = json.loads(next(x for x in r.output.splitlines() if x.startswith("{")))
    assert summary["ended_by"] == "max_steps" and summary["llm_calls"] == 3
    assert f"learning in {learn}: 0 rules after 1 episodes" in r.output
    assert len(decision_keys(learn)) == 3 and not list((learn / "rules").glob("*.rule"))
    events = [json.loads(x)["event"] for x in (learn / "logs" / "events.jsonl").open()]
    # learned (a move to another receptacle may generalise a rule), then every rule removed
    made = events[:3]
    assert set(made) <= {"rule_learned", "rule_generalised"} and made[0] == "rule_learned"
    assert events[3:] == ["rule_removed"] * made.count("rule_learned")


# --------------------------------------------------------------- eval --learn
def test_eval_learn_runs_in_order_reports_calls_per_episode_and_resumes(
        tmp_path, steps_registered):
    model = str(steps_config(tmp_path))
    kwargs = {"model": model, "learn": str(tmp_path / "learn"), "tasks": ["find"],
              "trials": 1, "max_steps": 20}
    res = api.evaluate(tmp_path / "out", **kwargs).to_dict()
    curve = res["learning"]
    assert [c["episode"] for c in curve] == [1, 2, 3, 4, 5]
    assert all(c["ended_by"] == "done" for c in curve), curve
    # the first asks (a rule learned from its first move may serve its later ones)
    first = curve[0]["llm_calls"]
    assert first >= 2 and all("tokens" in c for c in curve)
    assert sum(c["llm_calls"] for c in curve[1:]) < first * 4  # later episodes ask less
    assert res["settings"]["learn"] == str((tmp_path / "learn").resolve())
    assert len(set(decision_keys(tmp_path / "learn"))) == len(decision_keys(tmp_path / "learn"))
    learned = files(tmp_path / "learn")
    again = api.evaluate(tmp_path / "out", **kwargs).to_dict()  # all committed: none rerun
    assert again["learning"] == curve and files(tmp_path / "learn") == learned


KILL_SCRIPT = """import sys
sys.path.insert(0, {tests!r})
from cogagent.backends.registry import BackendEntry, register
register("steps", BackendEntry("test_learn_while_working:StepsBackend"))
from cogagent.cli import main
main({args!r})
"""


def _eval_process(args: list[str]) -> list[str]:
    return [sys.executable, "-c", KILL_SCRIPT.format(tests=str(TESTS), args=args)]


def _env(**steps) -> dict[str, str]:
    return {**os.environ, **{f"STEPS_{k.upper()}": str(v) for k, v in steps.items()}}


def _learned(learn: Path) -> dict:
    """What the learning left: rules, induced rules, decisions (as a set: the order is
    the one order anyway), the committed episodes without the eval folder's path."""
    state = json.loads((learn / "state.json").read_text())
    return {"rules": {f.name: f.read_text() for f in sorted((learn / "rules").glob("*"))},
            "induced": (learn / "induced.json").read_text()
            if (learn / "induced.json").exists() else None,
            "decisions": sorted(decision_keys(learn)),
            "episodes": [{**e, "key": e["key"].rsplit(":", 1)[-1]} for e in state["episodes"]]}


def _uncommitted(learn: Path) -> bool:
    """Whether the folder holds decisions its checkpoint does not (a kill inside an
    episode)."""
    state = json.loads((learn / "state.json").read_text())
    size = (learn / "decisions.jsonl").stat().st_size if (learn / "decisions.jsonl").exists() \
        else 0
    return size > state["learned"]["appended"].get("decisions.jsonl", 0)


@pytest.mark.slow
def test_eval_learn_killed_with_9_then_rerun_loses_no_rule_and_counts_no_decision_twice(
        tmp_path):
    """Killed by the model at its 2nd call (inside the first episode, with decisions on
    disk no checkpoint holds), at the first call of a later episode and at its last call,
    and at a moment by the clock (kill -9 from outside); each rerun ends as the
    uninterrupted run did."""

    model = str(steps_config(tmp_path))

    def args(name: str) -> list[str]:
        return ["eval", "--model", model, "--learn",
                str(tmp_path / f"{name}-learn"), "--out", str(tmp_path / f"{name}-out"),
                "--tasks", "find", "--trials", "1", "--max-steps", "20"]

    start = time.monotonic()
    r = subprocess.run(_eval_process(args("whole")), capture_output=True, text=True,
                       timeout=120, env=_env(delay=0.1))
    took = time.monotonic() - start
    assert r.returncode == 0, r.stderr
    whole = _learned(tmp_path / "whole-learn")
    assert whole["rules"] and len(set(whole["decisions"])) == len(whole["decisions"])
    results = json.loads((tmp_path / "whole-out" / "results.json").read_text())
    calls = [c["llm_calls"] for c in results["learning"]]
    first, total = calls[0], sum(calls)
    assert first >= 2 and total > first  # a kill inside the first episode, one after it
    for kill_at in sorted({2, first + 1, total}):
        name = f"self{kill_at}"
        r = subprocess.run(_eval_process(args(name)), capture_output=True, text=True,
                           timeout=120, env=_env(kill_at=kill_at))
        assert r.returncode == -signal.SIGKILL, r.stderr
        if kill_at <= first:  # inside the first episode, after some of its decisions
            assert _uncommitted(tmp_path / f"{name}-learn")
        r = subprocess.run(_eval_process(args(name)), capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == 0, r.stderr
        got = _learned(tmp_path / f"{name}-learn")
        assert len(set(got["decisions"])) == len(got["decisions"])  # none counted twice
        assert got == whole  # no rule lost, none added, the same episodes committed
    proc = subprocess.Popen(_eval_process(args("clock")), env=_env(delay=0.1),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        proc.wait(timeout=took * 0.6)
    except subprocess.TimeoutExpired:
        proc.kill()  # SIGKILL: nothing runs after it
        proc.wait()
    r = subprocess.run(_eval_process(args("clock")), capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert _learned(tmp_path / "clock-learn") == whole
    assert not list(tmp_path.rglob("*.tmp"))


# ----------------------------------------------------------------- refusals
@pytest.mark.parametrize("args, says", [
    (["run", TASK, "--learn", "L"], "--learn needs --model"),
    (["run", TASK, "--agent", "action-only", "--model", "baseline-first", "--learn", "L"],
     "--learn is for the bootstrapped agent"),
    (["eval", "--out", "O", "--learn", "L"], "--learn needs --model"),
    (["eval", "--out", "O", "--learn", "L", "--model", "baseline-first", "--workers", "2"],
     "no --workers above 1"),
    (["eval", "--out", "O", "--learn", "L", "--model", "baseline-first", "--executor",
      "ray"], "no --executor ray"),
])
def test_learn_is_refused_without_a_model_and_with_parallel_workers(tmp_path, monkeypatch,
                                                                     args, says):
    monkeypatch.chdir(tmp_path)
    r = invoke(*args)
    assert r.exit_code == 2 and says in error_line(r.output)
    assert not (tmp_path / "L").exists() and not (tmp_path / "O").exists()


def test_learn_refuses_a_folder_it_did_not_make(tmp_path):
    shipped = Path(api.load_rules("handwritten").path)
    before = files(shipped)
    r = invoke("run", TASK, "--model", "baseline-first", "--learn", str(shipped))
    assert r.exit_code == 1 and "will not write into it" in error_line(r.output)
    assert files(shipped) == before
    boot = tmp_path / "boot"
    boot.mkdir()
    (boot / "made_by.txt").write_text("bootstrap\n")
    r = invoke("run", TASK, "--model", "baseline-first", "--learn", str(boot))
    assert r.exit_code == 1 and "cogagent bootstrap" in error_line(r.output)

