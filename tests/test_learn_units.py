"""The learner's deterministic parts, without a language model or a network: curricula
and their filling, the action-selection options and their constraint, the rule-reply
and critic grammars (compiled by llguidance; GBNF through llguidance's GBNF reader,
which ends a rule at a newline as llama.cpp does), replay validation of a written rule,
the critic's verdict parser, a source that gives up, the test-time runner and the CLI's
usage errors."""

from __future__ import annotations

import json
import random
import re
import shutil
from dataclasses import replace

import pytest
from click.testing import CliRunner
from cogagent.backends import Completion, GenerationParams, Message, SectionReply, TokenLedger
from cogagent.backends.base import complete_validated
from cogagent.backends.config import ModelConfig

from cogagent.engine.agent import Agent, Decision, DecisionRequest
from cogagent.engine.episode import run_episode
from cogagent.engine.tasks import TaskStack
from cogagent.learn.bootstrap import Bootstrap, BootstrapError, Settings
from cogagent.learn.caller import ModelCaller
from cogagent.learn.critic import critic_grammar, critique_family, parse_critique
from cogagent.learn.curriculum import (
    describe_task,
    fill_family,
    load_curriculum,
    load_descriptions,
    parse_curriculum,
)
from cogagent.learn.log import RunLog
from cogagent.learn.prompts import facts_now, lifted_names, section_hint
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
from cogagent.learn.runner import load_ruleset, run_task
from cogagent.learn.selection import (
    DEFAULT_SCALE,
    OPTION_SECTION,
    action_messages,
    build_options,
    fills,
    scaled_sections,
)
from cogagent.learn.sources import ActionOnlySource, LearningSource
from cogagent.productions.base import DONE, MOTOR_PREFIX, QUIT, SUBTASK_PREFIX, family_regex
from cogagent.productions.grammar import action_shape, rule_grammar, rule_reply_grammar
from cogagent.productions.memory import ProceduralMemory, ruleset_path
from cogagent.sim import catalog
from cogagent.sim.kitchen import KitchenSim
from cogagent.sim.types import StepResult
from cogagent.sim.world_state import WorldState
from cogagent.usage import Usage

PAPER_CURRICULUM = [
    "explore a/an <receptacle>",
    "find a/an <object>",
    "pick and place a/an <object> in/on a/an <receptacle>",
    "slice a/an <object>",
    "clear the countertops",
]
FIND = "find a/an <object>"


# --------------------------------------------------------------------------- helpers

def kitchen_situation(task: str = "find a/an apple", seed: int = 0):
    """The training kitchen after moving to a countertop with an apple on it: the agent
    (hand-written rules, never run, so nothing is written) and what it perceives."""
    env = KitchenSim()
    obs = env.reset("train_kitchen", seed)
    ws = env.world_state()
    apple = next(o for o, (t, _p, _s) in ws.objects.items() if t == "Apple")
    counter = ws.top(apple)
    assert ws.receptacles[counter] == "CounterTop", "the scene moved the apple"
    step = env.step(f"move to {counter}")
    assert step.success, step.error
    agent = Agent(ProceduralMemory.load(ruleset_path("handwritten")))
    agent.env_knowledge.update(obs)
    agent.env_knowledge.update(step.observation)
    agent.stack = TaskStack()
    agent.stack.push(task, agent.state())
    return env, agent, agent.situation(), apple, counter


@pytest.fixture(scope="module")
def kitchen():
    return kitchen_situation()


def llg():
    return pytest.importorskip("llguidance")


def lark_compiles(text: str) -> None:
    m = llg().LLMatcher
    is_error, msgs = m.validate_grammar_with_warnings(m.grammar_from_lark(text))
    assert not is_error, msgs


