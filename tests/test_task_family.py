"""A task family is one TaskFamily entry: the block docs/ARCHITECTURE.md shows registers
one, and the curriculum fills it, selection offers it and its goal checker scores it."""

import random
import re
from pathlib import Path

import pytest

from cogagent.engine.agent import Agent
from cogagent.evaluation.protocol import family_of
from cogagent.learn.curriculum import fill_family, start_options
from cogagent.learn.decision_set import handwritten, short_family
from cogagent.learn.selection import fills
from cogagent.sim import families
from cogagent.sim.goals import GOALS, check_goal, possible, score_episode
from cogagent.sim.kitchen import KitchenSim
from cogagent.sim.world_state import WorldState

ARCHITECTURE = Path(__file__).resolve().parents[1] / "docs" / "ARCHITECTURE.md"
LOCATE = "locate a/an <object>"


def _docs_block() -> str:
    text = ARCHITECTURE.read_text(encoding="utf-8")
    after = text[text.index("**Adding a task family**"):]
    return re.search(r"```python\n(.*?)```", after, re.S).group(1)


@pytest.fixture
def locate(monkeypatch):
    """The docs' family registered for one test (the table is left as it was after)."""
    monkeypatch.setattr(families, "TASK_FAMILIES", families.TASK_FAMILIES)
    monkeypatch.setattr(families, "FAMILY", dict(families.FAMILY))
    exec(_docs_block(), {})
    return families.FAMILY["locate"]


def test_the_docs_family_is_one_entry_everything_reads(locate):
    assert families.task_family("locate a/an apple") is locate
    assert family_of("locate a/an apple") == short_family("Locate an Apple") == "locate"
    assert start_options(LOCATE) == ()

    # the curriculum fills it from a scene's ground truth
    world = WorldState({"CounterTop_1": "CounterTop"},
                       {"Apple_1": ("Apple", "CounterTop_1", False)}, None, frozenset())
    assert fill_family(LOCATE, world, random.Random(0)) == "locate a/an apple"

    # selection offers it filled with what the robot knows
    env = KitchenSim()
    agent = Agent(handwritten())
    env.reset("test_kitchen", 1)
    counter = next(r for r, t in env.world_state().receptacles.items() if t == "CounterTop")
    agent.env_knowledge.update(env.step(f"motor action: move to {counter}").observation)
    agent.stack.push("find a/an apple", agent.state())
    seen = {o.type.lower() for o in agent.env_knowledge.objects.values()}
    assert seen and set(fills(LOCATE, agent.situation())) == {f"locate a/an {t}" for t in seen}

    # its goal checker scores it: found when the apple is in view and claimed with done
    seen_now = WorldState(world.receptacles, world.objects, None, frozenset({"Apple_1"}))
    assert possible("locate a/an apple", world) and not possible("locate a/an fork", world)
    assert not check_goal("locate a/an apple", world, world).success
    assert check_goal("locate a/an apple", world, seen_now).success
    assert score_episode("locate a/an apple", "done", world, seen_now)["success"] is True
    assert score_episode("locate a/an apple", "no_rule", world, seen_now)["success"] is False


def test_the_table_is_left_as_it_was():
    assert "locate" not in families.FAMILY
    assert families.task_family("locate a/an apple") is None


def test_every_family_names_a_goal_checker_there_is():
    assert families.TASK_FAMILIES
    for f in families.TASK_FAMILIES:
        assert f.goal in GOALS, f.name
    assert score_episode("explore a/an Fridge_1", "done", *[WorldState({}, {}, None,
                         frozenset())] * 2)["success"] is None


def test_a_name_is_registered_once(locate):
    with pytest.raises(ValueError, match="'locate' already"):
        families.register_family(locate)


def test_a_family_without_a_checker_is_learned_but_not_scored(monkeypatch):
    monkeypatch.setattr(families, "TASK_FAMILIES", families.TASK_FAMILIES)
    monkeypatch.setattr(families, "FAMILY", dict(families.FAMILY))
    families.register_family(families.TaskFamily(
        "wash", "wash a/an <object>", re.compile(r"wash (?:a/an|a|an) (.+)"),
        (families.Slot("object"),), evaluated=False))
    w = WorldState({"Sink_1": "Sink"}, {"Mug_1": ("Mug", "Sink_1", False)}, None, frozenset())
    with pytest.raises(ValueError, match="no goal checker"):
        check_goal("wash a/an mug", w, w)
    assert score_episode("wash a/an mug", "done", w, w)["success"] is None
