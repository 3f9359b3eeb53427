"""Scoring candidate replies on the real llama.cpp backend (real SmolLM2-135M GGUF): the
shared KV prefix evaluated once and reused per candidate gives the scores that scoring
each candidate from scratch gives, and the cache it leaves serves the next request."""

from __future__ import annotations

import pytest
from cogagent.backends import GenerationParams, Message

pytest.importorskip("llama_cpp")
pytestmark = pytest.mark.model

MESSAGES = [Message("system", "You control a kitchen robot. Reply with one option."),
            Message("user", "The robot must find an apple. It is in front of Fridge_683c888d,"
                    " which is closed. Options: motor action: open Fridge_683c888d; motor "
                    "action: move to CounterTop_1; special action: 'done'")]
CANDIDATES = ["motor action: open Fridge_683c888d", "motor action: move to CounterTop_1",
              "special action: 'done'", "special action: 'quit'"]


@pytest.mark.parametrize("prefix", ["", "motor action: "])
def test_prefix_reuse_gives_the_scores_of_scoring_from_scratch(smol, prefix):
    cands = [c.removeprefix(prefix) for c in CANDIDATES if c.startswith(prefix)]
    reused = smol.score(MESSAGES, prefix, cands)
    scratch = smol.score(MESSAGES, prefix, cands, reuse=False)
    a, b = reused.extra["logprobs"], scratch.extra["logprobs"]
    assert [len(x) for x in a] == [len(x) for x in b]
    for x, y in zip(a, b, strict=True):
        assert x == pytest.approx(y, abs=1e-3)
        assert all(v < 0 for v in x)
    assert reused.completion_tokens == 0 and reused.prompt_tokens > reused.extra["shared_tokens"]
    # the candidates differ: the scores are the model's, not a constant
    assert len({round(sum(x), 3) for x in a}) == len(a)


def test_a_second_scoring_reuses_the_cached_prompt(smol):
    smol.score(MESSAGES, "", CANDIDATES)
    again = smol.score(MESSAGES, "", CANDIDATES)
    assert again.cached_tokens >= again.extra["shared_tokens"] - 1


def test_generation_after_scoring_is_unchanged(smol):
    first = smol.complete(MESSAGES, params=GenerationParams(max_tokens=24))
    smol.score(MESSAGES, "motor action: ", ["open Fridge_683c888d", "move to CounterTop_1"])
    after = smol.complete(MESSAGES, params=GenerationParams(max_tokens=24))
    assert after.text == first.text and after.cached_tokens > 0