def gbnf_as_lark(text: str) -> str:
    """llguidance's GBNF reader: it follows llama.cpp's syntax (a rule ends at a newline,
    every referenced rule must exist), so a malformed GBNF grammar raises here."""
    llama_cpp = pytest.importorskip("llama_cpp")
    # In llama-cpp-python 0.3.x this only stores the text (it is parsed when a model's
    # sampler is built); kept as the API the backend calls. The real parse is below.
    assert llama_cpp.LlamaGrammar.from_string(text, verbose=False) is not None
    from llguidance.gbnf_to_lark import gbnf_to_lark

    return gbnf_to_lark(text)


def gbnf_compiles(text: str) -> None:
    lark_compiles(gbnf_as_lark(text))


class _ByteTokens:
    """A 256-token byte vocabulary plus EOS: enough for llguidance to run a grammar over
    text without any model's tokenizer."""

    eos_token_id = 256
    bos_token_id = None
    tokens = [bytes([i]) for i in range(256)] + [b"<|eos|>"]
    special_token_ids = [256]

    def __call__(self, s):
        return list(s)


def accepts(lark_text: str, text: str) -> bool:
    """Whether the grammar derives exactly `text` (llguidance, byte by byte)."""
    mod = llg()
    tok = mod.LLTokenizer(mod.TokenizerWrapper(_ByteTokens()))
    m = mod.LLMatcher(tok, mod.LLMatcher.grammar_from_lark(lark_text), log_level=0)
    assert not m.is_error(), m.get_error()
    data = list(text.encode())
    return m.try_consume_tokens(data) == len(data) and m.is_accepting()


def code_reply(rule: str, sections=CODE_SECTIONS) -> str:
    body = "".join(f"[{n}]\nsomething about {n.lower()}\n" for n, _ in sections)
    return body + "[Rule]\n" + rule + "[End]"


GRAB = ('RULE grab_it\nFAMILY "find a/an <object>"\nDESCRIPTION "pick up what was found"\n'
        "IF is_a(<o>, <object>)\nAND visible(<o>)\nTHEN motor action: pick up <o>\n")


# --------------------------------------------------------------------------- curriculum

def test_parse_curriculum_skips_comments_and_blanks():
    text = "# a comment\n\nexplore a/an <receptacle>   # trailing\n  \nfind a/an <object>\n"
    assert parse_curriculum(text) == ["explore a/an <receptacle>", "find a/an <object>"]


def test_curriculum_descriptions_explain_tasks_with_slots_filled(tmp_path):
    f = tmp_path / "c.txt"
    f.write_text("# mine\nfind a/an <object> -- see a/an <object>  # comment\n"
                 "clear the countertops\n", encoding="utf-8")
    assert load_curriculum(f) == ["find a/an <object>", "clear the countertops"]
    d = load_descriptions(f)
    assert d == {"find a/an <object>": "see a/an <object>"}
    assert describe_task("find a/an mug", d) == "see a/an mug"
    assert describe_task("clear the countertops", d) == ""
    default = load_descriptions()
    assert set(default) == set(load_curriculum())  # every default family explained
    assert "Cabinet_1941c8ae has been explored" in describe_task(
        "explore a/an Cabinet_1941c8ae", default)


def test_parse_curriculum_errors():
    with pytest.raises(ValueError, match=r"mine\.txt:3: family 'find a/an <object>' appears "
                                         "twice"):
        parse_curriculum("find a/an <object>\n\nfind a/an <object>\n", "mine.txt")
    with pytest.raises(ValueError, match="no task family"):
        parse_curriculum("# only comments\n\n   \n")


def test_load_curriculum_default_is_the_papers_and_files_load(tmp_path):
    assert load_curriculum() == PAPER_CURRICULUM
    f = tmp_path / "c.txt"
    f.write_text("slice a/an <object>\nclear the countertops\n")
    assert load_curriculum(f) == ["slice a/an <object>", "clear the countertops"]
    f.write_text("# nothing\n")
    with pytest.raises(ValueError, match="c.txt"):
        load_curriculum(f)


@pytest.fixture(scope="module")
def train_world() -> WorldState:
    env = KitchenSim()
    env.reset("train_kitchen", 0)
    return env.world_state()


