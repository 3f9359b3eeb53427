"""The rule language: parsing, compile-time checks, hostile text, evaluation."""

import glob

import pytest
from lark import Lark
from lark.exceptions import UnexpectedInput

from cogagent.knowledge.environment import EnvironmentKnowledge
from cogagent.knowledge.world import WorldKnowledge
from cogagent.productions.base import Situation
from cogagent.productions.grammar import rule_grammar
from cogagent.productions.rule_lang import RuleError, compile_rules, parse_rules
from cogagent.sim.kitchen import KitchenSim

FIND_DONE = """RULE find_done
FAMILY "find a/an <object>"
DESCRIPTION "done when the object is held"
IF holding(<o>)
AND is_a(<o>, <object>)
THEN special action: 'done'
"""


def situation(task: str, actions=(), scene="train_kitchen", oracle=None) -> Situation:
    env = KitchenSim()
    obs = env.reset(scene)
    k = EnvironmentKnowledge()
    k.update(obs)
    for a in actions:
        res = env.step(a)
        assert res.success, res.error
        k.update(res.observation)
    return Situation(task, k, WorldKnowledge(oracle=oracle)), env


def ids(env, type_):
    return sorted(i for i in list(env._rec_type) + list(env._objs) if i.startswith(type_ + "_"))


def test_round_trip_text():
    (rule,) = parse_rules(FIND_DONE)
    assert parse_rules(rule.to_text())[0] == rule
    assert rule.name == "find_done" and len(rule.conditions) == 2


@pytest.mark.parametrize("text, problem", [
    ("RULE x\nFAMILY \"find a/an <object>\"\nIF flies(<o>)\nTHEN special action: 'done'\n",
     "unknown predicate 'flies'"),
    ("RULE x\nFAMILY \"find a/an <object>\"\nIF holding(<o>, <p>)\nTHEN special action: 'done'\n",
     "holding takes 1 argument"),
    ("RULE x\nFAMILY \"find a/an <object>\"\nTHEN motor action: pick up <o>\n",
     "the action uses <o>"),
    ("RULE x\nFAMILY \"find a/an <object>\"\nIF holding(<o>)\n", "missing THEN"),
    ("RULE x\nFAMILY \"find a/an <object>\"\nAND holding(<o>)\nTHEN special action: 'done'\n",
     "first condition starts with IF"),
    ("RULE x\nFAMILY \"find a/an <object>\"\nIF fact(<o>)\nTHEN special action: 'done'\n",
     "quoted statement"),
    ("RULE x\nFAMILY \"find a/an <object>\"\nIF fact(\"<z> is big\")\n"
     "THEN special action: 'done'\n",
     "<z> is used in a statement before it is bound"),
    ("RULE x\nFAMILY \"find a/an <object>\"\nIF same(<q>, Apple)\nTHEN special action: 'done'\n",
     "<q> is used before it is bound"),
    ("RULE x\nFAMILY \"find a/an <object>\"\nTHEN motor action: fly to <object>\n",
     "unknown motor action"),
    ("RULE x\nFAMILY \"find a/an <object>\"\nIF NOT at(<r>)\nTHEN motor action: move to <r>\n",
     "the action uses <r>, which no family pattern or positive condition binds; add a "
     "condition without NOT that is true of it, such as is_a(<r>, CounterTop)"),
])
def test_compile_errors_name_rule_line_and_problem(text, problem):
    with pytest.raises(RuleError) as e:
        compile_rules(text, "bad.rule")
    msg = str(e.value)
    assert problem in msg
    assert msg.startswith("bad.rule:line ")
    assert "rule x" in msg


HOSTILE = [
    "IF __import__(\"os\")",
    "IF holding(<o>.__class__)",
    "IF holding(os.system)",
    "IF holding(<o>) or exec(\"print(1)\")",
    "IF fact(\"x\") + eval(\"1\")",
    "IF holding(__builtins__)",
    "IF is_a(<o>, \"a\\\" + open('/etc/passwd')\")",
    "IF lambda: 0",
]
"""Rule text that tries to reach Python (tests/test_hardening.py feeds it to every command)."""


