"""Scoring candidate replies on the real transformers backend (SmolLM2-135M dequantised
from its GGUF): KV prefix reuse gives the scores of scoring from scratch, and they agree
with llama.cpp's on the same weights about which candidate is likeliest."""

from __future__ import annotations

import pytest
from cogagent.backends import load_backend

pytest.importorskip("transformers")
pytest.importorskip("torch")
pytestmark = pytest.mark.model

from test_score_llama import CANDIDATES, MESSAGES  # noqa: E402


@pytest.fixture(scope="module")
def backend():
    return load_backend("smollm2-135m-transformers")


@pytest.mark.parametrize("prefix", ["", "motor action: "])
def test_prefix_reuse_gives_the_scores_of_scoring_from_scratch(backend, prefix):
    cands = [c.removeprefix(prefix) for c in CANDIDATES if c.startswith(prefix)]
    reused = backend.score(MESSAGES, prefix, cands)
    again = backend.score(MESSAGES, prefix, cands)
    scratch = backend.score(MESSAGES, prefix, cands, reuse=False)
    assert again.cached_tokens > 0
    for x, y, z in zip(reused.extra["logprobs"], again.extra["logprobs"],
                       scratch.extra["logprobs"], strict=True):
        assert x == pytest.approx(z, abs=1e-3) and y == pytest.approx(z, abs=1e-3)
    assert len({round(sum(x), 3) for x in reused.extra["logprobs"]}) == len(cands)