def _seeds(family, world, n=12):
    return [fill_family(family, world, random.Random(s)) for s in range(n)]


def test_fill_explore_names_a_receptacle_of_the_scene(train_world):
    tasks = _seeds("explore a/an <receptacle>", train_world)
    for t in tasks:
        rid = t.removeprefix("explore a/an ")
        assert rid in train_world.receptacles  # an id, case kept
    assert len(set(tasks)) > 1


def test_fill_slice_and_find_pick_present_types(train_world):
    present = {t for t, _p, sliced in train_world.objects.values() if not sliced}
    for t in _seeds("slice a/an <object>", train_world):
        typ = t.removeprefix("slice a/an ")
        assert typ == typ.lower()
        match = [p for p in present if p.lower() == typ]
        assert match and catalog.OBJECT_TYPES[match[0]].sliceable
    for t in _seeds(FIND, train_world):
        typ = t.removeprefix("find a/an ")
        match = [p for p in present if p.lower() == typ]
        assert match and catalog.OBJECT_TYPES[match[0]].pickupable


def test_fill_pick_and_place_destination_accepts_and_differs(train_world):
    fam = "pick and place a/an <object> in/on a/an <receptacle>"
    tasks = _seeds(fam, train_world, 20)
    assert len(set(tasks)) > 1
    rx = family_regex(fam)
    for t in tasks:
        m = rx.fullmatch(t)
        assert m, t
        obj, rec = m.group("object"), m.group("receptacle")
        assert obj == obj.lower() and rec == rec.lower()
        otype = next(p for p, _q, _s in train_world.objects.values() if p.lower() == obj)
        assert catalog.OBJECT_TYPES[otype].pickupable
        rtypes = [r for r in set(train_world.receptacles.values()) if r.lower() == rec]
        assert rtypes and catalog.accepts(rtypes[0], otype), t
        lies = {train_world.receptacles.get(train_world.top(o))
                for o, (p, _q, _s) in train_world.objects.items() if p == otype}
        assert rtypes[0] not in lies, t


def test_fill_is_deterministic_per_seed(train_world):
    for fam in PAPER_CURRICULUM:
        assert _seeds(fam, train_world, 5) == _seeds(fam, train_world, 5)
    assert fill_family("clear the countertops", train_world, random.Random(1)) \
        == "clear the countertops"


def test_fill_rejects_unknown_slots_and_impossible_tasks(train_world):
    with pytest.raises(ValueError, match="<dish>"):
        fill_family("wash a/an <dish>", train_world, random.Random(0))
    bare = WorldState({"CounterTop_1": "CounterTop"}, {}, None, frozenset())
    with pytest.raises(ValueError, match="no object"):
        fill_family("slice a/an <object>", bare, random.Random(0))


# --------------------------------------------------------------------------- selection

def test_fills_name_things_as_the_curriculum_poses_them(kitchen):
    _env, _agent, sit, apple, counter = kitchen
    types = {o.type.lower() for o in sit.env.objects.values()}
    objs = fills(FIND, sit)
    assert "find a/an apple" in objs and f"find a/an {apple}" not in objs
    assert sorted(t.removeprefix("find a/an ") for t in objs) == sorted(types)
    # an explore task is one place, an id (as fill_family poses it), never a type
    recs = fills("explore a/an <receptacle>", sit)
    assert f"explore a/an {counter}" in recs and "explore a/an countertop" not in recs
    assert sorted(r.removeprefix("explore a/an ") for r in recs) == sorted(sit.env.receptacles)
    two = fills("pick and place a/an <object> in/on a/an <receptacle>", sit)
    assert "pick and place a/an apple in/on a/an countertop" in two
    assert not any(counter in t or apple in t for t in two)
    rtypes = {r.type.lower() for r in sit.env.receptacles.values()}
    assert len(two) == len(types) * len(rtypes)
    assert fills("clear the countertops", sit) == ["clear the countertops"]


