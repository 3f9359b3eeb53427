"""What the steerable backends (llama.cpp, transformers) share: the decoding loop, its
sampler and llguidance mask, the KV prefix cache, the context check and score().

The loop is written here rather than left to a library's `generate()`: it reports prompt
and completion seconds apart, an error in the constraint is an error (a sampler callback
would swallow it), and the KV state of the last sequence is kept, so a prompt sharing a
prefix (the system prompt) evaluates only the rest; `cached_tokens` says how much was
reused. A subclass says how to tokenize, evaluate tokens and keep or drop the cache.

Kept states (`options.prefix_states`, default KEPT_STATES): one KV cache holds one
sequence, so a prompt with another head (another task family's worked examples, a goal
question between two decisions) used to throw away the head the next prompt needs again,
and that head cost ~2,000 new tokens (~30 s on two cores, half a Qwen bootstrap's model
time). Before the live cache loses STATE_MIN tokens or more it is copied aside (up to
`prefix_states` copies, the least recently used dropped); a prompt that shares more with
a copy than with the live cache starts from that copy. A subclass that cannot copy its
cache (`_save_state` returns None) keeps only the live one.
"""

from __future__ import annotations

import contextlib
import time
from abc import abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import chat, guidance
from .base import (
    Backend,
    BackendError,
    Completion,
    ContextLengthError,
    GenerationParams,
    Message,
)
from .config import ModelConfig
from .constraints import Constraint

KEPT_STATES = 6
"""KV states kept aside by default: the default bootstrap's heads are its five families'
worked examples and the goal questions (Qwen 1.5B: ~28 KB a token, ~110 MB a state)."""
STATE_MIN = 64
"""Tokens of KV state worth copying aside or restoring (a copy costs tens of ms; 64 tokens
of prompt cost about a second on two cores)."""


@dataclass
class KeptState:
    """A copy of the KV cache: the tokens it holds and the backend's own data."""

    tokens: tuple[int, ...]
    data: Any


def common_prefix(a: Sequence[int], b: Sequence[int]) -> int:
    """How many leading tokens `a` and `b` share."""
    n = 0
    for x, y in zip(a, b, strict=False):
        if x != y:
            break
        n += 1
    return n


def shared_length(seqs: Sequence[Sequence[int]]) -> int:
    """How many leading tokens all the token sequences share, leaving at least the last
    token of the shortest to each (scoring evaluates the shared part once)."""
    shortest = min(len(q) for q in seqs)
    return min(shortest - 1, *(common_prefix(seqs[0], q) for q in seqs))


def log_softmax(z: np.ndarray) -> np.ndarray:
    """Log-probabilities over the last axis, in float64."""
    z = z.astype(np.float64)
    z -= z.max(axis=-1, keepdims=True)
    return z - np.log(np.exp(z).sum(axis=-1, keepdims=True))


def sample(logits: np.ndarray, params: GenerationParams, rng: np.random.Generator) -> int:
    """Greedy at temperature 0 (the default: runs reproduce), else top-p sampling."""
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


