"""The one request/reply protocol every backend speaks, its base class, and the errors.

A request is chat messages + a Constraint + GenerationParams; a reply is a Completion
with normalised usage, so token counts compare across llama.cpp, transformers and
OpenAI-compatible servers. `Backend` owns `complete` (validation and retries); a backend
writes `generate_once` and, if it can, `score`. Nothing here imports a heavy library.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Any, Literal

from ..userfile import finite, shown

if TYPE_CHECKING:
    from .config import ModelConfig
    from .constraints import Constraint

Role = Literal["system", "user", "assistant"]


@dataclass(frozen=True)
class Message:
    """One chat message."""

    role: Role
    content: str

    def to_dict(self) -> dict[str, str]:
        return {"role": self.role, "content": self.content}


def as_messages(messages: Sequence[Message | dict[str, str]]) -> list[Message]:
    """Accept Message objects or {"role", "content"} dicts (what the learner may hold)."""
    out: list[Message] = []
    for m in messages:
        if isinstance(m, Message):
            out.append(m)
        else:
            if m.get("role") not in ("system", "user", "assistant"):
                raise ValueError(f"message role must be system/user/assistant, got {m!r}")
            out.append(Message(m["role"], str(m["content"])))  # type: ignore[arg-type]
    if not out:
        raise ValueError("a request needs at least one message")
    return out


@dataclass(frozen=True)
class GenerationParams:
    """Sampling parameters. Greedy with a fixed seed by default, so runs reproduce."""

    temperature: float = 0.0
    seed: int = 0
    max_tokens: int = 512
    top_p: float = 1.0
    # How many times to ask again, with the parse error appended, when a reply fails
    # validation. Enforcing backends should never need it; it is the safety net.
    max_retries: int = 2

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def with_(self, **changes: Any) -> GenerationParams:
        return replace(self, **changes)


@dataclass
class Completion:
    """A reply with normalised usage. Token counts sum over validation retries."""

    text: str
    prompt_tokens: int
    completion_tokens: int
    cached_tokens: int | None
    seconds: float
    finish_reason: str
    model: str
    backend: str = ""
    attempts: int = 1
    # Parsed form of a constrained reply (set by the validation step).
    parsed: Any = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("parsed")
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Completion:
        """The Completion `to_dict` wrote; a ValueError names a field missing or of the
        wrong type (a recording is a file: its fields would fail far from it)."""
        for key, kind in _FIELD_TYPES.items():
            if key not in d and key in _REQUIRED:
                raise ValueError(f"no {key!r}")
            if key in d and (problem := _type_problem(d[key], kind)):
                raise ValueError(f"{key!r} {problem}")
        return cls(**{k: v for k, v in d.items() if k in _FIELD_TYPES})


_FIELD_TYPES = {"text": str, "prompt_tokens": "count", "completion_tokens": "count",
                "cached_tokens": "count or None", "seconds": "seconds", "finish_reason": str,
                "model": str, "backend": str, "attempts": "count", "extra": dict}
"""The type of each Completion field a record gives (`parsed` is never recorded)."""
_REQUIRED = {"text", "prompt_tokens", "completion_tokens", "cached_tokens", "seconds",
             "finish_reason", "model"}


def token_count_problem(value: Any) -> str | None:
    """Why `value` is no token count, from a server or a recording (None: it is one)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        return f"must be a whole number >= 0, got {shown(value)}"
    return None


def _type_problem(value: Any, kind: Any) -> str | None:
    if kind == "count":
        return token_count_problem(value)
    if kind == "count or None":
        return None if value is None else token_count_problem(value)
    if kind == "seconds":
        ok = (f := finite(value)) is not None and f >= 0
        return None if ok else f"must be a number of seconds >= 0, got {shown(value)}"
    return None if isinstance(value, kind) else (
        f"must be {'a string' if kind is str else 'an object'}, got {shown(value)}")


class BackendError(RuntimeError):
    """Any backend failure; the message says what is wrong and what to do."""


class ConfigError(BackendError):
    """A model config is unknown, malformed, or names weights that are not there."""


class ContextLengthError(BackendError):
    """The prompt plus max_tokens does not fit the model's context window."""


class BackendUnavailable(BackendError):
    """The server cannot be reached, or the library is not installed."""


class BackendTimeout(BackendError):
    """A request took longer than the configured timeout."""


class ConstraintViolation(BackendError):
    """Every attempt produced a reply that does not satisfy the constraint.

    Carries the last raw reply, the parse error and the usage of all attempts, so the
    caller can log it; nothing downstream ever sees an unparsed reply as if it were valid.
    """

    def __init__(self, message: str, raw: str, error: str, completion: Completion):
        super().__init__(message)
        self.raw = raw
        self.error = error
        self.completion = completion


