"""Action selection: the options shown and legal, and the section reply built from them."""

from __future__ import annotations

import pytest
from cogagent.backends import SectionReply
from learn_helpers import (
    FIND,
    gbnf_compiles,
    lark_compiles,
)

from cogagent.engine.agent import DecisionRequest
from cogagent.learn.curriculum import (
    load_descriptions,
)
from cogagent.learn.selection import (
    DEFAULT_SCALE,
    OPTION_SECTION,
    action_messages,
    build_options,
    fills,
    scaled_sections,
)
from cogagent.productions.base import DONE, MOTOR_PREFIX, QUIT, SUBTASK_PREFIX
from cogagent.productions.memory import ProceduralMemory, ruleset_path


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
    assert o.shown and not any("find a/an bowl" in s for s in o.shown)  # fills are not listed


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
    assert "[Current Task] find a/an apple (get a/an apple into view)" in again[1].content
