"""The rule-reply grammars (compiled by llguidance; GBNF through llguidance's GBNF reader,
which ends a rule at a newline as llama.cpp does), action shapes, and the facts shown."""

from __future__ import annotations

import json
import re
from dataclasses import replace

import pytest
from cogagent.backends import SectionReply
from learn_helpers import (
    CRIT,
    FIND,
    GRAB,
    NAMES,
    PAPER_CURRICULUM,
    accepts,
    code_reply,
    gbnf_as_lark,
    gbnf_compiles,
    lark_compiles,
)

from cogagent.learn.critic import critic_grammar
from cogagent.learn.prompts import facts_now, lifted_names, section_hint
from cogagent.learn.rulegen import (
    CODE_SECTIONS,
    REVISION_SECTIONS,
)
from cogagent.learn.selection import (
    OPTION_SECTION,
    scaled_sections,
)
from cogagent.productions.base import DONE, QUIT
from cogagent.productions.grammar import action_shape, rule_grammar, rule_reply_grammar

ACTIONS = [None, "motor action: pick up Apple_da2a7bac",
           "motor action: put Apple_da2a7bac in Fridge_d90c928b",
           "motor action: toggle on Faucet_91833065", DONE, QUIT,
           "attend to subtask: explore a/an Fridge_d90c928b",
           "attend to subtask: pick and place a/an apple in/on a/an fridge"]


@pytest.mark.parametrize("action", ACTIONS)
def test_rule_reply_grammar_compiles_in_both_forms(action):
    for sections in (CODE_SECTIONS, REVISION_SECTIONS):
        lark_compiles(rule_reply_grammar(sections, FIND, PAPER_CURRICULUM, form="lark",
                                         action=action))
        gbnf_compiles(rule_reply_grammar(sections, FIND, PAPER_CURRICULUM, form="gbnf",
                                         action=action))
    lark_compiles(rule_grammar(FIND, [], form="lark", action=action))  # nothing learned
    gbnf_compiles(rule_grammar(FIND, [], form="gbnf", action=action))


def test_action_shape_strings():
    # a motor action's arguments are variables: a rule never names an id
    fams = PAPER_CURRICULUM
    assert action_shape("motor action: pick up Apple_1", fams, form="lark") \
        == '"motor action: pick up " VAR'
    assert action_shape("motor action: put A_1 in Fridge_1", fams, form="gbnf") \
        == '"motor action: put " var " in " var'
    assert action_shape("motor action: put A_1 on CounterTop_1", fams, form="lark") \
        == '"motor action: put " VAR " on " VAR'
    assert action_shape("motor action: toggle off Faucet_1", fams, form="gbnf") \
        == '"motor action: toggle off " var'
    assert action_shape(DONE, fams, form="lark") == json.dumps(DONE)
    sub = action_shape("attend to subtask: explore a/an Fridge_1", fams, form="gbnf")
    assert sub == '"attend to subtask: " ("explore a/an " (var | const | word))'
    assert "WORD" in action_shape("attend to subtask: find a/an apple", fams, form="lark")
    with pytest.raises(ValueError, match="unknown motor action"):
        action_shape("motor action: fly to Fridge_1", fams, form="lark")
    with pytest.raises(ValueError, match="not an option"):
        action_shape("dance", fams, form="lark")


RULE_HEAD = 'RULE grab\nFAMILY "find a/an <object>"\nIF is_a(<o>, <object>)\nAND visible(<o>)\n'


@pytest.mark.parametrize("form", ["lark", "gbnf"])
def test_narrowed_action_really_narrows(form):
    act = "motor action: pick up Apple_da2a7bac"

    def grammar(action):
        g = rule_grammar(FIND, PAPER_CURRICULUM, form=form, action=action)
        return g if form == "lark" else gbnf_as_lark(g)

    narrow, wide = grammar(act), grammar(None)
    for then, ok in [("motor action: pick up <o>", True),
                     ("motor action: pick up Apple_da2a7bac", False),  # an id
                     ("motor action: pick up Apple", False),  # a type
                     ("motor action: open <o>", False), (DONE, False),
                     ("attend to subtask: find a/an <o>", False),
                     ("motor action: pick up <o> and run", False)]:
        assert accepts(narrow, RULE_HEAD + f"THEN {then}\n") is ok, then
    assert accepts(wide, RULE_HEAD + "THEN motor action: open <o>\n")
    assert accepts(wide, RULE_HEAD + "THEN attend to subtask: find a/an <o>\n")
    # A thing is a variable in conditions too; a type goes only where types go.
    assert not accepts(wide, 'RULE grab\nFAMILY "find a/an <object>"\nIF at(Cabinet)\n'
                       "THEN motor action: open <o>\n")
    assert accepts(wide, 'RULE grab\nFAMILY "find a/an <object>"\nIF at(<c>)\n'
                   "AND is_a(<c>, Cabinet)\nTHEN motor action: open <c>\n")
    sub = grammar("attend to subtask: explore a/an Fridge_d90c928b")
    assert accepts(sub, RULE_HEAD + "THEN attend to subtask: explore a/an <r>\n")
    assert not accepts(sub, RULE_HEAD + "THEN attend to subtask: find a/an <o>\n")


def test_reply_sections_may_not_open_with_a_copied_hint():
    act = "motor action: pick up Apple_da2a7bac"
    g = rule_reply_grammar(CODE_SECTIONS, FIND, PAPER_CURRICULUM, form="lark", action=act)
    good = code_reply(GRAB)
    assert accepts(g, good)
    assert not accepts(g, good.replace("something about", "(something about", 1))
    hint = section_hint(CODE_SECTIONS)
    assert "\n(" in hint  # what the model would copy


