"""Writing a rule: its text and layout, replay validation of a written rule, revisions
against a scripted model, and which curriculum family a task is of."""

from __future__ import annotations

import pytest
from cogagent.backends import Message
from learn_helpers import (
    FIND,
    GRAB,
    PAPER_CURRICULUM,
    _caller,
    _free_text,
    code_reply,
    kitchen_situation,
)

from cogagent.learn.rulegen import (
    CODE_SECTIONS,
    ENGLISH_SECTIONS,
    REVISION_SECTIONS,
    _check_layout,
    check_rule,
    curriculum_family,
    rule_text,
    write_rule,
)
from cogagent.productions.base import DONE
from cogagent.productions.memory import ProceduralMemory


def test_rule_text_and_layout():
    reply = code_reply(GRAB)
    assert rule_text(reply) == GRAB
    assert _check_layout(CODE_SECTIONS, reply) is None
    assert "[Precondition Relation]" in _check_layout(
        CODE_SECTIONS, reply.replace("[Precondition Relation]\n", ""))
    assert _check_layout(CODE_SECTIONS, reply.removesuffix("[End]")) \
        == "the reply must end with [End]"
    assert "[Rule]" in _check_layout(CODE_SECTIONS, reply.replace("[Rule]\n", ""))
    # Sections out of order are missing "in this order".
    swapped = reply.replace("[Variable Bindings]", "[X]").replace("[Precondition Test]",
                                                                  "[Variable Bindings]")
    assert _check_layout(CODE_SECTIONS, swapped) is not None
    with pytest.raises(ValueError, match=r"\[Rule\]"):
        rule_text("[Variable Bindings]\nx\n[End]")


def test_check_rule_accepts_a_rule_that_reproduces_the_choice(kitchen):
    _env, _agent, sit, apple, _counter = kitchen
    c = check_rule(code_reply(GRAB), FIND, sit, f"motor action: pick up {apple}")
    assert c.error == "" and c.production is not None
    assert c.production.name == "grab_it" and c.production.family == FIND


@pytest.mark.parametrize("rule, start", [
    (GRAB.replace("visible(<o>)", "holding(<o>)"), "precondition does not hold: "),
    (GRAB.replace("IF ", "IFF "), "RuleError: "),
    (GRAB.replace("pick up <o>", "fly to <o>"), "RuleError: "),
    (GRAB.replace('FAMILY "find a/an <object>"', 'FAMILY "slice a/an <object>"'),
     "the rule's FAMILY is 'slice a/an <object>', expected 'find a/an <object>'"),
    (GRAB + "\n" + GRAB.replace("grab_it", "grab_two"), "expected exactly one rule, got 2"),
])
def test_check_rule_says_why_it_fails(kitchen, rule, start):
    _env, _agent, sit, apple, _counter = kitchen
    c = check_rule(code_reply(rule), FIND, sit, f"motor action: pick up {apple}")
    assert c.error.startswith(start), c.error


def test_check_rule_wrong_action_shows_what_the_rule_gives(kitchen):
    _env, _agent, sit, apple, _counter = kitchen
    bowl = next(o for o, k in sit.env.objects.items() if k.type == "Bowl")
    c = check_rule(code_reply(GRAB), FIND, sit, f"motor action: pick up {bowl}")
    assert c.error == f"precondition holds, action: motor action: pick up {apple}"
    # The task binds <object>: under another task the same rule does not hold.
    env2, _a2, sit2, _apple2, _c2 = kitchen_situation("find a/an bowl")
    assert check_rule(code_reply(GRAB), FIND, sit2, f"motor action: pick up {bowl}").error == ""
    assert check_rule(code_reply(GRAB), FIND, sit, DONE).error.startswith(
        "precondition holds, action: ")


MOVE_TO_COUNTER = ('RULE to_counter\nFAMILY "find a/an <object>"\nDESCRIPTION "go to a counter"\n'
                   "IF is_a(<c>, CounterTop)\nAND NOT at(<c>)\n"
                   "THEN motor action: move to <c>\n")


def test_check_rule_accepts_another_thing_of_the_chosen_type_first(kitchen):
    """The engine binds the nearest thing first; a rule that holds for the chosen thing
    and would first act on another of its type explains the choice. One that would
    first act on a thing of another type, or does not hold for the chosen one, does not."""
    _env, _agent, sit, _apple, counter = kitchen
    counters = [r for r in sit.receptacles_by_distance
                if sit.env.type_of(r) == "CounterTop" and r != counter]
    assert len(counters) >= 2, "the training kitchen has three countertops"
    near, far = counters[0], counters[-1]
    assert check_rule(code_reply(MOVE_TO_COUNTER), FIND, sit,
                      f"motor action: move to {near}").error == ""
    c = check_rule(code_reply(MOVE_TO_COUNTER), FIND, sit, f"motor action: move to {far}")
    assert c.error == "" and c.production is not None
    assert c.production.apply() == f"motor action: move to {near}"  # first binding kept
    # The counter the robot stands at fails NOT at(<c>): no binding gives that choice.
    assert check_rule(code_reply(MOVE_TO_COUNTER), FIND, sit,
                      f"motor action: move to {counter}").error == \
        f"precondition holds, action: motor action: move to {near}"
    anything = MOVE_TO_COUNTER.replace("is_a(<c>, CounterTop)", "receptacle(<c>)")
    nearest = next(r for r in sit.receptacles_by_distance if r != counter)
    assert sit.env.type_of(nearest) != "CounterTop", "the nearest receptacle is no counter"
    assert check_rule(code_reply(anything), FIND, sit, f"motor action: move to {far}").error \
        == f"precondition holds, action: motor action: move to {nearest}"


