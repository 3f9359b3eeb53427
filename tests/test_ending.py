"""Ending rules from a goal condition the model states (learn.ending, issue 15 part 3):
the done rule and the quit rule it implies, the checks that reject a wrong goal, and a
bootstrap that learns them from a scripted reply."""

from __future__ import annotations

import json

import pytest
from cogagent.backends import Completion, TokenLedger
from cogagent.backends.base import Backend
from cogagent.backends.config import ModelConfig
from learn_helpers import kitchen_situation
from scripted import ScriptedBackend

from cogagent.knowledge.environment import EnvironmentKnowledge
from cogagent.knowledge.world import WorldKnowledge
from cogagent.learn.bootstrap import Bootstrap, Settings
from cogagent.learn.caller import ModelCaller
from cogagent.learn.curriculum import load_descriptions
from cogagent.learn.ending import (
    GoalLearner,
    goal_constraint,
    goal_rule,
    holds,
    load_goals,
    quit_rules,
)
from cogagent.learn.ending import goal_candidates as goal_rank_candidates
from cogagent.productions.base import DONE, QUIT
from cogagent.productions.memory import ProceduralMemory
from cogagent.productions.rule_lang import RuleError
from cogagent.sim.kitchen import KitchenSim

FIND = "find a/an <object>"
SLICE = "slice a/an <object>"
FIND_GOAL = "IF is_a(<o>, <object>)\nAND in_gripper_or_view(<o>)\n"


def start_knowledge(seed: int = 0) -> EnvironmentKnowledge:
    k = EnvironmentKnowledge()
    k.update(KitchenSim().reset("train_kitchen", seed))
    return k


def learner(replies, memory=None):
    backend = ScriptedBackend(replies)
    call = ModelCaller(backend, TokenLedger())
    return GoalLearner(call, memory or ProceduralMemory(), WorldKnowledge(),
                       load_descriptions(), {}), backend


def test_a_goal_condition_becomes_a_done_rule_and_a_quit_rule():
    memory = ProceduralMemory()
    goal = goal_rule(FIND_GOAL, FIND, "find_goal")
    assert goal.rule.action == DONE and goal.family == FIND
    (quit_,) = quit_rules(goal, FIND, memory)
    assert quit_.rule.action == QUIT
    assert [c.text() for c in quit_.rule.conditions] == [
        "NOT is_a(<x>, <object>)", "NOT (receptacle(<r>) AND NOT explored(<r>))"]
    # a slot that names the very thing (explore's receptacle) has nowhere else to be
    explore = goal_rule("IF fully_explored(<receptacle>)", "explore a/an <receptacle>", "e")
    assert quit_rules(explore, "explore a/an <receptacle>", memory) == []


def test_the_done_rule_holds_where_the_target_is_in_view():
    _env, _agent, sit, _apple, _counter = kitchen_situation("find a/an apple")
    goal = goal_rule(FIND_GOAL, FIND, "find_goal")
    assert holds(goal, "find a/an apple", sit.env, WorldKnowledge())
    assert not holds(goal, "find a/an mug", sit.env, WorldKnowledge())


@pytest.mark.parametrize("reply, problem", [
    ("IF is_a(Apple_1a2b3c4d, <object>)", "id"),
    ("is_a(<o>, <object>)", "IF"),
    ("IF sliced(<o>)\nAND is_a(<o>, <kind>)", "names <object>"),
    ("IF cut(<o>)\nAND is_a(<o>, <object>)", "cut"),
])
def test_a_goal_that_names_an_id_or_does_not_compile_is_refused(reply, problem):
    with pytest.raises(RuleError) as e:
        goal_rule(reply, SLICE, "slice_goal")
    assert problem in str(e.value)
    assert goal_constraint(SLICE).validate(reply) is not None