@pytest.fixture(scope="module")
def options(kitchen):
    env, agent, sit, apple, _counter = kitchen
    opts = agent.options(env)
    moves = [o for o in opts if o.startswith(MOTOR_PREFIX + "move to ")]
    blocked = [moves[0], SUBTASK_PREFIX + "find a/an apple"]
    req = DecisionRequest(sit, opts, blocked, "cycle", agent)
    ends = {FIND: "an object of the type is in view or in the gripper"}
    return req, build_options(req, ends), moves, blocked


def test_options_show_each_family_once_with_its_end_condition(options):
    req, o, _moves, _blocked = options
    families = ProceduralMemory.load(ruleset_path("handwritten")).families()
    sub = [s for s in o.shown if s.startswith(" * " + SUBTASK_PREFIX)]
    assert len(sub) == len(families)
    for fam in families:
        line = [s for s in sub if s.startswith(f" * {SUBTASK_PREFIX}{fam} (")]
        assert len(line) == 1 and "Apply anytime." in line[0]
        assert ("End condition: an object of the type is in view" in line[0]) == (fam == FIND)
    assert f" * {DONE}" in o.shown and f" * {QUIT}" in o.shown
    assert DONE in o.legal and QUIT in o.legal


def test_concrete_fills_are_legal_and_blacklisted_ones_are_not(options, kitchen):
    _req, o, _moves, blocked = options
    apple = kitchen[3]
    assert SUBTASK_PREFIX + f"find a/an {apple}" not in o.legal  # tasks name types
    assert SUBTASK_PREFIX + "find a/an bowl" in o.legal
    assert SUBTASK_PREFIX + "clear the countertops" in o.legal
    for b in blocked:
        assert b not in o.legal
    assert not any("<" in x for x in o.legal)  # no unfilled parameter is choosable
    assert len(o.legal) == len(set(o.legal))
    assert not any("find a/an bowl" in s for s in o.shown)  # fills are not listed


def test_moves_are_shown_once_but_each_is_legal(options, kitchen):
    _req, o, moves, blocked = options
    apple = kitchen[3]
    shown_moves = [s for s in o.shown if "move to" in s]
    assert shown_moves == [f" * {MOTOR_PREFIX}move to <receptacle> (any receptacle in "
                           "[Spatial Knowledge])"]
    assert len(moves) > 5
    assert set(moves) - set(blocked) <= set(o.legal)
    pick = f"{MOTOR_PREFIX}pick up {apple}"
    assert f" * {pick}" in o.shown and pick in o.legal


def test_section_reply_from_the_options(options, kitchen):
    req, o, _moves, blocked = options
    apple = kitchen[3]
    sections = scaled_sections(DEFAULT_SCALE)
    c = SectionReply(sections, OPTION_SECTION, o.legal)

    def reply(option: str) -> str:
        out = []
        for n, _m in sections:
            out.append(f"[{n}]\n" + (f'"{option}"' if n == OPTION_SECTION else
                                     f"short note on {n.lower()}") + "\n")
        return "".join(out) + "[End]"

    pick = f"{MOTOR_PREFIX}pick up {apple}"
    p = c.parse(reply(pick))
    assert p.option == pick and p.sections["Purpose"] == "short note on purpose"
    assert c.parse(reply(SUBTASK_PREFIX + "find a/an bowl")).option.endswith("bowl")
    for bad in [blocked[0], blocked[1], SUBTASK_PREFIX + FIND, "motor action: fly away"]:
        with pytest.raises(ValueError, match="legal option"):
            c.parse(reply(bad))
    lark_compiles(c.lark())
    gbnf_compiles(c.gbnf())
    # The prompt shows the shown options and the blacklist; the system prompt is fixed.
    msgs = action_messages(req, [("move to X", "to look")], o, c, {})
    assert msgs[0].role == "system" and msgs[1].role == "user"
    assert o.shown[0] in msgs[1].content and blocked[1] in msgs[1].content
    assert "[Current Task] find a/an apple\n" in msgs[1].content  # no description given
    again = action_messages(req, [], o, c, load_descriptions())
    assert again[0].content == msgs[0].content
    # the curriculum's description of the family follows the task, its slot filled
    assert "[Current Task] find a/an apple (get a/an apple into view;" in again[1].content