def test_check_rule_binds_the_nearest_thing_whose_action_can_be_taken_now(kitchen):
    """Without NOT at(<c>) the nearest counter is the one the robot stands at: moving
    there is no option now, so the rule binds the next counter, as the engine does; a rule
    whose every binding is such a move does not give the choice."""
    env, agent, sit, _apple, counter = kitchen
    legal = agent.options(env)
    here = MOVE_TO_COUNTER.replace("AND NOT at(<c>)\n", "")
    others = [r for r in sit.receptacles_by_distance
              if sit.env.type_of(r) == "CounterTop" and r != counter]
    near, far = others[0], others[-1]
    assert f"motor action: move to {counter}" not in legal
    assert f"motor action: move to {far}" in legal
    c = check_rule(code_reply(here), FIND, sit, f"motor action: move to {far}", legal)
    assert c.error == "" and c.production is not None
    assert c.production.apply() == f"motor action: move to {near}"
    # without the options (a situation of unknown possibilities) the first binding is here
    c = check_rule(code_reply(here), FIND, sit, f"motor action: move to {far}")
    assert c.error == "" and c.production.apply() == f"motor action: move to {counter}"
    stay = here.replace("IF is_a(<c>, CounterTop)", "IF at(<c>)")
    assert "IF at(<c>)" in stay
    assert check_rule(code_reply(stay), FIND, sit, f"motor action: move to {far}", legal
                      ).error == f"precondition holds, action: motor action: move to {counter}"


def test_curriculum_family():
    assert curriculum_family("find a/an apple", PAPER_CURRICULUM) == FIND
    assert curriculum_family("  Find a/an Apple ", PAPER_CURRICULUM) == FIND
    assert curriculum_family("pick and place a/an apple in/on a/an fridge", PAPER_CURRICULUM) \
        == "pick and place a/an <object> in/on a/an <receptacle>"
    assert curriculum_family("explore a/an Fridge_d90c928b", PAPER_CURRICULUM) \
        == "explore a/an <receptacle>"
    assert curriculum_family("clear the countertops", PAPER_CURRICULUM) == "clear the countertops"
    assert curriculum_family(" dance ", PAPER_CURRICULUM) == "dance"


def test_write_rule_revises_then_learns_or_discards(kitchen):
    _env, _agent, sit, apple, _counter = kitchen
    act = f"motor action: pick up {apple}"
    exchange = [Message("system", "s"), Message("user", "u"), Message("assistant", "a")]
    bad = code_reply(GRAB.replace("visible(<o>)", "holding(<o>)"))
    call, backend = _caller([_free_text(ENGLISH_SECTIONS), bad,
                             code_reply(GRAB, REVISION_SECTIONS)])
    mem = ProceduralMemory()
    out = write_rule(call, exchange, sit, act, FIND, PAPER_CURRICULUM, mem, scale=0.5)
    assert out.status == "learned" and out.production.name == "grab_it"
    assert out.errors == ["precondition does not hold: condition 2 does not hold: "
                          "holding(<o>)"]
    assert out.production.provenance["revisions"] == 1
    assert out.english == "note on generalized rule"
    revision_prompt = backend.prompts[-1][-1].content
    assert act in revision_prompt and "holding(<o>)" in revision_prompt
    assert [e.purpose for e in call.ledger.entries] == ["rule_description", "rule_code",
                                                        "revision"]
    mem.add(out.production)
    call, _ = _caller([_free_text(ENGLISH_SECTIONS), code_reply(GRAB)])
    again = write_rule(call, exchange, sit, act, FIND, PAPER_CURRICULUM, mem)
    assert again.status == "duplicate" and again.production is out.production
    bad_revision = code_reply(GRAB.replace("visible(<o>)", "holding(<o>)"), REVISION_SECTIONS)
    call, _ = _caller([_free_text(ENGLISH_SECTIONS), bad, bad_revision, bad_revision])
    lost = write_rule(call, exchange, sit, act, FIND, PAPER_CURRICULUM, mem, max_revisions=2)
    assert lost.status == "discarded" and len(lost.errors) == 3
