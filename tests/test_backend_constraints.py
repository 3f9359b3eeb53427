"""Constraints without a model: compilers, parsers, and the validate-and-retry loop."""

from __future__ import annotations

import json
import random

import pytest
from cogagent.backends import (
    Choice,
    Completion,
    ConstraintViolation,
    GenerationParams,
    Grammar,
    Message,
    SectionReply,
    TriState,
)
from cogagent.backends.base import ContextLengthError, complete_validated

NASTY = ['motor action: open Fridge_683c888d', "special action: 'done'",
         'attend to subtask: find a/an <object>', 'say "hi" \\ now', 'a/b/c <x> [y]',
         'unicode: café ∑ <tag/>', 'quote at end"', '"leading quote', "it's a/an <b>",
         'motor action: put Lettuce_895e9ec5 on CounterTop4', 'x', 'x y']
SECTIONS = [("Current Task", 60), ("Option Suggestion", 1), ("Purpose", 60)]


def section_text(option: str, task: str = "Slice a lettuce.", purpose: str = "To slice.") -> str:
    return (f"[Current Task]\n{task}\n[Option Suggestion]\n\"{option}\"\n[Purpose]\n"
            f"{purpose}\n[End]")


def test_section_reply_parses_every_nasty_option():
    c = SectionReply(SECTIONS, "Option Suggestion", NASTY)
    for o in NASTY:
        p = c.parse(section_text(o))
        assert p.option == o
        assert p.sections == {"Current Task": "Slice a lettuce.", "Option Suggestion": o,
                              "Purpose": "To slice."}
        assert c.validate(section_text(o)) is None


def test_prefix_options_resolve_to_the_full_line():
    c = SectionReply(SECTIONS, "Option Suggestion", ["x", "x y", 'x" y'])
    assert c.parse(section_text("x y")).option == "x y"
    assert c.parse(section_text("x")).option == "x"
    assert c.parse(section_text('x" y')).option == 'x" y'


@pytest.mark.parametrize("bad, why", [
    (section_text("not an option"), "legal option"),
    (section_text("x").replace("[Purpose]", "[Porpoise]"), "Purpose"),
    (section_text("x").replace("[End]", ""), "End"),
    (section_text("x", task="y" * 61), "limit 60"),
    (section_text("x", task="   "), "empty"),
    (section_text("x", purpose="has ] bracket"), "]"),
    (section_text("x", purpose="(why the chosen option helps)"), "copied format hint"),
    ("just some words", "Current Task"),
    (section_text("x") + " trailing", "End"),
])
def test_section_reply_rejects(bad, why):
    c = SectionReply(SECTIONS, "Option Suggestion", ["x", "x y"])
    err = c.validate(bad)
    assert err is not None and why in err


def test_section_reply_multiline_text_and_surrounding_whitespace():
    c = SectionReply(SECTIONS, "Option Suggestion", ["x"])
    p = c.parse("\n  " + section_text("x", task="line one\n * line two") + "\n")
    assert p.sections["Current Task"] == "line one\n * line two"


def test_section_reply_construction_errors():
    with pytest.raises(ValueError, match="option_section"):
        SectionReply(SECTIONS, "Nope", ["x"])
    with pytest.raises(ValueError, match="duplicate options"):
        SectionReply(SECTIONS, "Option Suggestion", ["x", "x"])
    with pytest.raises(ValueError, match="single lines"):
        SectionReply(SECTIONS, "Option Suggestion", ["a\nb"])
    with pytest.raises(ValueError, match="may not"):
        SectionReply([("A [b]", 5), ("O", 1)], "O", ["x"])


def test_json_round_trip():
    c = SectionReply(SECTIONS, "Option Suggestion", NASTY)
    schema = c.json_schema()
    assert schema["properties"]["Option Suggestion"]["enum"] == NASTY
    assert schema["additionalProperties"] is False
    obj = {"Current Task": "t", "Option Suggestion": NASTY[3], "Purpose": "p"}
    assert c.parse(c.from_json(obj)).option == NASTY[3]
    ch = Choice(NASTY)
    assert ch.parse(ch.from_json({"answer": NASTY[1]})) == NASTY[1]


