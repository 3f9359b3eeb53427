"""llama.cpp backend (llama-cpp-python on a GGUF file).

Constraint engine, in order of preference (`options.constraint_engine`):
  * "llguidance" (default): llguidance's LLMatcher masks the logits in our own decoding
    loop (`local.LocalBackend`, shared with transformers). Measured on these 2 cores it
    costs ~5% of decode speed (SmolLM2 65 vs 68 tok/s), against 35% for llama.cpp's
    native GBNF on a 49k vocabulary (4x on gemma-3's 262k) and far worse for bounded
    free-text GBNF rules.
    The loop is ours, not a llama.cpp sampler callback, because exceptions raised inside
    that callback are swallowed (generation then runs silently unconstrained) and it
    hands processors a strided score array; here an error is an error.
  * "gbnf": llama.cpp's native grammar sampler, the fallback when llguidance is absent.
  * "none": no enforcement; validate-and-retry only.
outlines is not used on llama.cpp: it needs numba or silently runs unconstrained, it calls
`llm.reset()` after every generation (throwing away the prompt cache that a repeated
system prompt relies on), and its llama.cpp CFG path is llguidance underneath anyway.

The prompt prefix cache: llama.cpp keeps the KV state of the last sequence; a new prompt
that shares a prefix (the system prompt) re-evaluates only the rest (`LocalBackend`'s
prefix reuse over `n_tokens`). `cached_tokens` reports how many prompt tokens were reused.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import time
from collections.abc import Iterator, Sequence
from typing import Any

import llama_cpp
import llama_cpp.llama_cpp as llama_lib
import numpy as np

from .base import GenerationParams
from .config import ModelConfig, resolve_weights
from .constraints import Constraint
from .guidance import Guide
from .local import KeptState, LocalBackend


@contextlib.contextmanager
def extra_buffers_disabled(disable: bool = True) -> Iterator[None]:
    """Load models without llama.cpp's "extra buffer types" (AMX tiles, weight repacking).

    Why: on these machines the CPU reports AMX and llama.cpp compiled with -march=native
    uses it, but the VM faults on the first `ldtilecfg` (general protection fault in
    ggml_backend_amx_mul_mat): every decode segfaults. llama-cpp-python does not expose
    `use_extra_bufts`, so the default model params are patched while a model loads.
    A config can opt back in with `options.extra_buffers = true`.
    """
    if not disable:
        yield
        return
    orig = llama_lib.llama_model_default_params

    def params() -> Any:
        p = orig()
        p.use_extra_bufts = False
        return p

    llama_lib.llama_model_default_params = params
    try:
        yield
    finally:
        llama_lib.llama_model_default_params = orig


class LlamaCppBackend(LocalBackend):
    """A loaded GGUF model. One instance holds one llama.cpp context (not thread-safe)."""

    name = "llama_cpp"
    ENGINES = ("llguidance", "gbnf", "none")

    def __init__(self, config: ModelConfig):
        super().__init__(config)
        opts = config.options
        if self.engine == "llguidance":
            try:
                import llguidance  # noqa: F401
            except ImportError:  # pragma: no cover - depends on the install
                self.engine = "gbnf"
        path = resolve_weights(config)
        t0 = time.perf_counter()
        threads = int(opts.get("threads", os.cpu_count() or 2))
        with extra_buffers_disabled(not opts.get("extra_buffers", False)):
            self.llm = llama_cpp.Llama(
                model_path=str(path), n_ctx=config.context_length, n_threads=threads,
                # prompt evaluation: the same threads unless the config says otherwise
                # (llama-cpp-python would otherwise take every core for it)
                n_threads_batch=int(opts.get("threads_batch", threads)),
                n_batch=int(opts.get("n_batch", 512)), seed=config.generation.seed,
                verbose=bool(opts.get("verbose", False)))
        self.load_seconds = time.perf_counter() - t0
        self.vocab = llama_cpp.llama_model_get_vocab(self.llm.model)
        self.n_vocab = llama_cpp.llama_vocab_n_tokens(self.vocab)
        self.eos = {t for t in range(self.n_vocab) if llama_cpp.llama_vocab_is_eog(self.vocab, t)}
        self.template = self.llm.metadata.get("tokenizer.chat_template")

    # -- the hooks of LocalBackend -------------------------------------------------------
    def encode(self, text: str) -> list[int]:
        return self.llm.tokenize(text.encode("utf-8"), add_bos=True, special=True)

    def decode(self, tokens: list[int]) -> str:
        return self.llm.detokenize(tokens).decode("utf-8", errors="replace")

    def _logits(self, i: int) -> np.ndarray:
        ptr = llama_cpp.llama_get_logits_ith(self.llm.ctx, i)
        return np.ctypeslib.as_array(ptr, shape=(self.n_vocab,)).copy()

    def _eval(self, tokens: list[int]) -> np.ndarray:
        self.llm.eval(tokens)
        return self._logits(-1)

    def _cached_ids(self) -> Sequence[int]:
        return self.llm._input_ids

    def _keep(self, n: int) -> int:
        self.llm.n_tokens = n  # eval() drops the KV cells beyond n_tokens
        return n

    def _save_state(self) -> Any:
        """The KV cells of sequence 0 (the only one), as llama.cpp serialises them."""
        ctx = self.llm.ctx
        self.llm._ctx.kv_cache_seq_rm(-1, self.llm.n_tokens, -1)  # only what n_tokens holds
        size = llama_lib.llama_state_seq_get_size(ctx, 0)
        buf = (ctypes.c_uint8 * size)()
        n = llama_lib.llama_state_seq_get_data(ctx, buf, size, 0)
        return (buf, n) if n else None

    def _load_state(self, state: KeptState) -> bool:
        buf, n = state.data
        self.llm._ctx.kv_cache_seq_rm(-1, 0, -1)
        if llama_lib.llama_state_seq_set_data(self.llm.ctx, buf, n, 0) != n:
            self._keep(0)
            return False
        self.llm.input_ids[:len(state.tokens)] = state.tokens
        self.llm.n_tokens = len(state.tokens)
        return True

    def _rest_logits(self, common: int, tokens: list[int]) -> np.ndarray:
        self.llm._batch.set_batch(tokens, n_past=common, logits_all=True)
        self.llm._ctx.decode(self.llm._batch)
        rows = np.stack([self._logits(i) for i in range(len(tokens))])
        self.llm._ctx.kv_cache_seq_rm(-1, common, -1)  # back to the shared part
        return rows

    def _llg_tokenizer(self) -> Any:
        import warnings

        import llguidance.llamacpp

        # llguidance reads every token's attributes through a llama-cpp-python call
        # that warns it is deprecated, once per token (49k-262k warnings).
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*llama_token_get_attr.*")
            return llguidance.llamacpp.lltokenizer_from_vocab(self.vocab,
                                                              eos_token=sorted(self.eos))

    # -- the GBNF engine -----------------------------------------------------------------
    def _generate(self, tokens: list[int], constraint: Constraint | None,
                  guide: Guide | None, params: GenerationParams
                  ) -> tuple[list[int], str, int, float]:
        if constraint is not None and self.engine == "gbnf":
            return self._generate_gbnf(tokens, constraint, params)
        return super()._generate(tokens, constraint, guide, params)

    def _generate_gbnf(self, tokens: list[int], constraint: Constraint,
                       params: GenerationParams) -> tuple[list[int], str, int, float]:
        """Native GBNF through llama.cpp's sampler chain (the fallback engine)."""
        grammar = llama_cpp.LlamaGrammar.from_string(constraint.gbnf(), verbose=False)
        cached = self._reuse_prefix(tokens)
        self.llm.set_seed(params.seed)
        temp = params.temperature if params.temperature > 0 else 0.0
        out: list[int] = []
        finish = "length"
        t_prompt = 0.0
        # generate() does its own prefix matching against the KV state we just kept.
        gen = self.llm.generate(tokens, temp=temp, top_p=params.top_p, top_k=0, min_p=0.0,
                                repeat_penalty=1.0, grammar=grammar)
        for token in gen:
            if not t_prompt:
                t_prompt = time.perf_counter()
            if self._ends(token, out):
                finish = "stop"
                break
            if len(out) >= params.max_tokens:
                break
        gen.close()
        return out, finish, cached, t_prompt or time.perf_counter()
