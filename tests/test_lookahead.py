"""The look-ahead decider (learn.lookahead): a search in copies of the training kitchen
for the family's goal rule, and a bootstrap whose steps it decides while the goals come
from Qwen's recorded scores (tests/data/goals/rank.jsonl)."""

from __future__ import annotations

import json
import random
import re
from pathlib import Path

import pytest
from cogagent.backends.base import Backend
from cogagent.backends.config import parse_config
from cogagent.backends.replay import ReplayBackend

from cogagent.engine.agent import Agent, DecisionRequest
from cogagent.engine.tasks import TaskStack
from cogagent.evaluation.api import EvalRequest, evaluate
from cogagent.learn.bootstrap import Bootstrap, BootstrapError, Settings
from cogagent.learn.curriculum import fill_family, load_curriculum, load_descriptions
from cogagent.learn.ending import goal_candidates, goal_question, goal_rule
from cogagent.learn.lookahead import (
    LookAhead,
    progressed,
    puts_away,
    task_words,
    violations,
)
from cogagent.learn.rulegen import curriculum_family
from cogagent.productions.base import DONE, MOTOR_PREFIX, SUBTASK_PREFIX
from cogagent.productions.memory import ProceduralMemory, ruleset_path
from cogagent.productions.rule_lang import compile_rules
from cogagent.sim.kitchen import KitchenSim
from cogagent.sim.scene_file import load_scene_file

EXPLORE = "explore a/an <receptacle>"
FIND = "find a/an <object>"
SLICE = "slice a/an <object>"
FAMILIES = [EXPLORE, FIND]
GOALS = {EXPLORE: "IF explored(<receptacle>)",
         FIND: "IF is_a(<o>, <object>)\nAND in_gripper_or_view(<o>)",
         SLICE: "IF is_a(<o>, <object>)\nAND sliced(<o>)"}
COUNTER, CABINET, DRAWER, EMPTY = ("CounterTop_0000000a", "Cabinet_0000000b",
                                   "Drawer_0000000c", "Cabinet_0000000d")
SMALL = {"name": "small", "description": "four receptacles far apart",
         "robot_start": [4.5, 0.9, 3.0],
         "receptacles": [{"id": COUNTER, "type": "CounterTop", "position": [0.0, 0.9, 0.0]},
                         {"id": CABINET, "type": "Cabinet", "position": [3.0, 0.9, -0.3]},
                         {"id": DRAWER, "type": "Drawer", "position": [6.0, 0.9, 0.1]},
                         {"id": EMPTY, "type": "Cabinet", "position": [9.0, 0.9, -0.3]}],
         "objects": [{"id": "Knife_0000001a", "type": "Knife", "in": COUNTER},
                     {"id": "Fork_0000001b", "type": "Fork", "in": CABINET},
                     {"id": "Spoon_0000001c", "type": "Spoon", "in": DRAWER},
                     {"id": "Apple_0000001d", "type": "Apple", "in": DRAWER}],
         "open": []}


@pytest.fixture
def kitchen(tmp_path) -> KitchenSim:
    path = tmp_path / "small.json"
    path.write_text(json.dumps(SMALL), encoding="utf-8")
    env = KitchenSim()
    env.reset(load_scene_file(path))
    return env


def memory(families: list[str], steps: tuple[str, ...] = ()) -> ProceduralMemory:
    """The goal rules of `families` and the hand-written rules of `steps` families."""
    m = ProceduralMemory()
    for f in families:
        rule = goal_rule(GOALS[f], f, f.split()[0] + "_goal")
        rule.provenance = {"source": "goal"}
        m.add(rule)
    for p in ProceduralMemory.load(ruleset_path("handwritten")):
        if p.family in steps:
            m.add(p)
    return m


def request(env: KitchenSim, mem: ProceduralMemory, task: str) -> DecisionRequest:
    agent = Agent(mem, learn_utilities=False)
    agent.env_knowledge.update(env.observe())
    agent.stack = TaskStack()
    agent.stack.push(task, agent.state())
    return DecisionRequest(agent.situation(), agent.options(env), [], "no_rule", agent)


