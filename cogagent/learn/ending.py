"""Ending rules: each family's goal condition, stated once by the model in the rule
language, and the quit rule that follows from it.

`done` and `quit` are the decisions a small model gets most wrong (benchmarks/RESULTS.md,
decision quality), and a `done` rule induced from its choices inherits their errors.
Stating a goal is a translation instead: the family's description says in English when a
task is achieved, and the model writes it as `IF <condition>` / `AND <condition>` lines
over the task's <slots>, in a grammar that admits nothing else (a few dozen tokens, once
per family). The condition becomes the rule `IF <goal> THEN special action: 'done'`,
kept while the evidence agrees with it:
* it must be false where an episode of the family starts (a goal met before anything is
  done tells the agent nothing);
* it must not end an episode that the training kitchen's goal checker then scores as not
  reached, and it must hold where an episode ended with the goal reached.
The training kitchen's goal checker is the learner's reward signal for this one purpose
(the agent never sees it; evaluation kitchens are never used to learn). A rejected
condition is asked again with the counter-example, at most MAX_ASKS times per family.

For each type <slot> the goal needs a thing of (`is_a(<o>, <slot>)`), the target cannot
be anywhere unexplored once every receptacle is explored and none has been seen:
`IF NOT is_a(<x>, <slot>) AND NOT (receptacle(<r>) AND NOT explored(<r>)) THEN
special action: 'quit'` (checked the same way). While a family has its ending rules the
model is not offered `done` or `quit` for its tasks (sources.LearningSource).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from ..backends import Grammar, Message
from ..knowledge.environment import EnvironmentKnowledge
from ..knowledge.world import WorldKnowledge
from ..productions.base import DONE, QUIT, Situation
from ..productions.grammar import conditions_grammar
from ..productions.memory import ProceduralMemory
from ..productions.rule_lang import RuleError, RuleProduction, compile_rules
from ..sim.families import family_of, slot_of
from .caller import ModelCaller
from .facts import english
from .prompts import predicate_reference, render, system_prompt

MAX_ASKS = 3
"""Goal conditions asked per family before its tasks end as the model decides."""
GOAL_TOKENS = 96
"""A goal condition's reply bound: four conditions of ~20 tokens each and their lines."""
ID_RE = re.compile(r"\b[A-Z][A-Za-z0-9]*_[0-9a-f]{8}\b")


def _slots_line(family: str) -> str:
    lines = []
    for slot in re.findall(r"<([a-z_][a-z0-9_]*)>", family):
        if slot_of(family, slot).by_id:
            lines.append(f"<{slot}> is the very thing the task names (Cabinet_1941c8ae): "
                         f"write <{slot}> itself where the thing goes.")
        else:
            lines.append(f"<{slot}> is a type (apple): a thing of it is written <x> with "
                         f"is_a(<x>, <{slot}>).")
    return "\n".join(lines) or "The task names no thing."


def goal_messages(family: str, meaning: str, tried: list[dict[str, str]]) -> list[Message]:
    wrong = "".join(f"Not this, which was wrong ({t['why']}):\n{t['condition']}\n"
                    for t in tried)
    return [Message("system", system_prompt()),
            Message("user", render("goal", family=family, meaning=meaning or family,
                                   slots=_slots_line(family),
                                   predicates=predicate_reference(), tried=wrong.rstrip()))]


def goal_rule(conditions: str, family: str, name: str) -> RuleProduction:
    """The done rule of a goal condition (a RuleError if it does not compile, names an id
    or leaves out one of the task's <slots>)."""
    lines = [ln.strip() for ln in conditions.strip().splitlines() if ln.strip()]
    if not lines or not lines[0].startswith("IF "):
        raise RuleError(name, 1, "a goal condition is IF <condition>, then AND lines")
    if ID_RE.search(conditions):
        raise RuleError(name, 1, "a goal condition names things by <variables> and types, "
                        "never by an id")
    missing = [v for v in re.findall(r"<[a-z_][a-z0-9_]*>", family) if v not in conditions]
    if missing:
        raise RuleError(name, 1, f"a goal of {family!r} says when that task is achieved, "
                        f"so it names {', '.join(missing)}")
    head, body = f'RULE {name}\nFAMILY "{family}"\n', "\n".join(lines) + f"\nTHEN {DONE}\n"
    compile_rules(head + body, "goal condition")  # a RuleError before its English is read
    conds = [ln[3:] if ln.startswith("IF ") else ln[4:] for ln in lines]
    desc = english(conds, DONE).replace('"', "'")
    (rule,) = compile_rules(f'{head}DESCRIPTION "{desc}"\n{body}', "goal condition")
    return rule


def quit_rules(goal: RuleProduction, family: str, names: ProceduralMemory
               ) -> list[RuleProduction]:
    """One quit rule per type slot the goal needs a thing of."""
    out = []
    for c in goal.rule.conditions:
        if c.predicate != "is_a" or c.negated or c.group:
            continue
        slot = c.args[1].value if c.args[1].kind == "var" else ""
        if f"<{slot}>" not in family or slot_of(family, slot).by_id:
            continue
        conds = [f"NOT is_a(<x>, <{slot}>)", "NOT (receptacle(<r>) AND NOT explored(<r>))"]
        name = names.unique_name(f"{family_of(family)}_quit_no_{slot}")
        text = (f'RULE {name}\nFAMILY "{family}"\nDESCRIPTION "{english(conds, QUIT)}"\n'
                f"IF {conds[0]}\nAND {conds[1]}\nTHEN {QUIT}\n")
        (rule,) = compile_rules(text, "goal condition")
        if all(r.rule.conditions != rule.rule.conditions for r in out):
            out.append(rule)
    return out


