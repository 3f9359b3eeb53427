"""llama.cpp backend (llama-cpp-python on a GGUF file).

Constraint engine, in order of preference (`options.constraint_engine`):
  * "llguidance" (default): llguidance's LLMatcher masks the logits in a decoding loop
    written here. Measured on these 2 cores it costs ~5% of decode speed (SmolLM2 65 vs
    68 tok/s), against 35% for llama.cpp's native GBNF on a 49k vocabulary (4x on
    gemma-3's 262k) and far worse for bounded free-text GBNF rules.
    The loop is ours, not a llama.cpp sampler callback, because exceptions raised inside
    that callback are swallowed (generation then runs silently unconstrained) and it
    hands processors a strided score array; here an error is an error.
  * "gbnf": llama.cpp's native grammar sampler, the fallback when llguidance is absent.
  * "none": no enforcement; validate-and-retry only.
outlines is not used on llama.cpp: it needs numba or silently runs unconstrained, it calls
`llm.reset()` after every generation (throwing away the prompt cache that a repeated
system prompt relies on), and its llama.cpp CFG path is llguidance underneath anyway.

The prompt prefix cache: llama.cpp keeps the KV state of the last sequence; a new prompt
that shares a prefix (the system prompt) re-evaluates only the rest. `cached_tokens`
reports how many prompt tokens were reused.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import llama_cpp
import llama_cpp.llama_cpp as llama_lib
import numpy as np

from . import chat, guidance
from .base import (
    BackendError,
    Completion,
    ContextLengthError,
    GenerationParams,
    Message,
    complete_validated,
    shared_length,
)
from .config import ModelConfig, resolve_weights
from .constraints import Constraint

ENGINES = ("llguidance", "gbnf", "none")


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


def _sample(logits: np.ndarray, params: GenerationParams, rng: np.random.Generator) -> int:
    if params.temperature <= 0:
        return int(np.argmax(logits))
    z = logits.astype(np.float64) / params.temperature
    z -= z.max()
    p = np.exp(z)
    p /= p.sum()
    if params.top_p < 1.0:
        order = np.argsort(-p)
        keep = order[: int(np.searchsorted(np.cumsum(p[order]), params.top_p)) + 1]
        q = np.zeros_like(p)
        q[keep] = p[keep]
        p = q / q.sum()
    return int(rng.choice(len(p), p=p))


class LlamaCppBackend:
    """A loaded GGUF model. One instance holds one llama.cpp context (not thread-safe)."""

    name = "llama_cpp"
    on_token: Callable[[int], None] | None = None
    """Told the number of tokens generated so far, after each (a bootstrap's live line)."""

    def __init__(self, config: ModelConfig):
        self.config = config
        opts = config.options
        self.engine = str(opts.get("constraint_engine", "llguidance"))
        if self.engine not in ENGINES:
            raise BackendError(f"model {config.id!r}: constraint_engine {self.engine!r} is not "
                               f"one of {ENGINES}")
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
        self.eog = {t for t in range(self.n_vocab) if llama_cpp.llama_vocab_is_eog(self.vocab, t)}
        self.template = self.llm.metadata.get("tokenizer.chat_template")
        self._tokenizer: Any = None
        self._grammars: dict[str, Any] = {}

    # -- prompt ---------------------------------------------------------------------
    def render(self, messages: Sequence[Message]) -> str:
        return chat.render(self.config.chat_format, messages, self.template, self.config.id)

    def tokenize(self, messages: Sequence[Message]) -> list[int]:
        return self.llm.tokenize(self.render(messages).encode("utf-8"), add_bos=True,
                                 special=True)

    def _check_context(self, n_prompt: int, params: GenerationParams) -> None:
        if n_prompt + params.max_tokens > self.config.context_length:
            raise ContextLengthError(
                f"model {self.config.id!r}: prompt is {n_prompt} tokens + max_tokens "
                f"{params.max_tokens} > context_length {self.config.context_length}; shorten "
                f"the prompt, lower max_tokens, or raise context_length in {self.config.source}")

    def _reuse_prefix(self, tokens: list[int]) -> int:
        """Keep the KV state of the longest shared prefix (at least one token re-evaluated)."""
        cached = self.llm._input_ids
        n = 0
        for a, b in zip(cached, tokens, strict=False):
            if a != b:
                break
            n += 1
        n = min(n, len(tokens) - 1)
        self.llm.n_tokens = n  # eval() drops the KV cells beyond n_tokens
        return n

    # -- constraint -----------------------------------------------------------------
    def _matcher(self, constraint: Constraint) -> Any:
        import llguidance.llamacpp

        if self._tokenizer is None:
            import warnings

            # llguidance reads every token's attributes through a llama-cpp-python call
            # that warns it is deprecated, once per token (49k-262k warnings).
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=".*llama_token_get_attr.*")
                self._tokenizer = llguidance.llamacpp.lltokenizer_from_vocab(
                    self.vocab, eos_token=sorted(self.eog))
        return guidance.matcher(self._tokenizer, constraint, self._grammars)

    # -- generation -----------------------------------------------------------------
    def generate_once(self, messages: list[Message], constraint: Constraint | None,
                      params: GenerationParams) -> Completion:
        """One generation, no validation (complete() adds that)."""
        tokens = self.tokenize(messages)
        self._check_context(len(tokens), params)
        matcher = (self._matcher(constraint)
                   if constraint is not None and self.engine == "llguidance" else None)
        t0 = time.perf_counter()
        if constraint is not None and self.engine == "gbnf":
            out, finish, cached, t_prompt = self._generate_gbnf(tokens, constraint, params)
        else:
            out, finish, cached, t_prompt = self._generate_loop(tokens, matcher, params)
        t_end = time.perf_counter()
        text = self.llm.detokenize(out).decode("utf-8", errors="replace")
        return Completion(
            text=text, prompt_tokens=len(tokens), completion_tokens=len(out),
            cached_tokens=cached, seconds=t_end - t0, finish_reason=finish,
            model=self.config.id, backend=self.name,
            extra={"prompt_seconds": t_prompt - t0, "completion_seconds": t_end - t_prompt,
                   "engine": self.engine if constraint is not None else "none"})

    def _generate_loop(self, tokens: list[int], matcher: Any, params: GenerationParams
                       ) -> tuple[list[int], str, int, float]:
        cached = self._reuse_prefix(tokens)
        self.llm.eval(tokens[cached:])
        t_prompt = time.perf_counter()
        rng = np.random.default_rng(params.seed)
        words = (self.n_vocab + 31) // 32
        bitmask = np.zeros(words, dtype=np.int32)
        out: list[int] = []
        finish = "length"
        for _ in range(params.max_tokens):
            ptr = llama_cpp.llama_get_logits_ith(self.llm.ctx, -1)
            logits = np.ctypeslib.as_array(ptr, shape=(self.n_vocab,)).copy()
            if matcher is not None:
                matcher.unsafe_compute_mask_ptr(bitmask.ctypes.data, bitmask.nbytes)
                allowed = np.unpackbits(bitmask.view(np.uint8), bitorder="little")
                logits[allowed[: self.n_vocab] == 0] = -np.inf
                if not np.isfinite(logits).any():
                    finish = "constraint_error"
                    break
            token = _sample(logits, params, rng)
            if matcher is not None and not matcher.consume_token(token):
                finish = "constraint_error"
                break
            if token in self.eog:
                finish = "stop"
                break
            out.append(token)
            if self.on_token is not None:
                self.on_token(len(out))
            if matcher is not None and matcher.is_stopped():
                finish = "stop"
                break
            self.llm.eval([token])
        return out, finish, cached, t_prompt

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
            if token in self.eog:
                finish = "stop"
                break
            out.append(token)
            if self.on_token is not None:
                self.on_token(len(out))
            if len(out) >= params.max_tokens:
                break
        gen.close()
        return out, finish, cached, t_prompt or time.perf_counter()

    def complete(self, messages: Sequence[Message | dict[str, str]],
                 constraint: Constraint | None = None,
                 params: GenerationParams | None = None) -> Completion:
        return complete_validated(self.generate_once, messages, constraint,
                                  params or self.config.generation)

    def count_tokens(self, messages: Sequence[Message]) -> int:
        return len(self.tokenize(messages))

    # -- scoring --------------------------------------------------------------------
    can_score = True
    """score() gives each candidate reply's token log-probabilities (cogagent.learn.decide)."""

    def score(self, messages: Sequence[Message], prefix: str, candidates: Sequence[str], *,
              reuse: bool = True) -> Completion:
        """Log-probabilities of each candidate as the start of the reply after `prefix`.

        The tokens every candidate shares (the prompt, the prefix) are evaluated once, on
        top of the cached KV prefix as in generation; then for each candidate the KV cells
        past the shared part are dropped and only its own tokens are evaluated, in one
        batch with logits at every position. `reuse=False` evaluates each candidate from
        scratch (the check that reuse changes nothing). Returns a Completion with no
        text: `extra["logprobs"]` holds one list per candidate (its tokens after the
        shared part); prompt_tokens counts the shared tokens and every candidate token.
        """
        if not candidates:
            raise BackendError("score() needs at least one candidate")
        t0 = time.perf_counter()
        head = self.render(list(messages)) + prefix
        seqs = [self.llm.tokenize((head + c).encode("utf-8"), add_bos=True, special=True)
                for c in candidates]
        common = shared_length(seqs)
        self._check_context(max(len(q) for q in seqs), GenerationParams(max_tokens=1))
        cached = 0
        if reuse:
            cached = self._reuse_prefix(seqs[0][:common])
            self.llm.eval(seqs[0][cached:common])
            first = self._log_softmax(-1)
        out: list[list[float]] = []
        for q in seqs:
            rest = q[common:]
            if not reuse:
                self.llm.n_tokens = 0
                self.llm.eval(q[:common])
                first = self._log_softmax(-1)
            lps = [float(first[rest[0]])]
            if len(rest) > 1:
                self.llm._ctx.kv_cache_seq_rm(-1, common, -1)
                self.llm._batch.set_batch(rest[:-1], n_past=common, logits_all=True)
                self.llm._ctx.decode(self.llm._batch)
                lps += [float(self._log_softmax(i)[rest[i + 1]]) for i in range(len(rest) - 1)]
            out.append(lps)
        # leave the cache holding the shared part only, as eval() would
        self.llm._ctx.kv_cache_seq_rm(-1, common, -1)
        self.llm.n_tokens = common
        self.llm.input_ids[:common] = seqs[0][:common]
        return Completion(
            text="", prompt_tokens=common + sum(len(q) - common for q in seqs),
            completion_tokens=0, cached_tokens=cached, seconds=time.perf_counter() - t0,
            finish_reason="score", model=self.config.id, backend=self.name,
            extra={"logprobs": out, "shared_tokens": common})

    def _log_softmax(self, i: int) -> np.ndarray:
        ptr = llama_cpp.llama_get_logits_ith(self.llm.ctx, i)
        z = np.ctypeslib.as_array(ptr, shape=(self.n_vocab,)).astype(np.float64)
        z -= z.max()
        return z - np.log(np.exp(z).sum())
