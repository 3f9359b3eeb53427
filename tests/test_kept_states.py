"""Kept KV states on the real local backends (SmolLM2-135M, llama.cpp and transformers): a
prompt whose head another prompt pushed out of the one live cache starts from the copy
kept aside, with the scores of evaluating it from scratch, and only where the copy is
kept (`options.prefix_states`)."""

from __future__ import annotations

import pytest
from cogagent.backends import GenerationParams, Message, load_backend

pytestmark = pytest.mark.model

HEADS = {name: Message("system", f"You are the {name} robot. " + text * 12) for name, text in (
    ("kitchen", "Keep the kitchen tidy and remember where each thing is kept. "),
    ("garden", "Water the plants in the garden and never step on the flower beds. "),
    ("garage", "Sort the tools in the garage by size and hang the ladders on the wall. "))}
CANDIDATES = ["motor action: open Fridge_1", "motor action: move to CounterTop_2",
              "special action: 'done'"]
SHORT = GenerationParams(max_tokens=4)


def ask(backend, head: str, question: str) -> int:
    """One short generation under `head`; its cached prompt tokens."""
    return backend.complete([HEADS[head], Message("user", question)], None, SHORT).cached_tokens


def head_tokens(backend, head: str) -> int:
    return len(backend.tokenize([HEADS[head]]))


@pytest.fixture(scope="module", params=["llama_cpp", "transformers"])
def backend(request, smol):
    if request.param == "llama_cpp":
        return smol
    pytest.importorskip("torch")
    pytest.importorskip("transformers")
    return load_backend("smollm2-135m-transformers")


@pytest.fixture
def fresh(backend):
    """The backend with an empty cache and its default number of kept states."""
    default = backend.prefix_states
    backend.forget_cache()
    yield backend
    backend.prefix_states = default
    backend.forget_cache()


def test_a_head_pushed_out_is_restored_with_the_scores_of_scratch(fresh):
    ask(fresh, "kitchen", "Where is the apple?")
    ask(fresh, "garden", "Which plant needs water?")
    before = fresh.restored
    messages = [HEADS["kitchen"], Message("user", "The fridge is closed. What now?")]
    kept = fresh.score(messages, "", CANDIDATES)
    assert fresh.restored == before + 1
    assert kept.cached_tokens >= head_tokens(fresh, "kitchen") - 8  # the template's tail
    scratch = fresh.score(messages, "", CANDIDATES, reuse=False)
    for x, y in zip(kept.extra["logprobs"], scratch.extra["logprobs"], strict=True):
        assert x == pytest.approx(y, abs=1e-3)
    # and generation goes on from it as from a cold cache
    cold = fresh.complete(messages, None, GenerationParams(max_tokens=12, temperature=0.0))
    ask(fresh, "garden", "And the roses?")
    warm = fresh.complete(messages, None, GenerationParams(max_tokens=12, temperature=0.0))
    assert warm.text == cold.text and warm.cached_tokens > head_tokens(fresh, "kitchen") - 8


def test_without_kept_states_the_head_is_evaluated_again(fresh):
    fresh.prefix_states = 0
    ask(fresh, "kitchen", "Where is the apple?")
    ask(fresh, "garden", "Which plant needs water?")
    assert ask(fresh, "kitchen", "Where is the egg?") < 32  # the chat template's opening


def test_the_least_recently_used_state_is_dropped(fresh):
    fresh.prefix_states = 1
    ask(fresh, "kitchen", "Where is the apple?")
    ask(fresh, "garden", "Which plant needs water?")  # kitchen kept aside
    ask(fresh, "garage", "Where is the hammer?")  # garden kept aside, kitchen dropped
    assert ask(fresh, "kitchen", "Where is the egg?") < 32
    assert ask(fresh, "garage", "Where is the saw?") >= head_tokens(fresh, "garage") - 8