def goal_constraint(family: str) -> Grammar:
    """The conditions grammar; a reply that does not compile for `family` (a variable
    used before it is bound, an id) is retried by the backend with the error."""
    def check(text: str) -> str | None:
        try:
            goal_rule(text, family, "goal")
        except RuleError as e:
            return e.problem
        return None
    return Grammar("goal", conditions_grammar(form="lark"), conditions_grammar(form="gbnf"),
                   check)


def holds(rule: RuleProduction, task: str, env: EnvironmentKnowledge,
          world: WorldKnowledge) -> bool:
    """Whether the rule's conditions hold for `task` in the knowledge `env` (its own
    copy of the situation: the rule's bindings are the engine's business)."""
    return rule.precondition(Situation(task, env, world))[0]


@dataclass
class FamilyGoal:
    """A family's ending rules as the checkpoint keeps them."""

    condition: str = ""
    """The accepted goal condition ("" while none is)."""
    rules: list[str] = field(default_factory=list)
    """The names of the done rule and its quit rules in procedural memory."""
    asks: int = 0
    tried: list[dict[str, str]] = field(default_factory=list)
    """Rejected conditions and why (shown to the model when it is asked again)."""

    def to_dict(self) -> dict:
        return {"condition": self.condition, "rules": self.rules, "asks": self.asks,
                "tried": self.tried}

    @classmethod
    def from_dict(cls, d: dict) -> FamilyGoal:
        return cls(str(d.get("condition", "")), [str(x) for x in d.get("rules", [])],
                   int(d.get("asks", 0)), [dict(t) for t in d.get("tried", [])])


class GoalLearner:
    """Asks, checks and keeps each family's ending rules (in `memory`, saved with it)."""

    def __init__(self, call: ModelCaller, memory: ProceduralMemory, world: WorldKnowledge,
                 descriptions: dict[str, str], goals: dict[str, FamilyGoal]):
        self.call = call
        self.memory = memory
        self.world = world
        self.descriptions = descriptions
        self.goals = goals

    def ending_families(self) -> set[str]:
        return {f for f, g in self.goals.items() if g.condition}

    def _goal(self, family: str) -> RuleProduction | None:
        g = self.goals.get(family)
        if g is None or not g.rules or g.rules[0] not in self.memory.productions:
            return None
        p = self.memory.productions[g.rules[0]]
        return p if isinstance(p, RuleProduction) else None

    def _reject(self, family: str, why: str) -> None:
        g = self.goals[family]
        for name in g.rules:
            if name in self.memory.productions:
                self.memory.remove(name)
        self.call.log.event("goal_rejected", family=family, condition=g.condition, why=why)
        g.tried.append({"condition": g.condition, "why": why})
        g.condition, g.rules = "", []

    def before_episode(self, family: str, task: str, start: EnvironmentKnowledge) -> None:
        """Ask for the family's goal until one is false at this episode's start (or the
        asks run out)."""
        g = self.goals.setdefault(family, FamilyGoal())
        rule = self._goal(family)
        if rule is not None and holds(rule, task, start, self.world):
            self._reject(family, f"true at the start of {task!r}, before anything was done")
        while not g.condition and g.asks < MAX_ASKS:
            g.asks += 1
            self._ask(family, task, start)

    def _ask(self, family: str, task: str, start: EnvironmentKnowledge) -> None:
        g = self.goals[family]
        meaning = self.descriptions.get(family, "")
        c = self.call("goal", family, goal_messages(family, meaning, g.tried),
                      goal_constraint(family), GOAL_TOKENS)
        if c is None:
            self.call.log.event("goal_failed", family=family)
            return
        text = c.text.strip()
        name = self.memory.unique_name(f"{family_of(family)}_goal")
        try:
            rule = goal_rule(text, family, name)
        except RuleError as e:
            g.tried.append({"condition": text, "why": e.problem})
            self.call.log.event("goal_rejected", family=family, condition=text, why=e.problem)
            return
        if holds(rule, task, start, self.world):
            g.tried.append({"condition": text, "why": f"true at the start of {task!r}, "
                            "before anything was done"})
            self.call.log.event("goal_rejected", family=family, condition=text,
                                why=g.tried[-1]["why"])
            return
        rule.provenance = {"source": "goal", "model": c.model, "condition": text}
        rules = [rule, *quit_rules(rule, family, self.memory)]
        for r in rules[1:]:
            r.provenance = {"source": "goal", "model": c.model, "from": rule.name}
        for r in rules:
            self.memory.add(r)
            self.memory.save_rule(r)
        g.condition, g.rules = text, [r.name for r in rules]
        self.call.log.event("goal_learned", family=family, condition=text,
                            rules=g.rules)

    def after_episode(self, family: str, task: str, ended_by: str, last_rule: str | None,
                      success: bool | None, end: EnvironmentKnowledge | None) -> None:
        """Judge the ending rules by how the episode ended (`success`: the training
        kitchen's goal checker; None where it has none)."""
        g = self.goals.get(family)
        if g is None or not g.condition or success is None:
            return
        if last_rule in g.rules and not success:
            self._reject(family, f"{last_rule} ended {task!r} with {ended_by} where the "
                         "goal was not reached")
            return
        rule = self._goal(family)
        if success and ended_by == "done" and rule is not None and end is not None \
                and not holds(rule, task, end, self.world):
            self._reject(family, f"false where {task!r} ended with its goal reached")


def load_goals(d: object) -> dict[str, FamilyGoal]:
    """The checkpoint's `goals` (a dict written by GoalLearner's owner)."""
    if not isinstance(d, dict):
        return {}
    return {str(k): FamilyGoal.from_dict(v) for k, v in d.items() if isinstance(v, dict)}