def decider(env: KitchenSim, mem: ProceduralMemory) -> LookAhead:
    goals = {p.family: p for p in mem.productions.values()
             if p.provenance.get("source") == "goal"}
    return LookAhead(env, goals.get, [*FAMILIES, SLICE])


def test_explore_is_a_move_then_an_open(kitchen):
    mem = memory([EXPLORE])
    la = decider(kitchen, mem)
    task = f"explore a/an {CABINET}"
    option, why, acceptable = la.choose(request(kitchen, mem, task))
    assert option == f"{MOTOR_PREFIX}move to {CABINET}"
    assert f"open {CABINET}" in why and "(2 options)" in why
    assert acceptable == [option]  # the search only copied the kitchen
    assert kitchen.location is None
    kitchen.step(f"move to {CABINET}")
    option, _why, acceptable = la.choose(request(kitchen, mem, task))
    assert option == f"{MOTOR_PREFIX}open {CABINET}" and acceptable == [option]
    kitchen.step(f"open {CABINET}")
    assert la.choose(request(kitchen, mem, task)) is None  # achieved: the goal rule's


def test_find_is_an_explore_subtask_and_every_unexplored_receptacle_is_acceptable(kitchen):
    mem = memory([EXPLORE, FIND], steps=(EXPLORE,))
    la = decider(kitchen, mem)
    option, why, acceptable = la.choose(request(kitchen, mem, "find a/an fork"))
    # only the search knows the fork is in this cabinet: exploring any receptacle the
    # robot has not explored is as good, as far as it can tell
    assert option == f"{SUBTASK_PREFIX}explore a/an {CABINET}", why
    explores = {o for o in acceptable if o.startswith(SUBTASK_PREFIX)}
    assert explores == {f"{SUBTASK_PREFIX}explore a/an {r}"
                        for r in (COUNTER, CABINET, DRAWER, EMPTY)}
    assert DONE not in acceptable
    # once the countertop is explored, exploring it again is not acceptable
    kitchen.step(f"move to {COUNTER}")
    option, _why, acceptable = la.choose(request(kitchen, mem, "find a/an fork"))
    assert option == f"{SUBTASK_PREFIX}explore a/an {CABINET}"
    assert f"{SUBTASK_PREFIX}explore a/an {COUNTER}" not in acceptable
    assert f"{SUBTASK_PREFIX}explore a/an {EMPTY}" in acceptable


def test_a_subtask_that_shows_nothing_new_is_answered_with_the_move_it_amounts_to(tmp_path):
    """Under a goal of exploring that asks for the contents seen from in front (Qwen's
    `fully_explored`), exploring a countertop seen from the one beside it is moving to
    it: the same state after either. The answer is the move (a rule for it still takes
    the robot back to the apple once that countertop counts as explored, where exploring
    it again does nothing); the explore stays acceptable."""
    near, beside, far = "CounterTop_0000000e", "CounterTop_0000000f", "Cabinet_00000010"
    scene = {"name": "beside", "description": "two countertops side by side",
             "robot_start": [4.5, 0.9, 3.0],
             "receptacles": [{"id": near, "type": "CounterTop", "position": [0.0, 0.9, 0.0]},
                             {"id": beside, "type": "CounterTop", "position": [1.0, 0.9, 0.0]},
                             {"id": far, "type": "Cabinet", "position": [6.0, 0.9, -0.3]}],
             "objects": [{"id": "Knife_0000002a", "type": "Knife", "in": near},
                         {"id": "Apple_0000002b", "type": "Apple", "in": beside}],
             "open": []}
    path = tmp_path / "beside.json"
    path.write_text(json.dumps(scene), encoding="utf-8")
    env = KitchenSim()
    env.reset(load_scene_file(path))
    mem = ProceduralMemory()
    for family, cond in ((EXPLORE, "IF fully_explored(<receptacle>)"), (SLICE, GOALS[SLICE])):
        rule = goal_rule(cond, family, family.split()[0] + "_goal")
        rule.provenance = {"source": "goal"}
        mem.add(rule)
    for p in ProceduralMemory.load(ruleset_path("handwritten")):
        if p.family == EXPLORE:
            mem.add(p)
    la = decider(env, mem)
    agent = Agent(mem, learn_utilities=False)
    agent.env_knowledge.update(env.observe())
    for step in (f"move to {near}", "pick up Knife_0000002a", f"move to {far}"):
        result = env.step(step)
        assert result.success
        agent.env_knowledge.update(result.observation)
    agent.stack = TaskStack()
    agent.stack.push("slice a/an apple", agent.state())
    req = DecisionRequest(agent.situation(), agent.options(env), [], "no_rule", agent)
    assert req.situation.env.receptacles[beside].explored == 1  # seen from beside it
    option, why, acceptable = la.choose(req)
    assert option == f"{MOTOR_PREFIX}move to {beside}", why
    assert f"{SUBTASK_PREFIX}explore a/an {beside}" in acceptable