def test_a_goal_true_at_the_start_is_asked_again_with_the_counter_example():
    early = "IF NOT (is_a(<o>, <object>) AND sliced(<o>))\n"  # nothing is sliced yet
    gl, backend = learner([early, FIND_GOAL])
    gl.before_episode(FIND, "find a/an apple", start_knowledge())
    g = gl.goals[FIND]
    assert g.condition == FIND_GOAL.strip() and g.asks == 2
    assert "true at the start" in g.tried[0]["why"]
    second = backend.prompts[1][-1].content
    assert "Not this, which was wrong (true at the start of 'find a/an apple'" in second
    assert early in second
    assert [gl.memory.productions[n].rule.action for n in g.rules] == [DONE, QUIT]
    assert gl.memory.productions[g.rules[0]].provenance["source"] == "goal"
    assert gl.ending_families() == {FIND}


def test_the_asks_are_bounded():
    gl, _ = learner(["IF NOT (is_a(<o>, <object>) AND sliced(<o>))\n"] * 5)
    gl.before_episode(FIND, "find a/an apple", start_knowledge())
    g = gl.goals[FIND]
    assert g.asks == 3 and not g.condition and not gl.memory.productions
    gl.before_episode(FIND, "find a/an apple", start_knowledge())  # no more asks
    assert g.asks == 3


def test_a_goal_that_ended_an_episode_short_of_its_goal_is_removed():
    # slicing's goal stated as "an apple is in view" holds before anything is sliced
    gl, _ = learner(["IF is_a(<o>, <object>)\nAND in_gripper_or_view(<o>)\n"])
    gl.before_episode(SLICE, "slice a/an mug", start_knowledge())
    g = gl.goals[SLICE]
    assert g.condition
    done_rule = g.rules[0]
    gl.after_episode(SLICE, "slice a/an apple", "done", done_rule, False, None)
    assert not g.condition and not gl.memory.productions
    assert "where the goal was not reached" in g.tried[-1]["why"]
    assert gl.ending_families() == set()


def test_a_goal_false_where_the_episode_ended_well_is_removed():
    _env, _agent, sit, _apple, _counter = kitchen_situation("find a/an apple")
    gl, _ = learner(["IF is_a(<o>, <object>)\nAND holding(<o>)\n"])
    gl.before_episode(FIND, "find a/an apple", start_knowledge())
    assert gl.goals[FIND].condition
    # the episode ended `done` (another rule's) with the apple in view, not held
    gl.after_episode(FIND, "find a/an apple", "done", "find_other", True, sit.env)
    assert not gl.goals[FIND].condition
    assert "false where" in gl.goals[FIND].tried[-1]["why"]


def test_the_checkpoint_form_round_trips():
    gl, _ = learner([FIND_GOAL])
    gl.before_episode(FIND, "find a/an apple", start_knowledge())
    again = load_goals(json.loads(json.dumps({f: g.to_dict() for f, g in gl.goals.items()})))
    assert again == gl.goals
    assert load_goals(["not", "a", "dict"]) == {}


def test_a_bootstrap_learns_the_ending_rules_from_one_reply_per_family(tmp_path):
    """The rules teacher decides the steps; the scripted model states each goal once."""
    explore = "explore a/an <receptacle>"
    s = Settings(scene="train_kitchen", curriculum=[explore, FIND], seed=0, max_attempts=3,
                 rule_writer="induce", teacher="handwritten", goal_rules="state", critic=False,
                 reward="env")
    backend = ScriptedBackend(["IF fully_explored(<receptacle>)\n", FIND_GOAL])
    Bootstrap(tmp_path, backend, s).run()
    assert len(backend.prompts) == 2
    memory = ProceduralMemory.load(tmp_path)
    by_source = {p.name: p.provenance["source"] for p in memory}
    assert by_source["find_goal"] == "goal" and by_source["find_quit_no_object"] == "goal"
    assert by_source["explore_goal"] == "goal"
    state = json.loads((tmp_path / "state.json").read_text())
    assert state["goals"][FIND]["condition"] == FIND_GOAL.strip()
    finds = [e for e in state["episodes"] if e["family"] == FIND]
    assert [e["success"] for e in finds] == [True, True, True]
    assert finds[2]["ended_by"] == "quit"  # the third attempt's target is absent
    steps = [json.loads(x) for x in
             (tmp_path / "logs" / "steps.jsonl").read_text().splitlines()]
    ended = {(e["attempt"], e["production"]) for e in steps
             if e["family"] == FIND and ">" not in e["stack"] and e["action"] in (DONE, QUIT)}
    assert (2, "find_goal") in ended and (3, "find_quit_no_object") in ended
    ledger = [json.loads(x) for x in (tmp_path / "ledger.jsonl").read_text().splitlines()]
    assert [e["purpose"] for e in ledger] == ["goal", "goal"]