# --------------------------------------------------------------------------- grammars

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


# --------------------------------------------------------------------------- rulegen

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


# --------------------------------------------------------------------------- critic

CRIT = ("[End Condition]\nthe object is in view\n[Verdicts]\nfind_done: keep\n"
        "find_quit: remove: quitting ends a task that can be done\n"
        "find_move: modify: IF it is known THEN move there\n[End]")
NAMES = ["find_done", "find_quit", "find_move"]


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


# --------------------------------------------------------------------------- engine, runner

def test_a_source_that_gives_up_ends_the_episode():
    seen = []

    def give_up(req: DecisionRequest) -> Decision:
        seen.append(req)
        return Decision(action="ignored", end="failed", purpose="nothing works")

    r = run_episode(KitchenSim(), "test_kitchen", "find a/an apple", ProceduralMemory(),
                    source=give_up)
    assert (r.ended_by, r.detail, r.steps) == ("failed", "nothing works", 0)
    assert len(seen) == 1 and seen[0].reason == "no_rule"
    assert DONE in seen[0].options and QUIT in seen[0].options


def test_run_task_bootstrapped_on_rules_alone(tmp_path):
    trace = tmp_path / "t.jsonl"
    r = run_task(KitchenSim(), "test_kitchen", "find a/an apple", agent="bootstrapped",
                 rules_dir="handwritten", trace_path=trace)
    assert r.success is True and r.ended_by == "done" and r.usage.calls == 0
    lines = [json.loads(x) for x in trace.read_text().splitlines()]
    assert len(lines) == r.steps + 1
    assert all("step" in x for x in lines[:-1])
    assert lines[-1]["summary"]["agent"] == "bootstrapped"
    assert lines[-1]["summary"]["ended_by"] == "done"


def test_run_task_refuses_what_it_cannot_run():
    with pytest.raises(ValueError, match="needs a model"):
        run_task(KitchenSim(), "test_kitchen", "find a/an apple", agent="action-only")
    with pytest.raises(ValueError, match="unknown agent"):
        run_task(KitchenSim(), "test_kitchen", "find a/an apple", agent="oracle")


def test_load_ruleset_is_read_only():
    memory, world, ends = load_ruleset("handwritten")
    assert memory.path is None and world.path is None
    assert len(memory.productions) >= 20 and isinstance(ends, dict)


# --------------------------------------------------------------------------- CLI

def _cli(*args: str):
    from cogagent.cli import main

    return CliRunner().invoke(main, list(args))


def test_cli_usage_errors_and_help():
    r = _cli("run", "find a/an apple", "--agent", "action-only")
    assert r.exit_code == 2 and "--agent action-only needs --model" in r.output
    r = _cli("run", "find a/an apple", "--env", "textworld")
    assert r.exit_code == 2 and "--game" in r.output
    r = _cli("run", "find a/an apple", "--game", "x.z8")
    assert r.exit_code == 2 and "only for --env textworld" in r.output
    r = _cli("bootstrap", "--help")
    assert r.exit_code == 0 and "--curriculum" in r.output and "--out" in r.output


# --------------------------------------------------------------------------- scripted model
# A backend that returns canned replies (no model): the learner's control flow around
# the model — revision, duplicates, discarding, the baseline's retries, learning and reuse.

class Scripted:
    def __init__(self, replies):
        self.replies = list(replies)
        self.config = ModelConfig(id="scripted", backend="scripted", source="test")
        self.prompts: list[list] = []

    def complete(self, messages, constraint=None, params=None):
        def gen(msgs, c, _p):
            self.prompts.append(list(msgs))
            text = self.replies.pop(0)
            text = text(c) if callable(text) else text
            return Completion(text, 100, 20, 0, 0.01, "stop", "scripted", "scripted")
        return complete_validated(gen, messages, constraint, params or GenerationParams())