def test_a_target_the_kitchen_lacks_is_looked_for_where_the_robot_has_not_looked(kitchen):
    mem = memory([EXPLORE, FIND], steps=(EXPLORE,))
    option, why, acceptable = decider(kitchen, mem).choose(
        request(kitchen, mem, "find a/an egg"))
    assert option.startswith(SUBTASK_PREFIX + "explore") and "has not seen" in why
    assert len([o for o in acceptable if o.startswith(SUBTASK_PREFIX)]) == 4


def test_finding_the_knife_or_the_apple_first_is_alike_while_neither_has_been_seen(kitchen):
    mem = memory([EXPLORE, FIND, SLICE], steps=(EXPLORE, FIND))
    option, why, acceptable = decider(kitchen, mem).choose(
        request(kitchen, mem, "slice a/an apple"))
    # the knife first is one option shorter here (the apple lies in the drawer the
    # search for the knife looks in first), which the robot cannot know
    assert option == f"{SUBTASK_PREFIX}find a/an knife" and "(4 options)" in why, why
    assert set(acceptable) == {f"{SUBTASK_PREFIX}find a/an knife",
                               f"{SUBTASK_PREFIX}find a/an apple"}


CLEAR = "clear the countertops"
CLEAR_GOAL = ("IF NOT (is_a(<c>, CounterTop) AND NOT explored(<c>))\n"
              "AND NOT (is_a(<c>, CounterTop) AND located_in(<o>, <c>) AND pickupable(<o>))")


def test_clearing_out_of_reach_answers_with_what_undoes_a_violation(kitchen):
    """Clearing's goal says what must not be; beyond the bound, a shortest sequence that
    leaves less of it violated is the answer: go to the countertop, then put the knife
    it shows away in/on a receptacle of a type the task does not name."""
    mem = memory([EXPLORE, FIND], steps=(EXPLORE, FIND))
    for p in ProceduralMemory.load(ruleset_path("handwritten")):
        if p.family == "pick and place a/an <object> in/on a/an <receptacle>":
            mem.add(p)
    goal = goal_rule(CLEAR_GOAL, CLEAR, "clear_goal")
    la = LookAhead(kitchen, {CLEAR: goal}.get,
                   [EXPLORE, FIND, "pick and place a/an <object> in/on a/an <receptacle>",
                    SLICE, CLEAR], max_depth=1)
    req = request(kitchen, mem, CLEAR)
    start = violations(goal, CLEAR, req.situation.env, req.agent.world)
    assert start == {(0, frozenset({("c", COUNTER)}))}  # the one countertop, unexplored
    option, why, acceptable = la.choose(req)
    # exploring the countertop is moving to it (the same state after either)
    assert option == f"{MOTOR_PREFIX}move to {COUNTER}" and "out of reach" in why
    assert f"{SUBTASK_PREFIX}explore a/an {COUNTER}" in acceptable
    # exploring a cabinet is told apart (its type is not the one clearing needs)
    assert not any(CABINET in o or DRAWER in o for o in acceptable), acceptable
    kitchen.step(f"move to {COUNTER}")
    req = request(kitchen, mem, CLEAR)
    k = req.situation.env
    assert puts_away("pick and place a/an knife in/on a/an cabinet",
                     "pick and place a/an <object> in/on a/an <receptacle>", k, {"countertop"})
    assert not puts_away("pick and place a/an fork in/on a/an cabinet",  # not on it
                         "pick and place a/an <object> in/on a/an <receptacle>", k,
                         {"countertop"})
    assert not puts_away("pick and place a/an knife in/on a/an countertop",
                         "pick and place a/an <object> in/on a/an <receptacle>", k,
                         {"countertop"})
    option, why, acceptable = la.choose(req)
    assert option.startswith(f"{SUBTASK_PREFIX}pick and place a/an knife in/on a/an "), why
    assert "holds" in why  # the last violation undone: the goal itself, one option away
    assert f"{MOTOR_PREFIX}pick up Knife_0000001a" not in acceptable  # held is not put away


