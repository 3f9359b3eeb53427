"""What model calls cost, as one value: calls, prompt tokens, completion tokens.

A decision, an episode, a ledger and an evaluation's records all add the same triple, so
it is one type that adds with `+`:

    total = sum((Usage.of(c) for c in completions), Usage())
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol


class _Counted(Protocol):
    prompt_tokens: int
    completion_tokens: int


@dataclass(frozen=True)
class Usage:
    calls: int = 0
    prompt_tokens: int = 0
    completion_tokens: int = 0

    @property
    def tokens(self) -> int:
        return self.prompt_tokens + self.completion_tokens

    def __add__(self, other: Usage) -> Usage:
        return Usage(self.calls + other.calls, self.prompt_tokens + other.prompt_tokens,
                     self.completion_tokens + other.completion_tokens)

    def larger(self, other: Usage) -> Usage:
        """Each count the larger of the two's (two tallies of one run, one of which may
        have missed some calls)."""
        return Usage(max(self.calls, other.calls),
                     max(self.prompt_tokens, other.prompt_tokens),
                     max(self.completion_tokens, other.completion_tokens))

    @classmethod
    def of(cls, reply: _Counted) -> Usage:
        """One call: a Completion, or a ledger entry."""
        return cls(1, int(reply.prompt_tokens), int(reply.completion_tokens))

    @classmethod
    def total(cls, replies: Iterable[_Counted]) -> Usage:
        return sum((cls.of(r) for r in replies), cls())

    def to_record(self) -> dict[str, int]:
        """The keys episode records, traces and summaries have always used."""
        return {"llm_calls": self.calls, "prompt_tokens": self.prompt_tokens,
                "completion_tokens": self.completion_tokens}

    @classmethod
    def from_record(cls, rec: Mapping[str, Any]) -> Usage:
        """Read back from a record; a missing or null count is 0."""
        return cls(*(int(rec.get(k) or 0) for k in
                     ("llm_calls", "prompt_tokens", "completion_tokens")))


__all__ = ["Usage"]