class LocalBackend(Backend):
    """A model decoded here, token by token. One instance holds one KV cache (not
    thread-safe). Subclasses set `n_vocab`, `eos`, `template` and write the hooks below."""

    ENGINES: tuple[str, ...] = ("llguidance", "none")
    """`options.constraint_engine` values: llguidance masks the logits; none validates only."""
    eos: set[int]
    """Tokens that end a reply."""
    eos_text = ""
    """The EOS token's text, for chat templates that print it."""
    n_vocab: int
    template: str | None = None
    """The Jinja chat template the weights carry (chat_format = "template")."""

    def __init__(self, config: ModelConfig):
        super().__init__(config)
        self.engine = str(config.options.get("constraint_engine", "llguidance"))
        if self.engine not in self.ENGINES:
            raise BackendError(f"model {config.id!r}: constraint_engine {self.engine!r} is not "
                               f"one of {self.ENGINES} for the {self.name} backend")
        self._lltokenizer: Any = None
        self._grammars: dict[str, Any] = {}
        self.configured_states = int(config.options.get("prefix_states", KEPT_STATES))
        """The config's number of kept states (`prefix_states` may be changed, benchmarks)."""
        self.prefix_states = self.configured_states
        self._kept: list[KeptState] = []
        self.restored = 0
        """How many prompts started from a kept state (benchmarks report it)."""

    # -- what a subclass writes ----------------------------------------------------------
    @abstractmethod
    def encode(self, text: str) -> list[int]:
        """Token ids of a rendered prompt, BOS as the model wants it."""

    @abstractmethod
    def decode(self, tokens: list[int]) -> str:
        """The text of generated tokens (special tokens left out)."""

    @abstractmethod
    def _eval(self, tokens: list[int]) -> np.ndarray:
        """Evaluate `tokens` on top of the cache; the logits for the next token (a copy)."""

    @abstractmethod
    def _cached_ids(self) -> Sequence[int]:
        """The tokens whose KV state the cache holds."""

    @abstractmethod
    def _keep(self, n: int) -> int:
        """Cut the cache to its first `n` tokens; how many it kept (0: it was dropped)."""

    @abstractmethod
    def _rest_logits(self, common: int, tokens: list[int]) -> np.ndarray:
        """The logits after each of `tokens`, evaluated on the cache's first `common`
        tokens, one row each; the cache is left holding those `common` tokens."""

    @abstractmethod
    def _llg_tokenizer(self) -> Any:
        """llguidance's view of the vocabulary (built once, on first use)."""

    def _save_state(self) -> Any:
        """A copy of the live KV cache's data, or None where it cannot be copied."""
        return None

    def _load_state(self, state: KeptState) -> bool:
        """Make `state` the live cache; False (and the cache dropped) where it fails."""
        return False

    def _inference(self) -> contextlib.AbstractContextManager[Any]:
        """Around every evaluation (torch turns autograd off here)."""
        return contextlib.nullcontext()

    def forget_cache(self) -> None:
        """Drop the KV state and the kept ones, so the next prompt is evaluated cold
        (benchmarks)."""
        self._kept.clear()
        self._keep(0)

    # -- prompt --------------------------------------------------------------------------
    def render(self, messages: Sequence[Message]) -> str:
        return chat.render(self.config.chat_format, messages, self.template, self.config.id,
                           self.eos_text)

    def tokenize(self, messages: Sequence[Message]) -> list[int]:
        return self.encode(self.render(messages))

    def count_tokens(self, messages: Sequence[Message]) -> int:
        return len(self.tokenize(messages))

    def _check_context(self, n_prompt: int, params: GenerationParams) -> None:
        if n_prompt + params.max_tokens > self.config.context_length:
            raise ContextLengthError(
                f"model {self.config.id!r}: prompt is {n_prompt} tokens + max_tokens "
                f"{params.max_tokens} > context_length {self.config.context_length}; shorten "
                f"the prompt, lower max_tokens, or raise context_length in {self.config.source}")

    def _reuse_prefix(self, tokens: list[int]) -> int:
        """Keep the KV state of the longest prefix shared with `tokens` (at least one
        token is left to evaluate), from the live cache or a kept one; returns its
        length."""
        live = self._cached_ids()
        common = common_prefix(live, tokens)
        if self.prefix_states:
            common = self._swap(live, common, tokens)
        return self._keep(min(common, len(tokens) - 1))

    def _swap(self, live: Sequence[int], common: int, tokens: list[int]) -> int:
        """Copy the live cache aside where `tokens` would cut STATE_MIN or more of it,
        and start from the kept state sharing the most with `tokens` where that is
        STATE_MIN more than the live cache shares; the prefix length now live."""
        best, shared = None, common + STATE_MIN - 1
        for kept in self._kept:
            if (n := common_prefix(kept.tokens, tokens)) > shared:
                best, shared = kept, n
        if best is not None:
            self._kept.remove(best)
        if len(live) - common >= STATE_MIN:
            self._keep_aside(live)
        if best is None:
            return common
        if not self._load_state(best):
            return 0
        self.restored += 1
        return shared

    def _keep_aside(self, live: Sequence[int]) -> None:
        data = self._save_state()
        if data is None:
            return
        self._kept = [k for k in self._kept if common_prefix(k.tokens, live) < len(k.tokens)]
        self._kept.append(KeptState(tuple(live), data))
        del self._kept[:-self.prefix_states]

    # -- constraint ----------------------------------------------------------------------
    def _matcher(self, constraint: Constraint) -> Any:
        if self._lltokenizer is None:
            self._lltokenizer = self._llg_tokenizer()
        return guidance.matcher(self._lltokenizer, constraint, self._grammars)

    # -- generation ----------------------------------------------------------------------
    def generate_once(self, messages: list[Message], constraint: Constraint | None,
                      params: GenerationParams) -> Completion:
        """One generation, no validation (complete() adds that)."""
        tokens = self.tokenize(messages)
        self._check_context(len(tokens), params)
        guide = (guidance.Guide(self._matcher(constraint), self.n_vocab)
                 if constraint is not None and self.engine == "llguidance" else None)
        t0 = time.perf_counter()
        with self._inference():
            out, finish, cached, t_prompt = self._generate(tokens, constraint, guide, params)
        t_end = time.perf_counter()
        return Completion(
            text=self.decode(out), prompt_tokens=len(tokens), completion_tokens=len(out),
            cached_tokens=cached, seconds=t_end - t0, finish_reason=finish,
            model=self.config.id, backend=self.name,
            extra={"prompt_seconds": t_prompt - t0, "completion_seconds": t_end - t_prompt,
                   "engine": self.engine if constraint is not None else "none"})

    def _generate(self, tokens: list[int], constraint: Constraint | None,
                  guide: guidance.Guide | None, params: GenerationParams
                  ) -> tuple[list[int], str, int, float]:
        """The decoding loop: generated tokens, finish reason, cached prompt tokens and
        when the prompt was evaluated."""
        cached = self._reuse_prefix(tokens)
        logits = self._eval(tokens[cached:])
        t_prompt = time.perf_counter()
        rng = np.random.default_rng(params.seed)
        out: list[int] = []
        finish = "length"
        for _ in range(params.max_tokens):
            if guide is not None:
                logits = guide.mask(logits)
                if guide.error is not None:
                    finish = "constraint_error"
                    break
            token = sample(logits, params, rng)
            if guide is not None and not guide.consume(token):
                finish = "constraint_error"
                break
            if self._ends(token, out):
                finish = "stop"
                break
            if guide is not None and guide.is_stopped():
                finish = "stop"
                break
            logits = self._eval([token])
        return out, finish, cached, t_prompt

    def _ends(self, token: int, out: list[int]) -> bool:
        """Whether `token` ends the reply; if not, it is added to `out` and counted."""
        if token in self.eos:
            return True
        out.append(token)
        if self.on_token is not None:
            self.on_token(len(out))
        return False

    # -- scoring -------------------------------------------------------------------------
    def score(self, messages: Sequence[Message], prefix: str, candidates: Sequence[str], *,
              reuse: bool = True) -> Completion:
        """Log-probabilities of each candidate as the start of the reply after `prefix`.

        The tokens every candidate shares (the prompt, the prefix) are evaluated once, on
        top of the cached KV prefix as in generation; then each candidate's own tokens in
        one pass on it, the cache cut back to the shared part after each. `reuse=False`
        evaluates each candidate from scratch (the check that reuse changes nothing).
        Returns a Completion with no text: `extra["logprobs"]` holds one list per
        candidate (its tokens after the shared part); prompt_tokens counts the shared
        tokens and every candidate token.
        """
        if not candidates:
            raise BackendError("score() needs at least one candidate")
        t0 = time.perf_counter()
        head = self.render(list(messages)) + prefix
        seqs = [self.encode(head + c) for c in candidates]
        common = shared_length(seqs)
        self._check_context(max(len(q) for q in seqs), GenerationParams(max_tokens=1))
        out: list[list[float]] = []
        cached = 0
        with self._inference():
            if reuse:
                cached = self._reuse_prefix(seqs[0][:common])
                first = log_softmax(self._eval(seqs[0][cached:common]))
            for q in seqs:
                rest = q[common:]
                if not reuse:
                    self._keep(0)
                    first = log_softmax(self._eval(q[:common]))
                lps = [float(first[rest[0]])]
                if len(rest) > 1:
                    lp = log_softmax(self._rest_logits(common, rest[:-1]))
                    lps += [float(lp[i, rest[i + 1]]) for i in range(len(rest) - 1)]
                out.append(lps)
        return Completion(
            text="", prompt_tokens=common + sum(len(q) - common for q in seqs),
            completion_tokens=0, cached_tokens=cached, seconds=time.perf_counter() - t0,
            finish_reason="score", model=self.config.id, backend=self.name,
            extra={"logprobs": out, "shared_tokens": common})
