"""A labelled decision set: agent situations with the options a reference policy accepts.

An item is what an action source is shown (knowledge, task stack, previous tasks, action
history, the agent's options, the blacklist) plus the legal options (build_options) and
the acceptable ones. The reference policy is the hand-written rules, and it sees only
what the agent knows: an option is acceptable when some hand-written rule of the current
task whose precondition holds now gives it under some binding whose action can be taken
(`acceptable`); `reference` keeps the narrower set the engine itself would fire (each
applicable rule's nearest binding, Agent.applicable). Nothing comes from the simulator's
ground truth. Items are made by benchmarks/make_decisions.py and read back with
`load_items`/`item_request`, so the labels can be recomputed from the stored item.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..engine.agent import Agent, DecisionRequest, StepRecord
from ..knowledge.environment import knowledge_from_dict, knowledge_to_dict
from ..knowledge.world import WorldKnowledge
from ..productions.base import DONE, MOTOR_PREFIX, QUIT, SUBTASK_PREFIX, Situation
from ..productions.memory import ProceduralMemory, ruleset_path
from ..productions.rule_lang import MAX_BINDINGS, RuleProduction
from ..sim.actions import parse_action, same_motor_action
from ..sim.catalog import normalize_type
from ..sim.families import TASK_FAMILIES, task_family
from ..userfile import parse_json, read_text
from .prompts import HISTORY_SHOWN
from .selection import build_options

FAMILY_NAMES = {f.name: f.pattern for f in TASK_FAMILIES}
"""Short name -> task family (sim.families)."""


def short_family(task: str) -> str:
    """The short name of the task family `task` is of (explore, find, place, slice,
    clear), or "other"."""
    f = task_family(task)
    return f.name if f is not None else "other"


# --------------------------------------------------------------- the reference
def same_option(a: str, b: str) -> bool:
    """Motor actions compare parsed (`put X on Y` is `put X in Y`); other options compare
    as the stack compares tasks (case, spaces and underscores aside)."""
    if a.startswith(MOTOR_PREFIX) and b.startswith(MOTOR_PREFIX):
        return same_motor_action(a, b)
    return normalize_type(a) == normalize_type(b)


def reference_actions(agent: Agent, sit: Situation, options: list[str],
                      blocked: set[str]) -> tuple[list[str], list[str]]:
    """(what the engine would fire: each applicable rule's first binding, every action
    some binding of an applicable rule gives). `options` are the agent's options (its
    legal motor actions), as Agent.applicable reads them from the environment."""
    motor = [o for o in options if o.startswith(MOTOR_PREFIX) and o not in blocked]
    sit.possible = frozenset(parse_action(o) for o in motor)
    fired = [(p, a) for p, a in agent.memory.applicable(sit)
             if a not in blocked and not agent._refused_subtask(a) and sit.can_take(a)]
    nearest = list(dict.fromkeys(a for _, a in fired))
    every = list(nearest)
    for p, _ in fired:
        if not isinstance(p, RuleProduction):
            continue
        first = p.bindings
        for n, b in enumerate(p._solve(sit, 0, p._start, [0])):
            p.bindings = b
            a = p.apply()
            if (a not in every and a not in blocked and not agent._refused_subtask(a)
                    and sit.can_take(a)):
                every.append(a)
            if n + 1 >= MAX_BINDINGS:
                break
        p.bindings = first
    return nearest, every


def label(request: DecisionRequest) -> dict[str, Any]:
    """The legal options of a request and the reference policy's labels among them."""
    agent = request.agent
    legal = build_options(request, {}).legal
    nearest, every = reference_actions(agent, request.situation, request.options,
                                       set(request.blacklisted))
    return {"legal": legal,
            "acceptable": [o for o in legal if any(same_option(o, a) for a in every)],
            "reference": [o for o in legal if any(same_option(o, a) for a in nearest)],
            "unmatched": [a for a in every if not any(same_option(o, a) for o in legal)]}


def kind_of(acceptable: list[str]) -> str:
    """done or quit where that is right, else other."""
    if DONE in acceptable:
        return "done"
    if QUIT in acceptable:
        return "quit"
    return "other"


# ------------------------------------------------------------- items <-> requests
def capture(request: DecisionRequest) -> dict[str, Any]:
    """A request as JSON (everything the prompts and the reference read)."""
    agent, sit = request.agent, request.situation
    return {"task": sit.task, "stack": [f.task for f in agent.stack.frames],
            "previous": [list(p) for p in sit.previous_tasks],
            # the prompts show the last 8 actions (prompts.HISTORY_SHOWN)
            "history": [[r.action, r.purpose, r.success, r.error]
                        for r in agent.history[-HISTORY_SHOWN:]],
            "history_before": max(0, len(agent.history) - HISTORY_SHOWN),
            "knowledge": knowledge_to_dict(sit.env), "options": list(request.options),
            "blacklisted": list(request.blacklisted)}


def item_request(item: dict[str, Any], memory: ProceduralMemory | None = None
                 ) -> DecisionRequest:
    """A DecisionRequest rebuilt from an item, on an agent holding `memory` (the
    hand-written rules by default) with the item's stack and history."""
    agent = Agent(memory if memory is not None else handwritten())
    agent.env_knowledge = knowledge_from_dict(item["knowledge"])
    for task in item["stack"]:
        agent.stack.push(task, agent.state())
    agent.stack.previous = [(t, bool(ok)) for t, ok in item["previous"]]
    agent.history = [StepRecord(i, "", None, a, ok, error=err, purpose=p)
                     for i, (a, p, ok, err) in enumerate(item["history"],
                                                         item.get("history_before", 0) + 1)]
    sit = Situation(item["task"], agent.env_knowledge, WorldKnowledge(),
                    list(agent.stack.previous))
    return DecisionRequest(sit, list(item["options"]), list(item["blacklisted"]),
                           "cycle" if item["blacklisted"] else "no_rule", agent)


def handwritten() -> ProceduralMemory:
    return ProceduralMemory.load(ruleset_path("handwritten"))


def load_items(path: str | Path, quick: bool = False) -> list[dict[str, Any]]:
    """A decision set's items (JSON lines), read through the size-limited reader."""
    text = read_text(path, "decision set")
    items = [parse_json(line, str(path)) for line in text.splitlines() if line.strip()]
    return [i for i in items if i.get("quick")] if quick else items


__all__ = ["DONE", "FAMILY_NAMES", "QUIT", "SUBTASK_PREFIX", "capture",
           "item_request", "kind_of", "label", "load_items", "reference_actions",
           "same_option", "short_family"]