def test_an_option_that_fails_does_not_hide_others_the_robot_tells_apart_from_it(kitchen):
    """Put-aways into a cabinet or a drawer are alike to the robot, and are tried one of
    the kind; where the first fails (these pick and place rules cannot put into a
    cabinet, nor go to a thing out of reach), the next is tried: moving to the
    countertop and putting the knife in the drawer is found."""
    place = "pick and place a/an <object> in/on a/an <receptacle>"
    mem = memory([EXPLORE, FIND], steps=(EXPLORE, FIND))
    for p in ProceduralMemory.load(ruleset_path("handwritten")):
        if p.family == place and p.name != "place_move_to_object":
            if p.name == "place_put":
                (p,) = compile_rules(p.source_text().replace(
                    "AND is_open(<r>)", "AND is_open(<r>)\nAND NOT is_a(<r>, Cabinet)"))
            mem.add(p)
    goal = goal_rule(CLEAR_GOAL, CLEAR, "clear_goal")
    la = LookAhead(kitchen, {CLEAR: goal}.get, [EXPLORE, FIND, place, SLICE, CLEAR],
                   max_depth=2)
    agent = Agent(mem, learn_utilities=False)
    agent.env_knowledge.update(kitchen.observe())
    for step in (f"move to {COUNTER}", f"move to {DRAWER}"):  # the knife seen, left
        agent.env_knowledge.update(kitchen.step(step).observation)
    agent.stack = TaskStack()
    agent.stack.push(CLEAR, agent.state())
    req = DecisionRequest(agent.situation(), agent.options(kitchen), [], "no_rule", agent)
    option, why, _acceptable = la.choose(req)
    assert option == f"{MOTOR_PREFIX}move to {COUNTER}", why
    assert "in/on a/an drawer" in why and "holds" in why


def test_progress_is_a_violation_undone_and_none_of_known_things_added():
    before = {(1, frozenset({("c", "C_1"), ("o", "A_1")})), (0, frozenset({("c", "C_2")}))}
    explored = {(1, frozenset({("c", "C_1"), ("o", "A_1")})),
                (1, frozenset({("c", "C_2"), ("o", "B_1")}))}  # B_1 first seen there
    assert progressed(before, explored, {"C_1", "C_2", "A_1"})
    back = {(0, frozenset({("c", "C_2")})), (1, frozenset({("c", "C_1"), ("o", "K_1")}))}
    assert not progressed(before, back, {"C_1", "C_2", "A_1", "K_1"})  # K_1 put back on
    assert not progressed(before, before, {"C_1", "C_2", "A_1"})


