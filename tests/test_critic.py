"""The critic: its grammar, its verdict parser, and its verdicts applied."""

from __future__ import annotations

import json

import pytest
from learn_helpers import (
    CRIT,
    FIND,
    NAMES,
    PAPER_CURRICULUM,
    _caller,
    accepts,
    code_reply,
    gbnf_as_lark,
    gbnf_compiles,
    lark_compiles,
)

from cogagent.learn.critic import critic_grammar, critique_family, parse_critique
from cogagent.learn.log import RunLog
from cogagent.productions.memory import ProceduralMemory, ruleset_path


def test_critic_grammar_compiles_and_accepts_its_replies():
    lark_compiles(critic_grammar(NAMES, "lark"))
    gbnf_compiles(critic_grammar(NAMES, "gbnf"))
    for g in (critic_grammar(NAMES, "lark"), gbnf_as_lark(critic_grammar(NAMES, "gbnf"))):
        assert accepts(g, CRIT)
        assert not accepts(g, CRIT.replace("find_quit: remove", "find_quit: maybe"))
        # a removal must say why
        assert not accepts(g, CRIT.replace(": quitting ends a task that can be done", ""))
        assert not accepts(g, CRIT.replace("find_done: keep\n", ""))
        assert not accepts(g, CRIT.replace("find_done", "find_gone"))


def test_parse_critique():
    c = parse_critique(CRIT, NAMES)
    assert c.end_condition == "the object is in view"
    assert c.verdicts == {"find_done": ("keep", ""),
                          "find_quit": ("remove", "quitting ends a task that can be done"),
                          "find_move": ("modify", "IF it is known THEN move there")}


@pytest.mark.parametrize("text, match", [
    (CRIT.replace("find_done: keep\n", ""), r"no verdict for rule\(s\) \['find_done'\]"),
    (CRIT.replace("find_quit: remove", "find_quit: maybe"), "bad verdict line"),
    (CRIT.replace("find_quit: remove", "find_quit: modify:"), "bad verdict line"),
    (CRIT.replace(": quitting ends a task that can be done", ""), "bad verdict line"),
    (CRIT.replace("[Verdicts]\n", ""), r"\[Verdicts\]"),
    (CRIT.removesuffix("[End]"), r"\[End\]"),
    (CRIT.replace("the object is in view", " "), "end condition is empty"),
    (CRIT.replace("find_quit: remove", "find_quit: remove: no\nslice_done: remove"),
     "'slice_done': give one verdict for each of"),
    (CRIT.replace("find_quit: remove", "find_quit: keep\nfind_quit: remove"),
     "'find_quit': give one verdict"),
])
def test_parse_critique_errors(text, match):
    with pytest.raises(ValueError, match=match):
        parse_critique(text, NAMES)


def test_critic_verdicts_are_applied(tmp_path):
    mem = ProceduralMemory.load(ruleset_path("handwritten"))
    mem.path = None
    names = sorted(p.name for p in mem if p.family == FIND)
    assert names == ["find_done", "find_explore_nearest", "find_move_to_known", "find_quit"]
    reply = ("[End Condition]\nan object of the type is in view or in the gripper\n[Verdicts]\n"
             "find_done: keep\nfind_explore_nearest: keep\n"
             "find_move_to_known: modify: IF it is known where it is THEN move there\n"
             "find_quit: remove: the robot can always look further\n[End]")
    new = ('RULE go_there\nFAMILY "find a/an <object>"\nIF is_a(<o>, <object>)\n'
           "AND located_in(<o>, <l>)\nAND receptacle(<l>)\nTHEN motor action: move to <l>\n")
    call, backend = _caller([reply, code_reply(new)])
    crit = critique_family(call, FIND, PAPER_CURRICULUM, mem, RunLog(tmp_path))
    assert crit.end_condition == "an object of the type is in view or in the gripper"
    after = sorted(p.name for p in mem if p.family == FIND)
    assert after == ["find_done", "find_explore_nearest", "find_move_to_known_m"]
    assert mem.productions["find_move_to_known_m"].provenance["modified_from"] \
        == "find_move_to_known"
    assert "clear_done" in mem.productions and not backend.replies
    events = [json.loads(x) for x in (tmp_path / "events.jsonl").read_text().splitlines()]
    assert {"event": "rule_removed", "family": FIND, "rule": "find_quit",
            "reason": "the robot can always look further"} in events
