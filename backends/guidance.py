"""llguidance matchers and the logit mask they give, shared by the local backends.

Compiling a Lark grammar is the expensive part and a run asks for the same few shapes
again and again, so compiled grammars are cached by their text (bounded: the option
lists change every step). The mask is unpacked with numpy, not llguidance's torch helper:
that one is `torch.compile`d (a C++ build on first use on the CPU), and unpacking costs
well under a millisecond per token on a 49k vocabulary."""

from __future__ import annotations

from typing import Any

import numpy as np

from .base import BackendError
from .constraints import Constraint

CACHE_MAX = 64


def matcher(tokenizer: Any, constraint: Constraint, cache: dict[str, Any]) -> Any:
    """A fresh llguidance.LLMatcher for `constraint`; a grammar llguidance rejects is a
    BackendError naming the constraint."""
    import llguidance

    lark = constraint.lark()
    grammar = cache.get(lark)
    if grammar is None:
        grammar = llguidance.LLMatcher.grammar_from_lark(lark)
        is_error, warnings = llguidance.LLMatcher.validate_grammar_with_warnings(
            grammar, tokenizer)
        if is_error:
            raise BackendError(f"{constraint.describe()}: llguidance rejects the grammar: "
                               f"{warnings}")
        if len(cache) > CACHE_MAX:
            cache.clear()
        cache[lark] = grammar
    m = llguidance.LLMatcher(tokenizer, grammar)
    if m.is_error():
        raise BackendError(f"{constraint.describe()}: {m.get_error()}")
    return m


class Guide:
    """One constrained reply's matcher: which tokens may come next, and what came.

    A token the matcher refuses, or a state where it allows nothing, is recorded in
    `error` (never swallowed); the decoding loop then ends with "constraint_error".
    """

    def __init__(self, matcher: Any, n_vocab: int):
        self.matcher = matcher
        self.n_vocab = n_vocab
        self.bitmask = np.zeros((n_vocab + 31) // 32, dtype=np.int32)
        self.error: str | None = None

    def consume(self, token: int) -> bool:
        if self.error is None and not self.matcher.consume_token(token):
            self.error = f"token {token} refused: {self.matcher.get_error() or 'not allowed'}"
        return self.error is None

    def is_stopped(self) -> bool:
        return bool(self.matcher.is_stopped())

    def allowed(self) -> np.ndarray:
        """Boolean array over the vocabulary: which tokens the grammar allows next."""
        self.matcher.unsafe_compute_mask_ptr(self.bitmask.ctypes.data, self.bitmask.nbytes)
        bits = np.unpackbits(self.bitmask.view(np.uint8), bitorder="little")
        return bits[: self.n_vocab].astype(bool)

    def mask(self, logits: np.ndarray) -> np.ndarray:
        """`logits` (one row over the model's outputs) with every token the grammar does
        not allow next at -inf; a state that allows nothing sets `error`."""
        keep = np.zeros(logits.shape[-1], dtype=bool)
        if self.error is None:
            allowed = self.allowed()
            if not allowed.any():
                self.error = "the grammar allows no token here"
            n = min(len(keep), self.n_vocab)
            keep[:n] = allowed[:n]
        return np.where(keep, logits, -np.inf)
