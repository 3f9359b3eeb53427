"""One vocabulary: the motor verbs of sim.actions and the task families of sim.families
are the tables the parser, the rule language, its grammars, the curriculum, the goal
checkers and the evaluation read."""

from __future__ import annotations

import pytest

from cogagent.evaluation.protocol import FAMILIES
from cogagent.learn.curriculum import load_curriculum, named_by_id
from cogagent.productions.grammar import rule_grammar
from cogagent.productions.rule_lang import RuleError, compile_rules
from cogagent.sim.actions import VERBS, format_action, parse_action
from cogagent.sim.families import TASK_FAMILIES, family_of, slot_of, task_family


@pytest.mark.parametrize("verb", VERBS, ids=lambda v: v.name)
def test_each_verb_parses_formats_and_is_in_the_rule_language(verb):
    text = verb.words + " A_1" + (" in B_2" if len(verb.args) > 1 else "")
    assert format_action(parse_action(text)) == text
    for form in ("lark", "gbnf"):
        motor = next(ln for ln in rule_grammar("find a/an <object>", [], form=form)
                     .splitlines() if ln.startswith("motor"))
        assert f'"{verb.words} "' in motor
    action = verb.words + " <o>" + (" in <r>" if len(verb.args) > 1 else "")
    rule = f'RULE r\nFAMILY "f <o>"\nIF at(<r>)\nTHEN motor action: {action}\n'
    assert compile_rules(rule)[0].name == "r"
    with pytest.raises(RuleError, match="unknown motor action"):
        compile_rules(rule.replace(verb.words, "frobnicate"))


def test_every_curriculum_family_is_a_task_family():
    patterns = {f.pattern for f in TASK_FAMILIES}
    assert set(load_curriculum()) == patterns
    assert list(FAMILIES) == ["find", "slice", "place", "clear"]
    for f in TASK_FAMILIES:
        assert task_family(f.pattern) is f and family_of(f.pattern) == f.name
        assert f.regex.groups == len(f.slots)


def test_how_slots_are_filled():
    assert named_by_id("explore a/an <receptacle>", "receptacle")
    assert not named_by_id("pick and place a/an <object> in/on a/an <receptacle>",
                           "receptacle")
    assert slot_of("slice a/an <object>", "object").want == "sliceable"
    assert slot_of("wash a/an <object> in a/an <location>", "location").kind == "receptacle"
    assert family_of("dance a jig") == "dance"


def test_the_prompts_and_the_rule_errors_list_the_verb_table():
    """The prompts are text assets, kept verbatim (recorded exchanges hold them), so they
    are checked against VERBS rather than made from it; the rule language's error is."""
    from importlib import resources

    from cogagent.sim.actions import spoken_verbs

    def line(name, start):
        text = resources.files("cogagent.prompts").joinpath(name).read_text("utf-8")
        return next(ln for ln in text.splitlines() if ln.startswith(start))

    forms = [f.removesuffix(" <object>")
             for f in spoken_verbs("<object>", "<receptacle>").split(", ")]
    assert line("action_system.txt", '* "motor action: ..."').endswith(
        ": " + ", ".join(forms) + ".")
    kind = {"O": "<object>", "R": "<receptacle>", "E": "<receptacle>"}
    listed = [f"{v.words} {kind[v.args[0]]}" + (f" {p} {kind[v.args[1]]}" if len(v.args) > 1
                                                 else "")
              for v in VERBS for p in (("in", "on") if len(v.args) > 1 else ("",))]
    assert line("rule_system.txt", "* motor action:") == "* motor action: " + " | ".join(listed)
    with pytest.raises(RuleError, match="forms: move to X, open X, close X, pick up X, "
                                        r"put X in/on Y, slice X, toggle on/off X\)"):
        compile_rules('RULE r\nFAMILY "f <o>"\nIF at(<r>)\nTHEN motor action: fly <o>\n')