class YesNoScores(Backend):
    """Scores 'yes' above 'no' by how much of each question's phrase `prefer` says."""

    def __init__(self, prefer: dict[str, float]):
        super().__init__(ModelConfig(id="scorer", backend="scripted", source="test"))
        self.prefer = prefer
        self.questions: list[str] = []

    def generate_once(self, messages, constraint, params):
        raise AssertionError("the rank way generates nothing")

    def score(self, messages, prefix, candidates):
        q = messages[-1].content
        self.questions.append(q)
        margin = max([v for k, v in self.prefer.items() if k in q] or [-1.0])
        lps = [[margin / 2], [-margin / 2]] if candidates == ["yes", "no"] else None
        return Completion("", 50, 0, 40, 0.01, "score", "scorer", "scripted",
                          extra={"logprobs": lps})


def test_the_rank_way_tries_the_candidates_the_model_prefers_first():
    backend = YesNoScores({"field of view or gripper": 4.0, "field of view now": 2.0})
    call = ModelCaller(backend, TokenLedger())
    gl = GoalLearner(call, ProceduralMemory(), WorldKnowledge(), load_descriptions(), {},
                     way="rank")
    gl.before_episode(FIND, "find a/an apple", start_knowledge())
    g = gl.goals[FIND]
    assert len(backend.questions) == len(goal_rank_candidates(FIND)) == g.asks
    assert 'The robot\'s task is "find a/an apple"' in backend.questions[0]
    assert g.condition == FIND_GOAL.strip()
    assert [c for c, _m in g.ranked[:2]] == [FIND_GOAL.strip(),
                                             "IF is_a(<o>, <object>)\nAND visible(<o>)"]
    gl.after_episode(FIND, "find a/an apple", "done", g.rules[0], False, None)
    gl.before_episode(FIND, "find a/an apple", start_knowledge())
    assert g.condition == "IF is_a(<o>, <object>)\nAND visible(<o>)"
    assert len(backend.questions) == g.asks  # ranked once, not asked again
    assert {e.purpose for e in call.ledger.entries} == {"goal"}


class ChoiceScores(YesNoScores):
    """YesNoScores, and for a lettered question the letter of the line saying `right`,
    with a pull towards the letter A (a small model's habit)."""

    def __init__(self, prefer, right: str):
        super().__init__(prefer)
        self.right = right
        self.choices: list[str] = []

    def score(self, messages, prefix, candidates):
        if candidates == ["yes", "no"]:
            return super().score(messages, prefix, candidates)
        q = messages[-1].content
        self.choices.append(q)
        lines = {ln[0]: ln for ln in q.splitlines() if ln[:2] in ("A.", "B.", "C.", "D.")}
        lps = [[(2.0 if self.right in lines[c] else 0.0) + (1.5 if c == "A" else 0.0)]
               for c in candidates]
        return Completion("", 50, 0, 40, 0.01, "score", "scorer", "scripted",
                          extra={"logprobs": lps})