def test_choice_and_tristate():
    ch = Choice(NASTY)
    assert ch.parse(f"  {NASTY[2]}\n") == NASTY[2]
    assert "not one of" in ch.validate("nope")
    t = TriState()
    assert t.parse("unknown") == "unknown" and TriState.as_bool("unknown") is None
    assert TriState.as_bool(t.parse("true")) is True
    assert t.validate("maybe") is not None
    assert t.key() == {"kind": "tristate"}


def test_grammars_compile_in_llguidance_and_gbnf():
    llguidance = pytest.importorskip("llguidance")
    llama_cpp = pytest.importorskip("llama_cpp")
    rng = random.Random(1)
    for _ in range(10):
        opts = rng.sample(NASTY, rng.randint(1, len(NASTY)))
        for c in (SectionReply(SECTIONS, "Option Suggestion", opts), Choice(opts), TriState()):
            g = llguidance.LLMatcher.grammar_from_lark(c.lark())
            is_error, msgs = llguidance.LLMatcher.validate_grammar_with_warnings(g)
            assert not is_error, msgs
            assert llama_cpp.LlamaGrammar.from_string(c.gbnf(), verbose=False) is not None


def test_retry_appends_the_parse_error_then_succeeds(scripted_backend):
    fake = scripted_backend(["garbage", "unknown"], prompt_tokens=10, completion_tokens=5)
    c = complete_validated(fake, [Message("user", "q")], TriState(), GenerationParams())
    assert c.parsed == "unknown" and c.attempts == 2
    assert c.prompt_tokens == 20 and c.completion_tokens == 10
    assert len(fake.prompts[1]) == 3 and "garbage" in fake.prompts[1][1].content
    assert "not one of" in fake.prompts[1][2].content


def test_broken_constraint_is_caught_with_raw_reply(scripted_backend):
    """An 'enforced' grammar that admits anything, with a validator that disagrees:
    the loop must not return the reply as valid, and must say what came back."""
    broken = Grammar("broken", lark="start: /.*/", gbnf="root ::= [^\\n]*",
                     validate=lambda s: None if s.startswith("IF ") else "rule must start IF")
    fake = scripted_backend(["THEN nothing", "still wrong", "nope"])
    with pytest.raises(ConstraintViolation) as ei:
        complete_validated(fake, [Message("user", "q")], broken, GenerationParams(max_retries=2))
    e = ei.value
    assert e.raw == "nope" and "rule must start IF" in e.error
    assert e.completion.attempts == 3 and "nope" in str(e)


def test_a_cut_reply_is_retried_with_twice_the_room():
    """Greedy decoding cuts the same reply at the same place again: the retry of a reply
    that ran out of tokens gets twice the budget; one that would not fit the context
    falls back to the caller's budget."""
    budgets: list[int] = []
    replies = [("unkn", "length"), ("unknown", "stop")]

    def gen(messages, constraint, params):
        budgets.append(params.max_tokens)
        text, finish = replies.pop(0)
        return Completion(text, 10, 5, 0, 0.01, finish, "fake", "fake")

    c = complete_validated(gen, [Message("user", "q")], TriState(), GenerationParams(
        max_tokens=50))
    assert c.parsed == "unknown" and budgets == [50, 100]

    budgets.clear()
    replies[:] = [("unkn", "length"), ("unknown", "stop")]

    def small_window(messages, constraint, params):
        if params.max_tokens > 50:
            raise ContextLengthError("does not fit")
        return gen(messages, constraint, params)

    c = complete_validated(small_window, [Message("user", "q")], TriState(),
                           GenerationParams(max_tokens=50))
    assert c.parsed == "unknown" and budgets == [50, 50]
    with pytest.raises(ContextLengthError):
        complete_validated(small_window, [Message("user", "q")], TriState(),
                           GenerationParams(max_tokens=60))


def test_validator_exception_counts_as_failure():
    def boom(s: str) -> str | None:
        raise RuntimeError("bug")

    g = Grammar("g", "start: /a/", "root ::= \"a\"", boom)
    assert "validator raised RuntimeError" in g.validate("a")


def test_keys_are_json_stable():
    c = SectionReply(SECTIONS, "Option Suggestion", NASTY)
    assert json.loads(json.dumps(c.key())) == c.key()
    g = Grammar("rule", "start: /a/", "root ::= \"a\"", lambda s: None)
    assert g.key()["name"] == "rule" and len(g.key()["sha256"]) == 16
