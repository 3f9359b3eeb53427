"""The episode as one growing conversation (`[decide] conversation = true`, or
`--decide option:examples:conversation`; issue 31).

Why: on a CPU a decision costs its new prompt tokens. A local backend keeps the KV state
of the longest token prefix a prompt shares with the last one (backends.local), but the
listed views re-send the whole situation at every step, so ~425 tokens are new each
time although one step changed little. Here the first decision of an episode sends the
full messages (learn.views.prompt_view); each later one sends the last exchange, the
model's reply included, and one user message saying what changed since: the steps taken
(the rules' steps too) and how they went, the task stack where it changed, what came
into or went out of view, the receptacles whose state changed, the place, the gripper,
and the options now as the view lists them (the grammar offers exactly those, as ever).
Only that message and the reply are new to the backend.

Each head (the messages before the situation: the system prompt and the worked examples
of the current task's family) has its own conversation: a subtask of another family
parks the one under way, and the task's next decision after the subtask goes on with it
(the local backends keep the parked KV state aside, backends.local's kept states, so
only the delta is new). It starts again from the full messages in a new episode
(another agent, another top-level task, a history that restarted), where a short name
came to mean another thing, after a reply that broke its format, and where it would
outgrow the context: the backend config's context_length less
the reply's bound and MARGIN, the messages' length estimated from their characters
(CHARS_PER_TOKEN; a replay, which has no tokenizer, restarts where its recording did).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..backends import Message
from ..engine.agent import DecisionRequest
from .curriculum import describe_task
from .prompts import bullet, render
from .views import blacklisted_lines, place_of, receptacle_state, step_line, where

CHARS_PER_TOKEN = 3.0
"""The estimate of a message's tokens: Qwen2.5's tokenizer reads 3.4 characters a token
of these prompts (its bootstrap's 243 calls); fewer here errs towards restarting."""
TOKENS_PER_MESSAGE = 4
"""A turn's own markers (<|im_start|>role, <|im_end|>)."""
MARGIN = 256
"""Context tokens kept free beyond the reply's bound."""
STEPS_SHOWN = 8
"""Steps since the last decision that the delta lists (the rules may have taken many)."""
CHANGES_SHOWN = 8
"""Things or receptacles a delta lists under one heading; the rest are counted."""
PARKED = 6
"""Conversations of other heads kept to go on with (the backends' KEPT_STATES)."""


def estimate_tokens(messages: list[Message]) -> int:
    """The messages' prompt tokens as estimated from their characters alone."""
    return sum(int(len(m.content) / CHARS_PER_TOKEN) + TOKENS_PER_MESSAGE for m in messages)


@dataclass(frozen=True)
class Seen:
    """The situation a decision was asked in: what the next delta is measured from."""

    agent: Any
    steps: int
    stack: tuple[str, ...]
    things: dict[str, str]
    """Each thing in view (not the gripper's) and its line."""
    receptacles: dict[str, str]
    """Each known receptacle's state (a receptacle that came to be known is new)."""
    names: dict[str, str]
    """The short names the conversation has used (ids.ShortIds)."""
    head: tuple[Message, ...]
    """The messages before the situation's, as the full prompt had them."""

    @classmethod
    def of(cls, request: DecisionRequest, full: list[Message], name: Any) -> Seen:
        env = request.situation.env
        return cls(request.agent, len(request.agent.history), stack_of(request),
                   {o.id: thing_line(o) for o in env.objects.values()
                    if o.visible and o.location != "RobotGripper"},
                   {r.id: receptacle_state(r) for r in env.receptacles.values()},
                   dict(getattr(name, "short", {})), tuple(full[:-1]))


def stack_of(request: DecisionRequest) -> tuple[str, ...]:
    return tuple(f.task for f in request.agent.stack.frames) or (request.situation.task,)


def thing_line(o: Any) -> str:
    return f" * {o.id} {where(o)}" + (", sliced" if o.is_sliced else "")


def listed(lines: list[str], limit: int = CHANGES_SHOWN) -> list[str]:
    return lines[:limit] + ([f" * and {len(lines) - limit} more"] if len(lines) > limit
                            else [])


class Conversation:
    """One decider's conversation with the model, an episode long (the module's
    docstring). `starts` counts how often it began from the full messages."""

    def __init__(self) -> None:
        self.sent: list[Message] = []
        self.seen: Seen | None = None
        self.pending: Seen | None = None
        self.parked: dict[tuple[Message, ...], tuple[list[Message], Seen]] = {}
        """The conversations of other heads, by head, the latest last."""
        self.starts = 0

    def reset(self) -> None:
        """The next decision starts from the full messages (every head's)."""
        self.sent, self.seen = [], None
        self.parked.clear()

    def _switch(self, head: tuple[Message, ...]) -> None:
        """Park the conversation under way and take up `head`'s, if it has one."""
        if self.seen is None or self.seen.head == head:
            return
        if self.sent:
            self.parked[self.seen.head] = (self.sent, self.seen)
            while len(self.parked) > PARKED:
                del self.parked[next(iter(self.parked))]
        self.sent, self.seen = self.parked.pop(head, ([], None))

    def messages(self, request: DecisionRequest, full: list[Message], choices: list[str],
                 name: Any, descriptions: dict[str, str], budget: int) -> list[Message]:
        """What to send for `request`: the conversation and the delta, or `full` (the
        prompt's messages) where it starts again; `choices` are the options the reply
        may name, `budget` the prompt tokens it may grow to."""
        self.pending = Seen.of(request, full, name)
        self._switch(self.pending.head)
        if self.continues():
            grown = [*self.sent, Message("user", name(self.delta(request, choices,
                                                                 descriptions)))]
            if estimate_tokens(grown) <= budget:
                return grown
        self.starts += 1
        return full

    def continues(self) -> bool:
        """Whether the last decision's conversation goes on to the one being asked."""
        seen, now = self.seen, self.pending
        if seen is None or now is None or not self.sent:
            return False
        return (now.agent is seen.agent and now.steps >= seen.steps
                and now.stack[0] == seen.stack[0] and now.head == seen.head
                and all(now.names.get(i) == n for i, n in seen.names.items()))

    def answered(self, exchange: list[Message] | None) -> None:
        """After the decision: `exchange`, the messages sent and the reply (None: the
        reply broke its format, and the next decision starts again)."""
        if exchange is None:
            self.reset()
            return
        self.sent, self.seen = list(exchange), self.pending

    def delta(self, request: DecisionRequest, choices: list[str],
              descriptions: dict[str, str]) -> str:
        """The user message of what changed since the last decision, with the options."""
        seen, now = self.seen, self.pending
        assert seen is not None and now is not None
        env = request.situation.env
        steps = request.agent.history[seen.steps:]
        shown = [step_line(r) for r in steps[-STEPS_SHOWN:]]
        if len(steps) > STEPS_SHOWN:
            shown.insert(0, f" * {len(steps) - STEPS_SHOWN} earlier steps")
        blocks = []
        if now.stack != seen.stack:
            task = request.situation.task
            desc = describe_task(task, descriptions)
            blocks.append(f"Task: {task}" + (f" ({desc})" if desc else "")
                          + f"\nTask stack: {' > '.join(now.stack)}")
        came = [line for i, line in now.things.items() if seen.things.get(i) != line]
        went = [thing_line(env.objects[i]) for i in seen.things
                if i not in now.things and i in env.objects]
        changed = [f" * {r} {env.distance_to(r):.1f} m, {state}"
                   for r, state in now.receptacles.items() if seen.receptacles.get(r) != state]
        for heading, lines in (("Now in view", came), ("Out of view", went),
                               ("Receptacles new or changed", changed)):
            if lines:
                blocks.append(f"{heading}:\n" + "\n".join(listed(lines)))
        return render("decide_delta", steps=bullet(shown),
                      changes="".join("\n\n" + b for b in blocks),
                      place=place_of(env), gripper=env.gripper or "nothing",
                      options=bullet([f" * {o}" for o in choices]),
                      blacklisted=blacklisted_lines(request))


__all__ = ["CHARS_PER_TOKEN", "MARGIN", "Conversation", "Seen", "estimate_tokens"]
