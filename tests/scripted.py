"""The one fake backend of the tests: scripted replies, no model (like llm's MockModel).
Like every backend it writes only `generate_once`; `Backend.complete` validates.

    backend = ScriptedBackend(["[Option]\\n\\"open Fridge_1\\"\\n[End]"])
    backend.complete(messages, constraint)   # validated as a real backend's reply is

A reply is text, or a function of the constraint giving text (to answer with one of the
options the constraint offers). What each call was asked is kept in `prompts`. The
`scripted_backend` fixture (conftest.py) hands this class to a test.
"""

from __future__ import annotations

from cogagent.backends import Backend, Completion
from cogagent.backends.config import ModelConfig


class ScriptedBackend(Backend):
    name = "scripted"

    def __init__(self, replies=(), *, prompt_tokens: int = 100, completion_tokens: int = 20,
                 config: ModelConfig | None = None):
        self.replies = list(replies)
        self.prompts: list[list] = []
        self.tokens = (prompt_tokens, completion_tokens)
        super().__init__(config or ModelConfig(id="scripted", backend="scripted", source="test"))

    def generate_once(self, messages, constraint, params) -> Completion:
        self.prompts.append(list(messages))
        text = self.replies.pop(0)
        text = text(constraint) if callable(text) else text
        return Completion(text, *self.tokens, 0, 0.01, "stop", "scripted", self.name)

    __call__ = generate_once  # complete_validated takes the generating function