RETRY_NOTE = (
    "Your previous reply did not follow the required format: {error}\n"
    "Reply again, following the format exactly."
)


def _generate_fitting(generate, msgs, constraint, params: GenerationParams,
                      base: GenerationParams) -> Completion:
    """One attempt; a retry whose raised token budget no longer fits the context window
    falls back to the caller's budget."""
    try:
        return generate(msgs, constraint, params)
    except ContextLengthError:
        if params.max_tokens == base.max_tokens:
            raise
        return generate(msgs, constraint, base)


def complete_validated(
    generate: Callable[[list[Message], Constraint | None, GenerationParams], Completion],
    messages: Sequence[Message | dict[str, str]],
    constraint: Constraint | None,
    params: GenerationParams,
) -> Completion:
    """Run `generate`, validate the reply, retry with the error appended, or raise.

    Every backend goes through this: enforcement can silently fail (a swallowed
    exception in a sampler callback, a truncated reply), so the reply is always parsed.
    """
    msgs = as_messages(messages)
    total_prompt = total_completion = 0
    total_cached: int | None = 0
    seconds = 0.0
    attempt_msgs = list(msgs)
    last: Completion | None = None
    error = ""
    attempt_params = params
    for attempt in range(1, params.max_retries + 2):
        c = _generate_fitting(generate, attempt_msgs, constraint, attempt_params, params)
        total_prompt += c.prompt_tokens
        total_completion += c.completion_tokens
        total_cached = None if (c.cached_tokens is None or total_cached is None) else (
            total_cached + c.cached_tokens
        )
        seconds += c.seconds
        c.prompt_tokens, c.completion_tokens = total_prompt, total_completion
        c.cached_tokens, c.seconds, c.attempts = total_cached, seconds, attempt
        last = c
        if constraint is None:
            return c
        err = constraint.validate(c.text)
        if err is None:
            c.parsed = constraint.parse(c.text)
            return c
        error = err
        if c.finish_reason == "length":
            # A cut reply asked again with the same budget comes back cut the same way
            # (greedy decoding): give the retry twice the room.
            attempt_params = attempt_params.with_(max_tokens=attempt_params.max_tokens * 2)
        attempt_msgs = [
            *msgs,
            Message("assistant", c.text),
            Message("user", RETRY_NOTE.format(error=err)),
        ]
    assert last is not None
    raise ConstraintViolation(
        f"{last.model}: reply failed constraint {constraint.describe()} after "
        f"{last.attempts} attempt(s): {error}\n--- raw reply ---\n{last.text}",
        raw=last.text,
        error=error,
        completion=last,
    )


class Backend(ABC):
    """What the engine and learner call. A backend class writes `generate_once` (one raw
    reply) and, where it has log-probabilities, `score`; `complete` is the same for all.
    A new backend is one such class and one entry in `registry.BACKENDS`."""

    name: str = "backend"
    """The registry name the backend is known by (Completion.backend)."""
    on_token: Callable[[int], None] | None = None
    """Told the number of tokens generated so far, after each, by the backends that
    decode locally (a bootstrap's live line); others never call it."""
    load_seconds: float = 0.0
    """How long loading took (weights, a server's first answer); `load_backend` measures
    it where the backend does not."""

    def __init__(self, config: ModelConfig):
        self.config = config
        """The ModelConfig the backend was loaded from."""

    def complete(self, messages: Sequence[Message | dict[str, str]],
                 constraint: Constraint | None = None,
                 params: GenerationParams | None = None) -> Completion:
        """A reply that satisfies `constraint`, validated and asked again if it does not
        (`complete_validated`); raises ConstraintViolation when every attempt fails."""
        return complete_validated(self.generate_once, messages, constraint,
                                  params or self.config.generation)

    @abstractmethod
    def generate_once(self, messages: list[Message], constraint: Constraint | None,
                      params: GenerationParams) -> Completion:
        """One reply, enforced as well as the backend can, not validated."""

    def score(self, messages: Sequence[Message], prefix: str,
              candidates: Sequence[str]) -> Completion:
        """The token log-probabilities of each candidate as the reply after `prefix`:
        a Completion with no text and `extra["logprobs"]`, one list per candidate.
        A backend with no log-probabilities keeps this refusal (and `can_score` is False)."""
        raise BackendError(f"model {self.config.id!r}: the {self.name} backend cannot score "
                           "replies (it gives no log-probabilities)")

    @property
    def can_score(self) -> bool:
        """Whether `score` is implemented (cogagent.learn.decide falls back otherwise)."""
        return type(self).score is not Backend.score

    def close(self) -> None:
        """Let go of what the backend holds (a process, a connection); it is not used
        after. Nothing to do by default."""
        return None