def test_a_task_may_name_the_very_thing_its_typed_slot_takes(kitchen):
    """A put-away rule names the thing it puts away by id (`pick and place a/an
    Knife_1 ...`): that is the thing, not a type word `knife1`."""
    kitchen.step(f"move to {COUNTER}")  # the knife lies there
    k = request(kitchen, memory([]), FIND).situation.env
    family = "pick and place a/an <object> in/on a/an <receptacle>"
    task = "pick and place a/an Knife_0000001a in/on a/an drawer"
    assert task_words(task, family, k) == ({"Knife_0000001a"}, {"drawer"})
    assert task_words(task, family) == (set(), {"knife0000001a", "drawer"})  # unknown


def test_no_goal_rule_no_answer(kitchen):
    mem = memory([EXPLORE])
    assert decider(kitchen, mem).choose(request(kitchen, mem, "find a/an fork")) is None


def test_the_look_ahead_needs_goal_rules_and_the_induce_writer(tmp_path):
    for s in (Settings(curriculum=FAMILIES, decider="lookahead", rule_writer="induce",
                       goal_rules=""),
              Settings(curriculum=FAMILIES, decider="lookahead", goal_rules="rank",
                       rule_writer="llm"),
              Settings(curriculum=FAMILIES, decider="search")):
        with pytest.raises(BootstrapError):
            Bootstrap(tmp_path, RecordedGoals(), s)


# ------------------------------------------------------------- bootstrap
DATA = Path(__file__).parent / "data" / "goals" / "rank.jsonl"
WITH_GOALS = (Path(__file__).parent / "data" / "goals" / "rank_with_goals.jsonl",
              Path(__file__).parent / "data" / "bootstrap" / "curriculum_with_goals.txt")
"""Qwen's goal scores recorded while the descriptions said when a task is achieved, and
that curriculum: with them Qwen ranks slicing's goal `sliced` (today's: `near`)."""
TASK_RE = re.compile(r'The robot\'s task is "(.+?)":')


class RecordedGoals(Backend):
    """Qwen2.5-Coder-1.5B's recorded goal scores: each question about a task is answered
    as the recording answered it about the task benchmarks/bench_goals.py posed for the
    same family (the bootstrap poses other instances)."""

    def __init__(self, recording: Path = DATA, curriculum: Path | None = None):
        cfg = parse_config({"id": "replay:qwen2.5-coder-1.5b", "backend": "replay",
                            "options": {"path": str(recording),
                                        "model": "qwen2.5-coder-1.5b"}}, "test")
        super().__init__(cfg)
        self.inner = ReplayBackend(cfg)
        self.families = load_curriculum()
        self.meanings = load_descriptions(curriculum)
        env = KitchenSim()
        self.posed = {}
        for fi, family in enumerate(self.families):  # as bench_goals.ask_goals does
            env.reset("train_kitchen", fi + 1)
            self.posed[family] = fill_family(family, env.world_state(), random.Random(fi + 1))
        self.questions = 0

    def generate_once(self, messages, constraint, params):
        raise AssertionError("the look-ahead asks the model nothing but goals")

    def score(self, messages, prefix, candidates):
        self.questions += 1
        task = TASK_RE.search(messages[-1].content).group(1)
        family = curriculum_family(task, self.families)
        meaning = self.meanings.get(family, "")
        for cond in goal_candidates(family):
            if goal_question(family, meaning, task, cond) == list(messages):
                return self.inner.score(goal_question(family, meaning, self.posed[family],
                                                      cond), prefix, candidates)
        raise AssertionError(f"not a goal question: {messages[-1].content[:200]}")


def bootstrap(out: Path, families: list[str], attempts: int,
              goals: tuple[Path, Path | None] = (DATA, None)) -> tuple[dict, RecordedGoals]:
    backend = RecordedGoals(*goals)
    s = Settings(scene="train_kitchen", curriculum=families, seed=0, max_attempts=attempts,
                 rule_writer="induce", goal_rules="rank", decider="lookahead", critic=False,
                 reward="env", descriptions=load_descriptions(goals[1]))
    return Bootstrap(out, backend, s).run(), backend