@pytest.mark.parametrize("hostile", HOSTILE)
def test_hostile_rule_text_is_rejected(hostile):
    text = f"RULE evil\nFAMILY \"find a/an <object>\"\n{hostile}\nTHEN special action: 'done'\n"
    with pytest.raises(RuleError):
        compile_rules(text)


def test_hostile_names_and_strings_are_only_data():
    with pytest.raises(RuleError):
        compile_rules("RULE __init__\nFAMILY \"x\"\nTHEN special action: 'done'\n")
    with pytest.raises(RuleError):
        compile_rules("RULE ok\nFAMILY \"x\"\nimport os\nTHEN special action: 'done'\n")
    # A statement that looks like code is just text handed to world knowledge.
    (p,) = compile_rules('RULE ok\nFAMILY "find a/an <object>"\n'
                         'IF fact("__import__(os).system(1)")\nTHEN special action: \'done\'\n')
    asked = []
    sit, _ = situation("find a/an apple", oracle=lambda s: asked.append(s) or False)
    assert p.precondition(sit) == (False, "condition 1 does not hold: "
                                   'fact("__import__(os).system(1)")')
    assert asked == ["__import__(os).system(1)"]


def test_binding_nearest_first_and_action_template():
    sit, env = situation("find a/an apple")
    fridge = ids(env, "Fridge")[0]
    (p,) = compile_rules('RULE go\nFAMILY "find a/an <object>"\nIF receptacle(<r>)\n'
                         "AND NOT explored(<r>)\nTHEN motor action: move to <r>\n")
    ok, _ = p.precondition(sit)
    assert ok
    nearest = min(env._rec_type, key=lambda r: (round(sit.env.distance_to(r), 3), r))
    assert p.apply() == f"motor action: move to {nearest}"
    # after exploring the fridge, the fridge is no longer a candidate
    sit2, _ = situation("find a/an apple", [f"move to {fridge}", f"open {fridge}"])
    (p2,) = compile_rules('RULE go\nFAMILY "find a/an <object>"\nIF is_a(<o>, <object>)\n'
                          "AND located_in(<o>, <r>)\nTHEN motor action: pick up <o>\n")
    assert p2.precondition(sit2)[0]
    assert p2.apply() == f"motor action: pick up {ids(env, 'Apple')[0]}"



def test_an_r_argument_holds_only_of_a_receptacle():
    """Matching builds an R predicate's truth set from the receptacles alone."""
    from cogagent.productions.predicates import PREDICATES

    fridge, tested = None, 0
    for actions in ((), ("move to CounterTop_1715b6aa",)):
        sit, env = situation("find a/an apple", actions)
        fridge = fridge or ids(env, "Fridge")[0]
        things = [*sit.env.objects, "nothing", fridge + "x"]
        assert len(things) > 2 or not actions
        for p in PREDICATES.values():
            for k, kind in enumerate(p.kinds):
                if kind != "R" or p.name == "at":
                    continue
                for x in things:
                    values = ["Apple"] * len(p.kinds)
                    values[k] = x
                    assert not p.test(sit, tuple(values)), (p.name, x)
                    tested += 1
    assert tested  # some predicate takes an R argument


def test_negated_group_and_type_binding():
    sit, env = situation("clear the countertops")
    (p,) = compile_rules('RULE d\nFAMILY "clear the countertops"\n'
                         "IF NOT (is_a(<c>, CounterTop) AND NOT explored(<c>))\n"
                         "THEN special action: 'done'\n")
    ok, reason = p.precondition(sit)
    assert not ok and "NOT (is_a(<c>, CounterTop) AND NOT explored(<c>))" in reason
    (q,) = compile_rules('RULE t\nFAMILY "clear the countertops"\nIF located_in(<o>, <c>)\n'
                         "AND is_a(<c>, CounterTop)\nAND is_a(<o>, <t>)\n"
                         "THEN attend to subtask: pick and place a/an <o:type> in/on a/an "
                         "Cabinet\n")
    counters = ids(env, "CounterTop")
    sit2, _ = situation("clear the countertops", [f"move to {counters[0]}"])
    assert q.precondition(sit2)[0]
    held_type = sit2.env.objects[q.bindings["o"]].type
    assert q.bindings["t"] == held_type
    assert q.apply() == (f"attend to subtask: pick and place a/an {held_type} in/on a/an "
                         "Cabinet")


