"""Credit per task (LearningSource.episode_ended, per_task): an episode that runs out of
steps takes back the evidence of the decisions made for its unfinished tasks, but not of
those made for a subtask the agent ended by its own done, as Soar keeps the chunks of a
subgoal that resolved."""

from __future__ import annotations

from cogagent.engine.agent import StepRecord
from cogagent.engine.episode import run_episode
from cogagent.learn.deciders import Answer
from cogagent.learn.edits import MemoryEdits
from cogagent.learn.history import DecisionHistory
from cogagent.learn.log import RunLog
from cogagent.learn.sources import LearningSource, resolved
from cogagent.learn.writers import induction_writer
from cogagent.productions.base import DONE, QUIT
from cogagent.productions.memory import ProceduralMemory
from cogagent.sim.kitchen import KitchenSim

FAMILIES = ["explore a/an <receptacle>", "find a/an <object>"]
TOP = "find a/an apple"
ENDS = {"explore a/an <receptacle>": "its contents have been seen"}
"""So that the top task is offered the explore subtask before any explore rule exists."""


def step(stack: str, action: str, success: bool = True) -> StepRecord:
    return StepRecord(0, stack, None, action, success)


def test_a_task_is_resolved_by_its_own_done_or_quit_only():
    sub = f"{TOP} > explore a/an Fridge_1"
    h = [step(TOP, "attend to subtask: explore a/an Fridge_1"),
         step(sub, "motor action: move to Fridge_1"), step(sub, DONE),
         step(TOP, "motor action: move to Cabinet_1")]
    assert [resolved(h, i) for i in range(len(h))] == [False, True, True, False]
    h[-1] = step(TOP, QUIT)
    assert [resolved(h, i) for i in range(len(h))] == [True] * 4
    assert not resolved([step(sub, DONE, success=False)], 0)
    assert not resolved(h, 7)  # a step not in the history


class Explorer:
    """A decider that explores the receptacle it names, then says done, and never finds
    the apple (its top task runs out of steps)."""

    name, free, chunks_contents = "scripted", False, False

    def decide(self, request):
        task, options = request.situation.task, request.options
        if task.startswith("explore"):
            target = task.split("a/an ", 1)[1]
            move = f"motor action: move to {target}"
            return Answer(move if move in options and not request.agent.history[-1]
                          .action.endswith(target) else DONE)
        moves = [o for o in options if o.startswith("motor action: move to ")]
        done = sum(r.action == DONE for r in request.agent.history)
        return Answer("attend to subtask: explore a/an "
                      + moves[done].removeprefix("motor action: move to "))

    def supervisor(self, learned):
        return None


def learner(tmp_path):
    memory = ProceduralMemory()
    history, log = DecisionHistory(), RunLog(tmp_path / "logs")
    decider = Explorer()
    writer = induction_writer(decider, memory, FAMILIES, tmp_path, history, log,
                              MemoryEdits(memory))
    return memory, LearningSource(decider, writer, families=FAMILIES, history=history,
                                  log=log)


def families_of(memory):
    return sorted({p.family for p in memory.productions.values()})


def test_an_unfinished_episode_keeps_the_rules_of_its_resolved_subtasks(tmp_path):
    memory, source = learner(tmp_path)
    ep = run_episode(KitchenSim(), "test_kitchen", TOP, memory, source=source, seed=0,
                     max_steps=4, end_conditions=ENDS)
    assert ep.ended_by == "max_steps" and any(r.action == DONE for r in ep.trace)
    assert families_of(memory) == FAMILIES  # learned for both before the verdict
    source.episode_ended(False, per_task=True)
    assert families_of(memory) == ["explore a/an <receptacle>"]


def test_without_credit_per_task_the_whole_episode_is_taken_back(tmp_path):
    memory, source = learner(tmp_path)
    run_episode(KitchenSim(), "test_kitchen", TOP, memory, source=source, seed=0,
                max_steps=4, end_conditions=ENDS)
    source.episode_ended(False)
    assert families_of(memory) == []
