"""The real transformers backend on the CPU: SmolLM2-135M-Instruct from its GGUF (dequantised
to fp32 through transformers' gguf_file loader), short prompts, one model at a time."""

from __future__ import annotations

import importlib.util
import random
import subprocess
import sys

import pytest
from cogagent.backends import (
    Choice,
    ConfigError,
    ConstraintViolation,
    ContextLengthError,
    GenerationParams,
    Message,
    SectionReply,
    load_backend,
)
from cogagent.backends.config import parse_config
from learn_helpers import OPTION_PREFIXES, ROBOT_SYSTEM, action_prompt, pick_best

_NEEDED = ("torch", "transformers", "gguf", "accelerate", "llguidance")
_MISSING = [m for m in _NEEDED if importlib.util.find_spec(m) is None]
pytestmark = [
    pytest.mark.model,
    pytest.mark.skipif(bool(_MISSING), reason=f"transformers backend needs {_MISSING}: "
                       f"pip install 'cogagent[transformers]'"),
]

MODEL = "smollm2-135m-transformers"
PIECES = ["open", "pick up", "put", "slice", "Fridge_683c888d", "Egg_113844f2", "'done'",
          '"quoted"', "a/an <object>", "x/y\\z", "[Knife]", "café", "#1"]


def random_options(rng: random.Random) -> list[str]:
    opts: set[str] = set()
    while len(opts) < rng.randint(2, 5):
        opts.add(rng.choice(OPTION_PREFIXES) + " ".join(rng.sample(PIECES, rng.randint(1, 2))))
    return sorted(opts, key=lambda _: rng.random())


def section(opts: list[str]) -> SectionReply:
    return SectionReply([("Current Task", 20), ("Option Suggestion", 1), ("Purpose", 20)],
                        "Option Suggestion", opts)


@pytest.fixture(scope="module")
def tf():
    return load_backend(MODEL)


def check_usage(r) -> None:
    assert r.prompt_tokens > 0 and r.completion_tokens > 0 and r.seconds > 0
    assert r.cached_tokens is not None and 0 <= r.cached_tokens < r.prompt_tokens
    assert r.finish_reason == "stop" and r.model == MODEL and r.backend == "transformers"
    assert r.extra["prompt_seconds"] > 0 and r.extra["completion_seconds"] > 0


def test_loaded_on_the_cpu_in_fp32(tf):
    import torch

    assert tf.load_seconds > 0 and tf.template and "<|im_start|>" in tf.template
    p = next(tf.model.parameters())
    assert p.device.type == "cpu" and p.dtype == torch.float32
    assert tf.render([Message("user", "hi")]).endswith("<|im_start|>assistant\n")


def test_choice_always_names_a_legal_option(tf):
    rng = random.Random(11)
    for _ in range(4):
        opts = random_options(rng)
        r = pick_best(tf, opts)
        assert r.attempts == 1 and r.parsed in opts and r.text.strip() == r.parsed
        check_usage(r)
        assert r.extra["engine"] == "llguidance"


def test_section_reply_always_names_a_legal_option(tf):
    rng = random.Random(5)
    for _ in range(2):
        opts = random_options(rng)
        c = section(opts)
        r = tf.complete(action_prompt(opts, c, "apple"), c,
                        GenerationParams(max_tokens=90, max_retries=0))
        assert r.attempts == 1, r.text
        assert r.parsed.option in opts and c.parse(r.text).option == r.parsed.option
        check_usage(r)


def test_prefix_cache_and_determinism(tf):
    sys_msg = Message("system", ROBOT_SYSTEM + " " + "Remember the kitchen layout. " * 10)
    p = GenerationParams(max_tokens=6)
    a = tf.complete([sys_msg, Message("user", "first question")], None, p)
    b = tf.complete([sys_msg, Message("user", "second, different question")], None, p)
    assert b.cached_tokens is not None and 60 <= b.cached_tokens < b.prompt_tokens
    again = tf.complete([sys_msg, Message("user", "first question")], None, p)
    assert again.text == a.text and again.completion_tokens == a.completion_tokens


def test_processor_plugs_into_generate(tf):
    """GuidanceLogitsProcessor is a transformers LogitsProcessor: generate() obeys it too."""
    import torch
    from transformers import LogitsProcessorList

    opts = ["motor action: open Fridge_1", "special action: 'done'"]
    c = Choice(opts)
    ids = tf.tokenize([Message("user", "Which one? " + " or ".join(opts))])
    proc = tf._processor(c, len(ids))
    out = tf.model.generate(torch.tensor([ids]), logits_processor=LogitsProcessorList([proc]),
                            max_new_tokens=30, do_sample=False,
                            eos_token_id=sorted(tf.eos), pad_token_id=min(tf.eos))
    text = tf.tokenizer.decode(out[0, len(ids):], skip_special_tokens=True)
    assert proc.error is None and c.parse(text) in opts


def test_unenforced_bad_reply_is_caught(tf, monkeypatch):
    monkeypatch.setattr(tf, "engine", "none")
    c = Choice(["zzqx option one", "zzqx option two"])
    with pytest.raises(ConstraintViolation) as ei:
        tf.complete([Message("user", "Say hello.")], c,
                    GenerationParams(max_tokens=8, max_retries=1))
    assert ei.value.completion.attempts == 2 and ei.value.raw


def test_prompt_longer_than_context(tf):
    with pytest.raises(ContextLengthError, match="context_length 8192"):
        tf.complete([Message("user", "word " * 9000)], None, GenerationParams(max_tokens=10))


def test_converted_copy_gives_the_same_reply(tf):
    """The second load comes from the dequantised copy in the cache, and answers the same."""
    second = load_backend(MODEL)
    assert "transformers" in second.loaded_from and not second.loaded_from.endswith(".gguf")
    opts = ["motor action: open Fridge_1", "special action: 'done'"]
    msgs = [Message("user", "Pick one: " + "; ".join(opts))]
    p = GenerationParams(max_tokens=30, max_retries=0)
    assert second.complete(msgs, Choice(opts), p).text == tf.complete(msgs, Choice(opts), p).text
    del second


def test_not_a_gguf_file_is_a_clear_error(tmp_path):
    bad = tmp_path / "broken.gguf"
    bad.write_bytes(b"not a model" * 100)
    cfg = parse_config({"id": "broken", "backend": "transformers",
                        "weights": {"path": str(bad)}, "options": {"convert_cache": False}},
                       "test")
    with pytest.raises(ConfigError, match="not a GGUF file") as ei:
        load_backend(cfg)
    assert "llama_cpp backend" in str(ei.value)


def test_importing_the_backend_module_imports_no_torch():
    code = ("import sys, cogagent.backends.transformers_backend; "
            "print('torch' in sys.modules, 'transformers' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "False False"
