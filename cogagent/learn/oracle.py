"""The world-knowledge oracle: a constrained true/false/unknown question to the model,
asked once per statement (WorldKnowledge remembers and persists the answer)."""

from __future__ import annotations

from collections.abc import Callable

from ..backends import Message, TriState
from .caller import ModelCaller
from .prompts import render, system_prompt


def llm_oracle(call: ModelCaller, task: Callable[[], str] = lambda: "") -> Callable[
        [str], bool | None]:
    """An oracle for WorldKnowledge; `task` names the current task for the ledger. Where
    the model's config asks by `score` (cogagent.learn.decide), the answer is the sign of
    log P(true) - log P(false) as the reply, with no generation."""
    from .decide import Scorer, configured

    def ask(statement: str) -> bool | None:
        messages = [Message("system", system_prompt()),
                    Message("user", render("oracle", statement=statement))]
        if configured(call).way == "score" and call.backend.can_score:
            true, false = Scorer(call, "sum").values("oracle", task(), messages, "",
                                                     ["true", "false"])
            return true > false
        c = call("oracle", task(), messages, TriState(), 8)
        return None if c is None else TriState.as_bool(c.parsed)
    return ask