def learned_rules(out: Path) -> dict[str, list[str]]:
    by_family: dict[str, list[str]] = {}
    for p in ProceduralMemory.load(out):
        by_family.setdefault(p.family, []).append(p.provenance["source"])
    return by_family


@pytest.mark.slow  # a whole look-ahead bootstrap, ~8 s
def test_a_bootstrap_learns_explore_and_find_with_no_step_from_the_model(tmp_path):
    summary, backend = bootstrap(tmp_path, FAMILIES, 4)
    assert summary["families"] == {EXPLORE: {"result": "learned"},
                                   FIND: {"result": "learned"}}
    assert summary["llm_calls"] == backend.questions  # the goals' scoring calls alone
    ledger = [json.loads(x) for x in (tmp_path / "ledger.jsonl").read_text().splitlines()]
    assert {e["purpose"] for e in ledger} == {"goal"}
    rules = learned_rules(tmp_path)
    assert "induce" in rules[EXPLORE] and "induce" in rules[FIND]
    decided = [json.loads(x) for x in (tmp_path / "decisions.jsonl").read_text().splitlines()]
    assert decided and all(d["decided_by"] == "lookahead" for d in decided if "family" in d)
    state = json.loads((tmp_path / "state.json").read_text())
    assert state["settings"]["decider"] == "lookahead"
    finds = [e for e in state["episodes"] if e["family"] == FIND]
    assert [e["success"] for e in finds] == [True] * 4
    assert finds[2]["ended_by"] == "quit"  # the third attempt's target is absent
    assert finds[3]["decisions"] == 0  # the rules alone
    # the induced find rule explores receptacles of whatever type; what is explored
    # already it skips by a condition or because explore's goal rule holds there (the
    # engine refuses an achieved subtask): the fourth attempt took no decision
    (explore,) = [p for p in ProceduralMemory.load(tmp_path)
                  if p.family == FIND and p.rule.action.startswith(SUBTASK_PREFIX)]
    text = explore.source_text()
    assert "receptacle(<a1>)" in text and "Drawer" not in text and "Cabinet" not in text


@pytest.mark.slow
def test_a_bootstrap_learns_every_family_and_its_rules_clear_the_testing_kitchen(tmp_path):
    families = load_curriculum()
    summary, _backend = bootstrap(tmp_path, families, 6, WITH_GOALS)  # the right goals
    assert all(summary["families"][f] == {"result": "learned"} for f in families[:4])
    state = json.loads((tmp_path / "state.json").read_text())
    slices = [e for e in state["episodes"] if e["family"] == families[3]]
    assert slices and all(e["success"] for e in slices)
    clears = [e for e in state["episodes"] if e["family"] == CLEAR]
    assert sum(e["success"] for e in clears) >= 5  # 6 / 6 measured; 0 / 6 before the
    # look-ahead's clearing work
    # clearing's rules say what their own things are like (Inducer.own_first): it goes to
    # countertops (exploring one is moving to it) and puts away what lies where it stands
    (move,) = [p for p in ProceduralMemory.load(tmp_path)
               if p.family == CLEAR and p.rule.action.startswith(MOTOR_PREFIX + "move to")]
    assert "is_a(<a1>, CounterTop)" in move.source_text()
    (away,) = [p for p in ProceduralMemory.load(tmp_path) if p.family == CLEAR
               and p.rule.action.startswith(SUBTASK_PREFIX + "pick and place")]
    assert "located_in(<a1>, <a1_in>)" in away.source_text()
    results = evaluate(EvalRequest(out=tmp_path / "eval", rules=str(tmp_path)),
                       progress=lambda *a: None)["results"]
    got = {r["task"]: (r["success"], r["trials"]) for r in results}
    assert got["find a/an <object>"] == (15, 15), got
    assert got["slice a/an <object>"][0] >= 14, got  # 15 measured (12 before a receptacle's
    # contents were a condition and a one-step subtask its step)
    assert got[CLEAR][0] >= 13, got  # of 15 objects (15 measured; 10 before the goal rule's
    # done came first, 0 before the clearing work)
