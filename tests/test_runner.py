"""The test-time runner and the action sources around the engine: a source that gives up,
the baseline's retries, a learning source, rules opened read-only, the CLI's usage errors."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner
from learn_helpers import (
    PAPER_CURRICULUM,
    _caller,
    _choose,
    _free_text,
    code_reply,
)

from cogagent.engine.agent import Decision, DecisionRequest
from cogagent.engine.episode import run_episode
from cogagent.learn.curriculum import load_descriptions
from cogagent.learn.deciders import ModelDecider
from cogagent.learn.history import DecisionHistory
from cogagent.learn.log import RunLog
from cogagent.learn.rulegen import (
    ENGLISH_SECTIONS,
)
from cogagent.learn.runner import run_task
from cogagent.learn.selection import (
    DEFAULT_SCALE,
)
from cogagent.learn.sources import ActionOnlySource, LearningSource
from cogagent.learn.writers import ModelWriter
from cogagent.productions.base import DONE, QUIT
from cogagent.productions.memory import ProceduralMemory, load_ruleset, ruleset_path
from cogagent.sim.kitchen import KitchenSim
from cogagent.sim.types import StepResult
from cogagent.usage import Usage


def test_a_source_that_gives_up_ends_the_episode():
    seen = []

    def give_up(req: DecisionRequest) -> Decision:
        seen.append(req)
        return Decision(action="ignored", end="failed", purpose="nothing works")

    r = run_episode(KitchenSim(), "test_kitchen", "find a/an apple", ProceduralMemory(),
                    source=give_up)
    assert (r.ended_by, r.detail, r.steps) == ("failed", "nothing works", 0)
    assert len(seen) == 1 and seen[0].reason == "no_rule"
    assert DONE in seen[0].options and QUIT in seen[0].options


def test_run_task_bootstrapped_on_rules_alone(tmp_path):
    trace = tmp_path / "t.jsonl"
    r = run_task(KitchenSim(), "test_kitchen", "find a/an apple", agent="bootstrapped",
                 rules_dir="handwritten", trace_path=trace)
    assert r.success is True and r.ended_by == "done" and r.usage.calls == 0
    lines = [json.loads(x) for x in trace.read_text().splitlines()]
    assert len(lines) == r.steps + 1
    assert all("step" in x for x in lines[:-1])
    assert lines[-1]["summary"]["agent"] == "bootstrapped"
    assert lines[-1]["summary"]["ended_by"] == "done"


def test_run_task_refuses_what_it_cannot_run():
    with pytest.raises(ValueError, match="needs a model"):
        run_task(KitchenSim(), "test_kitchen", "find a/an apple", agent="action-only")
    with pytest.raises(ValueError, match="unknown agent"):
        run_task(KitchenSim(), "test_kitchen", "find a/an apple", agent="oracle")


def test_load_ruleset_is_read_only():
    memory, world, ends = load_ruleset("handwritten")
    assert memory.path is None and world.path is None
    assert len(memory.productions) >= 20 and isinstance(ends, dict)


def _cli(*args: str):
    from cogagent.cli import main

    return CliRunner().invoke(main, list(args))


def test_cli_usage_errors_and_help():
    r = _cli("run", "find a/an apple", "--agent", "action-only")
    assert r.exit_code == 2 and "--agent action-only needs --model" in r.output
    r = _cli("run", "find a/an apple", "--env", "textworld")
    assert r.exit_code == 2 and "--game" in r.output
    r = _cli("run", "find a/an apple", "--game", "x.z8")
    assert r.exit_code == 2 and "only for --env textworld" in r.output
    r = _cli("bootstrap", "--help")
    assert r.exit_code == 0 and "--curriculum" in r.output and "--out" in r.output


def test_action_only_gives_up_after_two_retries():
    class Stuck(KitchenSim):
        def step(self, action):
            return StepResult(self.observe(), False, "the robot is stuck")

    call, backend = _caller([_choose(lambda o: next(x for x in o if "move to" in x))] * 5)
    r = run_episode(Stuck(), "test_kitchen", "find a/an apple", ProceduralMemory(),
                    source=ActionOnlySource(call, scale=DEFAULT_SCALE))
    assert r.ended_by == "failed" and "failed 3 times in a row" in r.detail
    assert r.steps == 3 and r.usage == Usage(3, 300, 60) and len(backend.replies) == 2


def test_learning_source_learns_a_rule_that_serves_the_next_task():
    mem = ProceduralMemory.load(ruleset_path("handwritten"))
    mem.path = None  # never write into the shipped folder
    mem.remove("find_done")
    rule = ('RULE done_when_seen\nFAMILY "find a/an <object>"\nIF is_a(<o>, <object>)\n'
            "AND in_gripper_or_view(<o>)\nTHEN special action: 'done'\n")
    call, backend = _caller([_choose(lambda o: DONE), _free_text(ENGLISH_SECTIONS),
                             code_reply(rule)])
    src = LearningSource(
        ModelDecider(call, PAPER_CURRICULUM, descriptions=load_descriptions(),
                     scale=DEFAULT_SCALE),
        ModelWriter(call, PAPER_CURRICULUM, DecisionHistory(), RunLog(), scale=DEFAULT_SCALE),
        call=call, families=PAPER_CURRICULUM)
    r = run_episode(KitchenSim(), "test_kitchen", "find a/an apple", mem, source=src)
    assert (r.ended_by, r.success, r.usage.calls) == ("done", True, 3)
    assert src.outcomes == ["learned"] and "done_when_seen" in mem.productions
    assert r.trace[-1].production == "done_when_seen" and r.trace[-1].llm
    r2 = run_episode(KitchenSim(), "test_kitchen", "find a/an egg", mem, source=src)
    assert (r2.ended_by, r2.success, r2.usage.calls) == ("done", True, 0)
    assert not backend.replies


def test_a_detour_in_an_episode_that_reached_its_goal_teaches_no_rule(tmp_path):
    """A decider that picks a thing up and puts it back before ending the task: the
    episode ends done, and the two decisions off its shortest way are marked as no
    evidence (as a failed episode's are) and the rules only they supported removed; the
    move on the way stays learned."""
    from cogagent.learn.deciders import Answer
    from cogagent.learn.edits import MemoryEdits
    from cogagent.learn.induce import DETOURS
    from cogagent.learn.log import RunLog
    from cogagent.learn.writers import induction_writer
    from cogagent.sim.scene_file import load_scene

    c1 = sorted(r.id for r in load_scene("train_kitchen").receptacles
                if r.type == "CounterTop")[0]
    env = KitchenSim()
    env.reset("train_kitchen")
    env.step(f"move to {c1}")
    thing = next(o.id for o in env.observe().objects
                 if o.pickupable and o.parent == c1)
    script = iter([f"motor action: move to {c1}", f"motor action: pick up {thing}",
                   f"motor action: put {thing} on {c1}", DONE])

    class Scripted:
        name, free, chunks_contents = "scripted", False, False

        def decide(self, request):
            return Answer(next(script), "scripted")

        def supervisor(self, learned):
            return None

    families = ["explore a/an <receptacle>"]
    mem, history, log = ProceduralMemory(), DecisionHistory(), RunLog()
    decider = Scripted()
    src = LearningSource(decider, induction_writer(decider, mem, families, tmp_path, history,
                                                   log, MemoryEdits(mem)),
                         families=families, history=history, log=log)
    r = run_episode(KitchenSim(), "train_kitchen", f"explore a/an {c1}", mem, source=src,
                    max_steps=10, score=False)
    assert r.ended_by == "done" and r.decisions == 4
    learned = {p.rule.action for p in mem.productions.values()}
    assert any("put <" in a for a in learned)  # learned while the episode ran
    events = []
    log.listeners.append(lambda kind, fields: events.append((kind, fields.get("detail"))))
    src.episode_ended(True)
    assert events and all(e == ("rule_removed", DETOURS) for e in events)
    marked = {rec.action for rec in history.records if rec.failed}
    assert marked == {f"motor action: pick up {thing}", f"motor action: put {thing} on {c1}"}
    actions = [p.rule.action for p in mem.productions.values()]
    assert not any(a.startswith(("motor action: pick up", "motor action: put"))
                   for a in actions)
    assert any(a.startswith("motor action: move to") for a in actions)