def test_unknown_statement_asks_oracle_once_and_remembers():
    asked = []

    def oracle(statement):
        asked.append(statement)
        return "fridge" in statement.lower()

    (p,) = compile_rules('RULE s\nFAMILY "find a/an <object>"\nIF receptacle(<r>)\n'
                         'AND fact("<object> is commonly stored in <r>")\n'
                         "THEN motor action: move to <r>\n")
    sit, env = situation("find a/an egg", oracle=oracle)
    assert p.precondition(sit)[0]
    assert p.apply() == f"motor action: move to {ids(env, 'Fridge')[0]}"
    n = len(asked)
    assert n >= 1 and all("egg is commonly stored in" in s for s in asked)
    assert p.precondition(sit)[0]
    assert len(asked) == n  # remembered: no second question
    assert sit.world.get("Egg is commonly stored in the Fridge") is True


def test_undecidable_statement_reports_unknown():
    (p,) = compile_rules('RULE s\nFAMILY "find a/an <object>"\n'
                         'IF fact("<object> is a suitable place for slicing")\n'
                         "THEN special action: 'done'\n")
    sit, _ = situation("find a/an egg")
    assert p.precondition(sit) == (False, "got unknown statement: egg is a suitable place "
                                   "for slicing")


def test_shipped_rules_parse_under_the_generated_grammar():
    rules = [r for f in sorted(glob.glob("examples/rules/handwritten/*.rule"))
             for r in parse_rules(open(f).read())]
    families = sorted({r.family for r in rules})
    assert len(rules) >= 20
    for r in rules:
        Lark(rule_grammar(r.family, families, form="lark"), parser="earley").parse(r.to_text())


def test_generated_grammar_rejects_unknown_predicates():
    g = Lark(rule_grammar("find a/an <object>", ["find a/an <object>"], form="lark"),
             parser="earley")
    with pytest.raises(UnexpectedInput):
        g.parse('RULE x\nFAMILY "find a/an <object>"\nIF flies(<o>)\n'
                "THEN special action: 'done'\n")
    with pytest.raises(UnexpectedInput):
        g.parse('RULE x\nFAMILY "find a/an <object>"\nTHEN attend to subtask: conquer a/an x\n')
    gbnf = rule_grammar("find a/an <object>", ["find a/an <object>"], form="gbnf")
    assert '"holding(" ent ")"' in gbnf and "flies" not in gbnf


def test_violations_are_the_bindings_that_make_a_not_false():
    """A goal of what must not be is measured by what violates it (learn.lookahead):
    each countertop not yet explored, each thing to pick up on one; a rule with a
    positive condition has no such measure."""
    (goal,) = compile_rules(
        'RULE clear_goal\nFAMILY "clear the countertops"\n'
        "IF NOT (is_a(<c>, CounterTop) AND NOT explored(<c>))\n"
        "AND NOT (is_a(<c>, CounterTop) AND located_in(<o>, <c>) AND pickupable(<o>))\n"
        "THEN special action: 'done'\n")
    sit, env = situation("clear the countertops")
    counters = ids(env, "CounterTop")
    assert goal.violations(sit) == {(0, frozenset({("c", c)})) for c in counters}
    assert not goal.holds(sit)
    sit, env = situation("clear the countertops", [f"move to {counters[0]}"])
    seen = {o for o in sit.env.objects if sit.env.objects[o].location == counters[0]
            and sit.env.objects[o].pickupable}
    assert seen  # what the first countertop shows on it
    assert goal.violations(sit) == (
        {(0, frozenset({("c", c)})) for c in counters[1:]}
        | {(1, frozenset({("c", counters[0]), ("o", o)})) for o in seen})
    (find_done,) = compile_rules(FIND_DONE)
    assert find_done.violations(sit) is None