def _caller(replies):
    backend = Scripted(replies)
    return ModelCaller(backend, TokenLedger()), backend


def _free_text(sections) -> str:
    return "".join(f"[{n}]\nnote on {n.lower()}\n" for n, _ in sections) + "[End]"


def _choose(pick):
    """An action-selection reply naming pick(legal options)."""
    def reply(c) -> str:
        opt = pick(c.options)
        return "".join(f"[{n}]\n" + (f'"{opt}"' if n == OPTION_SECTION else "a note") + "\n"
                       for n, _ in c.sections) + "[End]"
    return reply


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


def test_action_only_gives_up_after_two_retries():
    class Stuck(KitchenSim):
        def step(self, action):
            return StepResult(self.observe(), False, "the robot is stuck")

    call, backend = _caller([_choose(lambda o: next(x for x in o if "move to" in x))] * 5)
    r = run_episode(Stuck(), "test_kitchen", "find a/an apple", ProceduralMemory(),
                    source=ActionOnlySource(call, scale=DEFAULT_SCALE))
    assert r.ended_by == "failed" and "failed 3 times in a row" in r.detail
    assert r.steps == 3 and r.usage == Usage(3, 300, 60) and len(backend.replies) == 2


def test_learning_source_learns_a_rule_that_serves_the_next_task():
    mem = ProceduralMemory.load(ruleset_path("handwritten"))
    mem.path = None  # never write into the shipped folder
    mem.remove("find_done")
    rule = ('RULE done_when_seen\nFAMILY "find a/an <object>"\nIF is_a(<o>, <object>)\n'
            "AND in_gripper_or_view(<o>)\nTHEN special action: 'done'\n")
    call, backend = _caller([_choose(lambda o: DONE), _free_text(ENGLISH_SECTIONS),
                             code_reply(rule)])
    src = LearningSource(call, PAPER_CURRICULUM, scale=DEFAULT_SCALE)
    r = run_episode(KitchenSim(), "test_kitchen", "find a/an apple", mem, source=src)
    assert (r.ended_by, r.success, r.usage.calls) == ("done", True, 3)
    assert src.outcomes == ["learned"] and "done_when_seen" in mem.productions
    assert r.trace[-1].production == "done_when_seen" and r.trace[-1].llm
    r2 = run_episode(KitchenSim(), "test_kitchen", "find a/an egg", mem, source=src)
    assert (r2.ended_by, r2.success, r2.usage.calls) == ("done", True, 0)
    assert not backend.replies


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


def test_bootstrap_checkpoint_and_resume(tmp_path):
    """Seeded with the hand-written rules, every family is learned on its first attempt
    with no LLM call; a rerun resumes, also after a kill between an episode's checkpoint
    and its family's result (it used to run another attempt)."""
    (tmp_path / "rules").mkdir()
    for f in ruleset_path("handwritten").glob("*.rule"):
        shutil.copy(f, tmp_path / "rules")
    s = Settings(model="scripted", curriculum=[FIND, "slice a/an <object>"], critic=False,
                 max_attempts=3, max_steps=80)
    out = Bootstrap(tmp_path, Scripted([]), s).run()
    assert out["episodes"] == 2 and out["llm_calls"] == 0
    assert out["families"] == {FIND: {"result": "learned"},
                               "slice a/an <object>": {"result": "learned"}}
    state = json.loads((tmp_path / "state.json").read_text())
    del state["families"]["slice a/an <object>"]
    (tmp_path / "state.json").write_text(json.dumps(state))
    msgs: list[str] = []
    again = Bootstrap(tmp_path, Scripted([]), s, progress=msgs.append).run()
    assert again["episodes"] == 2 and again["families"] == out["families"]
    assert msgs and msgs[0].startswith("resuming")
    assert not any("attempt" in m for m in msgs)
    with pytest.raises(BootstrapError, match="other settings"):
        Bootstrap(tmp_path, Scripted([]), Settings(model="scripted", curriculum=[FIND]))
