"""Rules induced from a model's decisions are tentative: none fires in the episode whose
decisions it comes from, and they are written only when that episode ends having reached
its goal (the agent's own done); a teacher's decisions are chunked at once."""

from __future__ import annotations

from cogagent.engine.episode import run_episode
from cogagent.learn.deciders import Answer
from cogagent.learn.history import DecisionHistory
from cogagent.learn.induce import Inducer
from cogagent.learn.log import RunLog
from cogagent.learn.sources import LearningSource
from cogagent.learn.writers import InductionWriter
from cogagent.productions.memory import ProceduralMemory
from cogagent.sim.kitchen import KitchenSim

EXPLORE = "explore a/an <receptacle>"
FRIDGE = "Fridge_d90c928b"
TASK = f"explore a/an {FRIDGE}"


class Script:
    """A decider that answers from a list, as a model would, one answer per request."""

    name = "scripted"
    free = False
    chunks_contents = False

    def __init__(self, answers: list[str], trusted: bool = False):
        self.answers = list(answers)
        self.trusted = trusted
        self.asked = 0

    def decide(self, request):
        self.asked += 1
        option = self.answers.pop(0) if self.answers else "special action: 'quit'"
        assert option in request.options, option
        return Answer(option, "scripted")

    def supervisor(self, learned):
        return None


def episode(memory, source, max_steps=10):
    ep = run_episode(KitchenSim(), "train_kitchen", TASK, memory, source=source, seed=0,
                     max_steps=max_steps)
    source.episode_ended(ep.ended_by in ("done", "quit"))
    return ep


def learner(tmp_path, decider, tentative):
    memory = ProceduralMemory()
    inducer = Inducer(memory, [EXPLORE], tmp_path / "induced.json")
    history = DecisionHistory()
    writer = InductionWriter(inducer, history, RunLog(), tentative=tentative)
    return memory, LearningSource(decider, writer, families=[EXPLORE], history=history)


GOOD = [f"motor action: move to {FRIDGE}", f"motor action: open {FRIDGE}",
        "special action: 'done'"]


def test_a_models_decisions_become_rules_after_their_episode_reached_its_goal(tmp_path):
    script = Script(GOOD)
    memory, source = learner(tmp_path, script, tentative=True)
    ep = episode(memory, source)
    assert ep.ended_by == "done" and script.asked == 3
    assert ep.trace and all(s.production is None for s in ep.trace)  # none fired unasked
    assert len(memory) > 0 and {p.family for p in memory} == {EXPLORE}
    assert all(p.provenance["decided_by"] == "scripted" for p in memory)
    again = episode(memory, source)  # the next episode runs on them
    assert again.ended_by == "done" and script.asked == 3
    assert again.trace and all(s.production is not None for s in again.trace)


def test_an_episode_that_does_not_reach_its_goal_writes_no_rule(tmp_path):
    script = Script([f"motor action: move to {r}" for r in (
        "Cabinet_0b521cf5", "Cabinet_1023cd30", "Cabinet_49f2f3c4", "CounterTop_1715b6aa",
        "CounterTop_baf361f8", "CounterTop_9b72598e")])
    memory, source = learner(tmp_path, script, tentative=True)
    ep = episode(memory, source, max_steps=6)
    assert ep.ended_by == "max_steps" and script.asked == 6
    assert len(memory) == 0 and source.history.records  # recorded, not chunked


def test_a_teachers_decisions_are_chunked_at_once(tmp_path):
    """One step, its episode not ended: a teacher's decision is a rule already, a
    model's is not yet."""
    for trusted in (True, False):
        script = Script(GOOD, trusted=trusted)
        memory, source = learner(tmp_path / str(trusted), script, tentative=not trusted)
        ep = run_episode(KitchenSim(), "train_kitchen", TASK, memory, source=source,
                         seed=0, max_steps=1)
        assert ep.steps == 1 and script.asked == 1
        assert (len(memory) > 0) is trusted
