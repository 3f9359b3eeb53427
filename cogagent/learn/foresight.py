"""The agent's own one-step look-ahead: where a move would end the task, by what the
robot knows, the agent takes it without asking (STARS-style: the agent checks options
against its own knowledge, never the simulator's).

What a move does is the one action effect the agent predicts: standing in front of a
receptacle, the robot sees what it knows the receptacle holds (unless it is closed), and
nothing else. A task whose goal rule (learned from the model's goal ranking) holds after
such a move is achieved by it: Qwen, finding a lettuce it had seen on a countertop
moments before, explored cabinets instead, and did so in every clearing attempt of a
run. Nothing here reads the kitchen: a place the robot has not seen inside predicts
nothing, so the search for an unseen thing is still the model's.
"""

from __future__ import annotations

from collections.abc import Callable

from ..engine.agent import MOVE_PREFIX, DecisionRequest
from ..productions.base import MOTOR_PREFIX, Situation

MOVE = MOTOR_PREFIX + MOVE_PREFIX
AGENT = "the agent's own look-ahead"
"""Who decided, as the decision history and a rule's provenance name it."""


def reaching_moves(request: DecisionRequest, achieved: Callable[[str, Situation], bool]
                   ) -> list[str]:
    """The moves among the request's options after which the task's goal holds by the
    agent's goal rules and its knowledge (EnvironmentKnowledge.after_move), the
    nearest first."""
    sit = request.situation
    k = sit.env
    out = []
    for o in request.options:
        place = o[len(MOVE):] if o.startswith(MOVE) else None
        if place is None or place not in k.receptacles or place == k.location \
                or not k.receptacles[place].contents:
            continue  # nothing known there would come into view: no copy to make
        if achieved(sit.task, Situation(sit.task, k.after_move(place), sit.world,
                                        list(sit.previous_tasks))):
            out.append(o)
    return sorted(out, key=lambda o: (k.distance_to(o[len(MOVE):]), o))


__all__ = ["AGENT", "reaching_moves"]
