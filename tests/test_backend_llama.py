"""The real llama.cpp backend on the real SmolLM2-135M GGUF (short prompts, one model)."""

from __future__ import annotations

import random

import pytest
from click.testing import CliRunner
from cogagent.backends import (
    Choice,
    ConstraintViolation,
    ContextLengthError,
    GenerationParams,
    Grammar,
    Message,
    SectionReply,
    TriState,
)
from cogagent.backends.chat import render_gemma
from learn_helpers import OPTION_PREFIXES, ROBOT_SYSTEM, action_prompt, pick_best

pytest.importorskip("llama_cpp")
pytestmark = pytest.mark.model

PIECES = ["open", "pick up", "put", "slice", "Fridge_683c888d", "Egg_113844f2",
          "CounterTop4", "'done'", '"quoted"', "a/an <object>", "<receptacle>", "x/y\\z",
          "Lettuce_895e9ec5", "it's", "[Knife]", "café", "on", "#1", "&amp;"]


def random_options(rng: random.Random) -> list[str]:
    opts: set[str] = set()
    while len(opts) < rng.randint(2, 7):
        words = " ".join(rng.sample(PIECES, rng.randint(1, 3)))
        opts.add(rng.choice(OPTION_PREFIXES) + words)
    return sorted(opts, key=lambda _: rng.random())


def test_section_reply_always_names_a_legal_option(smol):
    rng = random.Random(4)
    params = GenerationParams(max_tokens=120, max_retries=0)
    for _ in range(8):
        opts = random_options(rng)
        c = SectionReply([("Current Task", 40), ("Option Suggestion", 1), ("Purpose", 40)],
                         "Option Suggestion", opts)
        r = smol.complete(action_prompt(opts, c, "lettuce"), c, params)
        assert r.attempts == 1 and r.finish_reason == "stop", r.text
        assert r.parsed.option in opts
        assert c.parse(r.text).option == r.parsed.option
        assert r.completion_tokens > 0 and r.prompt_tokens > r.cached_tokens


def test_choice_and_tristate_over_random_lists(smol):
    rng = random.Random(7)
    for _ in range(10):
        opts = random_options(rng)
        r = pick_best(smol, opts)
        assert r.parsed in opts and r.text.strip() == r.parsed
    r = smol.complete([Message("user", "Is an egg food? true, false or unknown?")], TriState())
    assert r.parsed in ("true", "false", "unknown")


def test_prefix_cache_reuses_the_system_prompt(smol):
    sys_msg = Message("system", ROBOT_SYSTEM + " " + "Remember the kitchen layout. " * 10)
    p = GenerationParams(max_tokens=8)
    smol.complete([sys_msg, Message("user", "first question")], None, p)
    r = smol.complete([sys_msg, Message("user", "second, different question")], None, p)
    assert r.cached_tokens is not None and r.cached_tokens >= 60
    assert r.cached_tokens < r.prompt_tokens


def test_same_request_is_deterministic(smol):
    opts = ["motor action: open Fridge_1", "special action: 'done'"]
    c = Choice(opts)
    a = smol.complete([Message("user", "which?")], c)
    smol.complete([Message("user", "something else entirely")], None,
                  GenerationParams(max_tokens=5))
    b = smol.complete([Message("user", "which?")], c)
    assert a.text == b.text


def test_gbnf_fallback_engine(smol, monkeypatch):
    monkeypatch.setattr(smol, "engine", "gbnf")
    opts = ["motor action: open Fridge_1", 'say "hi"', "attend to subtask: find a/an <object>"]
    c = SectionReply([("Current Task", 30), ("Option Suggestion", 1), ("Purpose", 30)],
                     "Option Suggestion", opts)
    r = smol.complete(action_prompt(opts, c, "lettuce"), c,
                      GenerationParams(max_tokens=100, max_retries=0))
    assert r.parsed.option in opts and r.extra["engine"] == "gbnf"


def test_unenforced_bad_reply_is_caught(smol, monkeypatch):
    """Enforcement silently off (as with outlines without numba): validation catches it."""
    monkeypatch.setattr(smol, "engine", "none")
    opts = ["zzqx option one", "zzqx option two"]
    c = SectionReply([("Current Task", 30), ("Option Suggestion", 1), ("Purpose", 30)],
                     "Option Suggestion", opts)
    with pytest.raises(ConstraintViolation) as ei:
        smol.complete([Message("user", "Say hello.")], c,
                      GenerationParams(max_tokens=20, max_retries=1))
    assert ei.value.completion.attempts == 2 and ei.value.raw


def test_grammar_constraint_with_its_validator(smol):
    g = Grammar("yesno-rule", lark='start: "IF " /[a-z ]{1,20}/ " THEN " ("open" | "close")',
                gbnf='root ::= "IF " [a-z ]{1,20} " THEN " ("open" | "close")',
                validate=lambda s: None if s.startswith("IF ") and " THEN " in s else "bad")
    r = smol.complete([Message("user", "Write a rule.")], g, GenerationParams(max_tokens=30))
    assert r.text.startswith("IF ") and r.text.split(" THEN ")[1] in ("open", "close")


def test_prompt_longer_than_context(smol):
    with pytest.raises(ContextLengthError, match="context_length 8192"):
        smol.complete([Message("user", "word " * 9000)], None, GenerationParams(max_tokens=10))


def test_gemma_format_keeps_the_system_prompt():
    s = render_gemma([Message("system", "SYS"), Message("user", "U"),
                      Message("assistant", "A"), Message("user", "V")])
    assert s == ("<start_of_turn>user\nSYS\n\nU<end_of_turn>\n<start_of_turn>model\nA"
                 "<end_of_turn>\n<start_of_turn>user\nV<end_of_turn>\n<start_of_turn>model\n")


def test_models_check_cli():
    from cogagent.cli import main

    r = CliRunner().invoke(main, ["models", "check", "smollm2-135m", "--json"])
    assert r.exit_code == 0, r.output
    import json
    d = json.loads(r.output)
    assert d["constraint_held"] and d["completion_tok_per_s"] > 0 and d["option"]
    r = CliRunner().invoke(main, ["models", "--json"])
    rows = {x["id"]: x for x in json.loads(r.output)}
    assert rows["smollm2-135m"]["runnable"] is True