def test_free_text_sections_end_with_a_newline_in_grammars_and_parser():
    """Each free-text section must close with a newline before the next header: a
    section cut at its bound gets "\n[Next]" forced, not "[Next]" mid-sentence."""
    act = "motor action: pick up Apple_da2a7bac"
    rule_g = rule_reply_grammar(CODE_SECTIONS, FIND, PAPER_CURRICULUM, form="lark",
                                action=act)
    good = code_reply(GRAB)
    glued = good.replace("bindings\n[", "bindings[", 1)
    assert accepts(rule_g, good) and not accepts(rule_g, glued)
    reply = SectionReply([("A", 20), ("O", 1)], "O", ["x"])
    ok = '[A]\nline one\nline two\n[O]\n"x"\n[End]'
    cut = '[A]\nline one[O]\n"x"\n[End]'
    for g in (reply.lark(), gbnf_as_lark(reply.gbnf())):
        assert accepts(g, ok) and not accepts(g, cut)
    assert reply.validate(ok) is None
    assert "must end with a newline" in reply.validate(cut)
    # The bound counts the text, not its closing newline.
    assert accepts(reply.lark(), '[A]\n' + "y" * 20 + '\n[O]\n"x"\n[End]')
    assert not accepts(reply.lark(), '[A]\n' + "y" * 21 + '\n[O]\n"x"\n[End]')
    crit = critic_grammar(NAMES, "lark")
    assert not accepts(crit, CRIT.replace("\n[Verdicts]", "[Verdicts]"))


def test_facts_name_things_by_variables_and_say_what_they_stand_for(kitchen):
    _env, _agent, sit, apple, counter = kitchen
    text = facts_now(sit, f"motor action: pick up {apple}", FIND)
    atoms, here = text.rsplit("\n", 1)
    assert apple not in atoms and counter not in atoms  # no id in any atom
    assert "is_a(<object_id>, <object>)" in atoms and "visible(<object_id>)" in atoms
    assert "located_in(<object_id>, <countertop>)" in atoms and "at(<countertop>)" in atoms
    assert here == (f"Here <object_id> is {apple}; <countertop> is {counter}; "
                    "<object> is apple.")
    # an explore task's receptacle is the family's own variable; another place its type
    fridge = next(r for r, k in sit.env.receptacles.items() if k.type == "Fridge")
    sit2 = replace(sit, task=f"explore a/an {fridge}")
    text = facts_now(sit2, f"motor action: move to {fridge}", "explore a/an <receptacle>")
    assert "is_a(<receptacle>, Fridge)" in text and "NOT at(<receptacle>)" in text
    assert "at(<countertop>)" in text and fridge not in text.rsplit("\n", 1)[0]
    names = lifted_names(sit2, f"motor action: move to {fridge}", "explore a/an <receptacle>")
    assert names == {fridge: "<receptacle>", counter: "<countertop>"}


def test_narrowed_lark_grammar_under_python_lark():
    lark = pytest.importorskip("lark")
    g = lark.Lark(rule_grammar(FIND, PAPER_CURRICULUM, form="lark",
                               action="motor action: pick up Apple_da2a7bac"), parser="earley")
    g.parse(RULE_HEAD + "THEN motor action: pick up <o>\n")
    with pytest.raises(lark.exceptions.UnexpectedInput):
        g.parse(RULE_HEAD + "THEN motor action: open <o>\n")


def test_whole_rule_reply_under_the_lark_grammar():
    act = "motor action: pick up Apple_da2a7bac"
    g = rule_reply_grammar(CODE_SECTIONS, FIND, PAPER_CURRICULUM, form="lark", action=act)
    good = code_reply(GRAB)
    assert accepts(g, good)
    assert not accepts(g, good.replace("pick up <o>", "open <o>"))
    assert not accepts(g, good.replace("[Precondition Relation]\n", ""))
    assert not accepts(g, good.replace('FAMILY "find a/an', 'FAMILY "slice a/an'))


def _gbnf_grammars() -> list[str]:
    out = []
    for action in ACTIONS:
        for fams in (PAPER_CURRICULUM, [], [FIND]):
            out.append(rule_grammar(FIND, fams, form="gbnf", action=action))
        out.append(rule_reply_grammar(CODE_SECTIONS, FIND, PAPER_CURRICULUM, form="gbnf",
                                      action=action))
    out.append(critic_grammar(["find_done", "r_2"], "gbnf"))
    out.append(SectionReply(scaled_sections(1.0), OPTION_SECTION, ["a", "b c"]).gbnf())
    return out


def test_every_gbnf_rule_is_one_line():
    """llama.cpp ends a GBNF rule at a newline: a rule line followed by a line starting
    with `|` (Lark's layout) was a real bug. Every line is a comment or a whole rule."""
    rule_line = re.compile(r"^[a-z][a-z0-9_-]* ::= \S")
    for g in _gbnf_grammars():
        for line in g.splitlines():
            if line.strip() and not line.lstrip().startswith("#"):
                assert rule_line.match(line), line
    # ... and the GBNF reader used above really rejects that layout.
    from llguidance.gbnf_to_lark import GbnfToLarkError

    with pytest.raises(GbnfToLarkError):
        gbnf_as_lark('root ::= "a" x\nx ::= "b"\n    | "c"\n')