def test_the_compare_way_asks_a_close_call_again_as_one_question():
    """Yes/no margins within CLOSE of the best are a close call: one lettered question
    among them, once in each order, reorders them; a clear lead is asked nothing more."""
    slice_ = "slice a/an <object>"
    prefer = {"field of view or gripper": 0.30, "within 1.6 meters": 0.25,
              "has been sliced": 0.1}
    backend = ChoiceScores(prefer, "has been sliced")
    call = ModelCaller(backend, TokenLedger())
    gl = GoalLearner(call, ProceduralMemory(), WorldKnowledge(), load_descriptions(), {},
                     way="compare")
    gl.before_episode(slice_, "slice a/an apple", start_knowledge())
    g = gl.goals[slice_]
    assert g.condition == "IF is_a(<o>, <object>)\nAND sliced(<o>)"
    assert len(backend.choices) == 3  # three candidates within CLOSE, each order once
    assert all("Which of these says that the task has been achieved?" in q
               and "A. " in q and "C. " in q and "D. " not in q for q in backend.choices)
    firsts = {q.split("A. ", 1)[1].splitlines()[0] for q in backend.choices}
    assert len(firsts) == 3  # every candidate stood first once
    assert g.asks == len(goal_rank_candidates(slice_)) + 3
    # the rank way keeps the yes/no order
    rank = GoalLearner(ModelCaller(ChoiceScores(prefer, "has been sliced"), TokenLedger()),
                       ProceduralMemory(), WorldKnowledge(), load_descriptions(), {},
                       way="rank")
    rank.before_episode(slice_, "slice a/an apple", start_knowledge())
    assert rank.goals[slice_].condition == "IF is_a(<o>, <object>)\nAND in_gripper_or_view(<o>)"
    # a clear lead: no question
    clear = ChoiceScores({"field of view or gripper": 4.0}, "has been sliced")
    gl = GoalLearner(ModelCaller(clear, TokenLedger()), ProceduralMemory(), WorldKnowledge(),
                     load_descriptions(), {}, way="compare")
    gl.before_episode(FIND, "find a/an apple", start_knowledge())
    assert clear.choices == [] and gl.goals[FIND].condition == FIND_GOAL.strip()


def test_a_backend_that_cannot_score_states_the_goal_instead():
    gl = GoalLearner(ModelCaller(ScriptedBackend([FIND_GOAL]), TokenLedger()),
                     ProceduralMemory(), WorldKnowledge(), load_descriptions(), {}, way="rank")
    assert gl.way == "state"
    gl.before_episode(FIND, "find a/an apple", start_knowledge())
    assert gl.goals[FIND].condition == FIND_GOAL.strip()


def test_a_ranked_goal_true_at_the_start_stays_unless_it_holds_whatever_the_task_names():
    """A task can be posed achieved already (TextWorld shows the whole room): the model's
    best goal, true at the start of `find a/an apple` with the apple in view, stays (it
    used to be refused, and the next candidate taken), and before_episode says the task
    was achieved at its start (the bootstrap then does not count the attempt as learned).
    A goal that holds whatever the task names is refused (the `state` way's is at once)."""
    backend = YesNoScores({"field of view or gripper": 4.0, "field of view now": 2.0})
    gl = GoalLearner(ModelCaller(backend, TokenLedger()), ProceduralMemory(), WorldKnowledge(),
                     load_descriptions(), {}, way="rank")
    _env, _agent, sit, apple, _counter = kitchen_situation("find a/an apple")
    in_view = sit.env
    other = next(o.type for o in in_view.objects.values()
                 if o.visible and o.id != apple and o.type != "Apple")
    assert gl.before_episode(FIND, "find a/an apple", in_view) is True
    g = gl.goals[FIND]
    assert g.condition == FIND_GOAL.strip() and not g.tried
    assert gl.before_episode(FIND, f"find a/an {other.lower()}", in_view) is True
    assert gl.before_episode(FIND, "find a/an apple", start_knowledge()) is False
    assert g.condition == FIND_GOAL.strip() and not g.tried
    trivial = goal_rule("IF NOT (is_a(<o>, <object>) AND sliced(<o>))", FIND, "t")
    assert gl._refuted_at_start(trivial, FIND, "find a/an apple", in_view) == (
        "true at the start of 'find a/an apple', before anything was done")
    assert gl._refuted_at_start(gl.memory.productions[g.rules[0]], FIND, "find a/an apple",
                                in_view) == ""
