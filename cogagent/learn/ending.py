"""Ending rules: each family's goal condition, given once by the model in the rule
language, and the quit rules that follow from it.

`done` and `quit` are the decisions a small model gets most wrong, and a `done` rule
induced from its choices inherits their errors. So the model is asked the goal instead,
from the family's description, which says what the task is and never when it is
achieved (the paper: the LLM infers the goal condition from the task description):
`state`, it writes `IF <condition>` / `AND <condition>` lines over the task's <slots> in
a grammar that admits nothing else; `rank` (for models that can score), goal_candidates
lists what the predicate vocabulary can state about the task's things, by a rule that
names no family, and the model answers "is the task achieved when <that>?" for each
(log P(yes) - log P(no), no generation), tried best first; `compare` (the default)
ranks so, then asks a close call once more as one question among its candidates ("which
of these says the task is achieved? A. ... B. ...", once in each order of them). The
condition becomes `IF <goal> THEN special action: 'done'`; it must be false where an
episode starts, and with `--reward env` (the training kitchen's goal checker as the
reward) it must also agree with the checker at every episode's end, or it is asked
again with the counter-example, at most MAX_ASKS times.

For each type <slot> the goal needs a thing of (`is_a(<o>, <slot>)`), the target cannot
be anywhere unexplored once every receptacle is explored and none has been seen:
`IF NOT is_a(<x>, <slot>) AND NOT (receptacle(<r>) AND NOT explored(<r>)) THEN
special action: 'quit'`. While a family has its ending rules the model is not offered
`done` or `quit` for its tasks, and the listed prompts leave out the subtasks its goal
rule says are achieved (GoalLearner.achieved).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from ..backends import Grammar, Message
from ..knowledge.environment import EnvironmentKnowledge
from ..knowledge.world import WorldKnowledge
from ..productions.base import DONE, QUIT, Situation
from ..productions.grammar import conditions_grammar
from ..productions.memory import ProceduralMemory
from ..productions.predicates import PREDICATES
from ..productions.rule_lang import RuleError, RuleProduction, compile_rules
from ..sim.catalog import OBJECT_TYPES, RECEPTACLE_TYPES, normalize_type
from ..sim.families import family_of, family_regex, slot_of, task_match
from .caller import ModelCaller
from .curriculum import SLOT_RE
from .edits import MemoryEdits
from .facts import english, predicate_words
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


GOAL_WAYS = ("state", "rank", "compare")
CLOSE = 0.3
"""`compare`: ranked candidates whose yes/no margin is within this of the best one's are a
close call, asked again as one question among them (explore's `explored` and
`fully_explored` were 0.04 apart and swapped between two machines; slicing's
`in_gripper_or_view`, `near` and `sliced` lay within 0.25)."""
MOST_COMPARED = 4
"""At most this many candidates in the question (each order of them is one call)."""
LETTERS = "ABCD"
ONE_THING = ("E", "O", "R")
"""Predicate argument kinds a thing fills (an entity, an object, a receptacle)."""


WHAT_IT_IS = frozenset({"object", "receptacle", "openable", "pickupable", "sliceable",
                        "toggleable"})
"""Predicates of what a thing is, which no action changes: never what a task achieves
(Qwen 1.5B ranked `sliceable` first for slicing, and asked about lettuce `object` first;
benchmarks/RESULTS.md)."""


def _unary(kinds: tuple[str, ...]) -> list[str]:
    return sorted(n for n, p in PREDICATES.items()
                  if len(p.kinds) == 1 and p.kinds[0] in kinds and n not in WHAT_IT_IS)


def _named_types(family: str) -> list[str]:
    """The catalog types a family without slots names (`countertops` -> CounterTop)."""
    known = {normalize_type(t): t for t in [*RECEPTACLE_TYPES, *OBJECT_TYPES]}
    out = []
    for w in re.findall(r"[a-z]+", family.lower()):
        t = known.get(normalize_type(w)) or known.get(normalize_type(w.removesuffix("s")))
        if t and t not in out:
            out.append(t)
    return out


def goal_candidates(family: str) -> list[str]:
    """Every goal condition of the shapes the vocabulary offers for `family`, as
    `IF`/`AND` text: one predicate of each slot's thing (its state, not WHAT_IT_IS); for
    two slots, how their things relate (with and without an empty gripper); for a family
    with no slot, that no thing of a named type is left unexplored or holds a thing that
    can be picked up."""
    slots = re.findall(r"<([a-z_][a-z0-9_]*)>", family)
    things: dict[str, tuple[str, str]] = {}
    """slot -> (the thing's variable, its binder condition or "")"""
    for i, slot in enumerate(slots):
        if slot_of(family, slot).by_id:
            things[slot] = (f"<{slot}>", "")
        else:
            v = slot[0] if slot[0] not in {t[0][1:-1] for t in things.values()} else \
                f"{slot[0]}{i}"
            things[slot] = (f"<{v}>", f"is_a(<{v}>, <{slot}>)")
    out: list[list[str]] = []
    if len(slots) == 1:
        (slot,) = slots
        var, binder = things[slot]
        kinds = ("R", "E") if slot_of(family, slot).kind == "receptacle" else ("O", "E")
        out += [[c for c in (binder, f"{pred}({var})") if c] for pred in _unary(kinds)]
    elif len(slots) == 2:
        (o, ob), (r, rb) = things[slots[0]], things[slots[1]]
        for rel in (f"located_in({o}, {r})",):
            core = [c for c in (ob, rb, rel) if c]
            out += [core, [*core, "gripper_empty()"]]
    for t in _named_types(family) if not slots else []:
        unexplored = f"NOT (is_a(<c>, {t}) AND NOT explored(<c>))"
        holds_thing = f"NOT (is_a(<c>, {t}) AND located_in(<o>, <c>) AND pickupable(<o>))"
        out += [[unexplored], [holds_thing], [unexplored, holds_thing]]
    return ["IF " + "\nAND ".join(cs) for cs in out]


def _phrase(cond: str, names: dict[str, str]) -> str:
    """A condition in the predicates' own words, things named as `names` says."""
    neg = cond.startswith("NOT ")
    body = cond[4:] if neg else cond
    if body.startswith("("):
        items = body[1:-1].split(" AND ")
        kinds = [re.fullmatch(r"is_a\((<[a-z0-9_]+>), ([A-Za-z]+)\)", c) for c in items]
        typed = {m.group(1): m.group(2) for m in kinds if m}
        rest = [c for c, m in zip(items, kinds, strict=True) if not m]
        if neg and len(typed) == 1 and all(c.startswith("NOT ") for c in rest):
            ((v, t),) = typed.items()  # NOT (T(x) AND NOT P(x)): every T is P
            return f"for every {t}, " + " and ".join(
                _phrase(c[4:], {**names, v: f"the {t}"}) for c in rest)
        named = {**names, **{v: f"a {t}" for v, t in typed.items()}}
        named.update({v: "something" for c in rest for v in re.findall(r"<[a-z0-9_]+>", c)
                      if v not in named})
        return ("there is no case where " if neg else "") + " and ".join(
            _phrase(c, named) for c in rest)
    words = predicate_words(body, names)
    return cond if words is None else ("not: " if neg else "") + words


def goal_question(family: str, meaning: str, task: str, condition: str) -> list[Message]:
    """'Is <task> achieved when <condition>?', the task's own words filled in."""
    return [Message("system", system_prompt()),
            Message("user", render("goal_question", task=task, meaning=meaning or family,
                                   condition=_said(family, task, condition)))]


def _said(family: str, task: str, condition: str) -> str:
    """A goal condition in words, the task's things named as the task names them."""
    values = task_match(task, family_regex(family)) or {}
    names: dict[str, str] = {}
    for line in condition.splitlines():
        m = re.fullmatch(r"(?:IF |AND )is_a\((<[a-z0-9_]+>), <([a-z_][a-z0-9_]*)>\)", line)
        if m:
            names[m.group(1)] = f"the {values.get(m.group(2), m.group(2))}"
    for slot, value in values.items():
        names.setdefault(f"<{slot}>", value)
    conds = [ln.split(" ", 1)[1] for ln in condition.splitlines()]
    return " and ".join(_phrase(c, names) for c in conds if not re.fullmatch(
        r"is_a\(<[a-z0-9_]+>, <[a-z_][a-z0-9_]*>\)", c))


def goal_choice(family: str, meaning: str, task: str, conditions: list[str]
                ) -> list[Message]:
    """'Which of these says <task> is achieved? A. ... B. ...', in the order given."""
    choices = "\n".join(f"{LETTERS[i]}. {_said(family, task, c)}"
                        for i, c in enumerate(conditions))
    return [Message("system", system_prompt()),
            Message("user", render("goal_choice", task=task, meaning=meaning or family,
                                   choices=choices))]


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


NO_TYPE = "nothing"
"""What the family's slots name in the task that tells a goal which holds whatever the
task names (GoalLearner._refuted_at_start): no thing is of this type."""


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
    ranked: list[list] = field(default_factory=list)
    """The `rank` and `compare` ways' candidates, [condition, log P(yes) - log P(no)], in
    the order they are tried (`compare` reorders a close call)."""

    def to_dict(self) -> dict:
        return {"condition": self.condition, "rules": self.rules, "asks": self.asks,
                "tried": self.tried, "ranked": self.ranked}

    @classmethod
    def from_dict(cls, d: dict) -> FamilyGoal:
        return cls(str(d.get("condition", "")), [str(x) for x in d.get("rules", [])],
                   int(d.get("asks", 0)), [dict(t) for t in d.get("tried", [])],
                   [[str(c), float(m)] for c, m in d.get("ranked", [])])


class GoalLearner:
    """Asks, checks and keeps each family's ending rules (in `memory`, saved with it).
    `way`: GOAL_WAYS; `rank` and `compare` need a backend that can score, and fall back
    to `state` where it cannot."""

    def __init__(self, call: ModelCaller, memory: ProceduralMemory, world: WorldKnowledge,
                 descriptions: dict[str, str], goals: dict[str, FamilyGoal],
                 way: str = "state", edits: MemoryEdits | None = None):
        if way not in GOAL_WAYS:
            raise ValueError(f"unknown way of asking for goals {way!r}; choose one of "
                             f"{', '.join(GOAL_WAYS)}")
        self.call = call
        self.memory = memory
        self.edits = edits if edits is not None else MemoryEdits(memory)
        self.world = world
        self.descriptions = descriptions
        self.goals = goals
        self.way = way if way == "state" or call.backend.can_score else "state"

    def ending_families(self) -> set[str]:
        return {f for f, g in self.goals.items() if g.condition}

    def goal(self, family: str) -> RuleProduction | None:
        """The family's done rule while it has an accepted goal (learn.lookahead
        searches for it)."""
        return self._goal(family)

    def achieved(self, task: str, situation: Situation) -> bool:
        """Whether `task`'s goal, as its family's accepted goal rule states it, holds in
        `situation` (False for a task of a family with none): the decision prompts leave
        such subtasks out (learn.views.achieved_already), as the engine's rules do
        (ProceduralMemory.achieved, which this is)."""
        return self.memory.achieved(task, situation)

    def _goal(self, family: str) -> RuleProduction | None:
        g = self.goals.get(family)
        if g is None or not g.rules or g.rules[0] not in self.memory.productions:
            return None
        p = self.memory.productions[g.rules[0]]
        return p if isinstance(p, RuleProduction) else None

    def _refuted_at_start(self, rule: RuleProduction, family: str, task: str,
                          start: EnvironmentKnowledge) -> str:
        """Why a goal true at the start of `task` is refuted, or "" where it is not. The
        `state` way asks the model again at once. A task can be posed achieved already
        (TextWorld shows the whole room: `find a/an cookbook` with the cookbook in view,
        and Qwen's right goal was refused for it), so with the ranking ways the goal is
        refuted only where it also holds for the family's task on a type nothing has
        (NO_TYPE): a goal that holds whatever the task names is no goal."""
        other = SLOT_RE.sub(NO_TYPE, family)
        if self.way != "state" and other != family \
                and not holds(rule, other, start, self.world):
            return ""
        return f"true at the start of {task!r}, before anything was done"

    def _reject(self, family: str, why: str) -> None:
        g = self.goals[family]
        for name in g.rules:
            self.edits.remove(name)
        self._refuse(family, g.condition, why)
        g.condition, g.rules = "", []

    def _refuse(self, family: str, condition: str, why: str) -> None:
        self.goals[family].tried.append({"condition": condition, "why": why})
        self.call.log.event("goal_rejected", family=family, condition=condition, why=why)

    def before_episode(self, family: str, task: str, start: EnvironmentKnowledge) -> bool:
        """Find the family a goal: asked of the model (`state`, at most MAX_ASKS times)
        or the next ranked candidate (`rank`, `compare`). One true at this episode's start
        is refused (_refuted_at_start: with the ranking ways only where it holds whatever
        the task names). Returns whether the goal found holds at the start: the task was
        posed achieved already, and an attempt the goal rule ends at once teaches
        nothing."""
        self._ask_goal(family, task, start)
        rule = self._goal(family)
        return rule is not None and holds(rule, task, start, self.world)

    def _ask_goal(self, family: str, task: str, start: EnvironmentKnowledge) -> None:
        g = self.goals.setdefault(family, FamilyGoal())
        rule = self._goal(family)
        if rule is not None and holds(rule, task, start, self.world):
            why = self._refuted_at_start(rule, family, task, start)
            if why:
                self._reject(family, why)
        if self.way in ("rank", "compare"):
            if not g.ranked:
                self._rank(family, task)
                if self.way == "compare":
                    self._compare(family, task)
            tried = {t["condition"] for t in g.tried}
            for cond, _margin in g.ranked:
                if g.condition:
                    break
                if cond not in tried:
                    self._accept(family, task, start, cond, self.call.backend.config.id)
            return
        while not g.condition and g.asks < MAX_ASKS:
            g.asks += 1
            self._ask(family, task, start)

    def _rank(self, family: str, task: str) -> None:
        """Every candidate's log P(yes) - log P(no) as the answer to 'is `task` achieved
        when <candidate>?' (one scoring call each, no generation)."""
        from .decide import Scorer, yes_no

        g = self.goals[family]
        scorer = Scorer(self.call, "sum")
        meaning = self.descriptions.get(family, "")
        scored = [[c, round(yes_no(scorer, "goal", family,
                                   goal_question(family, meaning, task, c)), 3)]
                  for c in goal_candidates(family)]
        g.asks += len(scored)
        g.ranked = sorted(scored, key=lambda cm: -cm[1])
        self.call.log.event("goal_ranked", family=family, ranked=g.ranked)

    def _compare(self, family: str, task: str) -> None:
        """A close call (CLOSE) asked again as one question among its candidates, once in
        each order of them (a small model favours a letter); the group is reordered by
        the answer's log-probability per candidate, summed over the orders."""
        from .decide import Scorer

        g = self.goals[family]
        if not g.ranked:
            return
        best = g.ranked[0][1]
        group = [c for c, m in g.ranked if m >= best - CLOSE][:MOST_COMPARED]
        if len(group) < 2:
            return
        scorer = Scorer(self.call, "sum")
        meaning = self.descriptions.get(family, "")
        letters = list(LETTERS[:len(group)])
        total = dict.fromkeys(group, 0.0)
        for shift in range(len(group)):
            order = group[shift:] + group[:shift]
            lps = scorer._score("goal", family, goal_choice(family, meaning, task, order), "",
                                letters)
            sums = [sum(lp) for lp in lps]
            top = max(sums)
            norm = top + math.log(sum(math.exp(x - top) for x in sums))
            for cond, lp in zip(order, sums, strict=True):
                total[cond] += lp - norm  # log P(this letter | one of the letters)
        g.asks += len(group)
        ranked = sorted(group, key=lambda c: -total[c])
        rest = [cm for cm in g.ranked if cm[0] not in total]
        g.ranked = [[c, m] for c in ranked for cc, m in g.ranked if cc == c] + rest
        self.call.log.event("goal_compared", family=family,
                            compared=[[c, round(total[c], 3)] for c in ranked])

    def _ask(self, family: str, task: str, start: EnvironmentKnowledge) -> None:
        g = self.goals[family]
        meaning = self.descriptions.get(family, "")
        c = self.call("goal", family, goal_messages(family, meaning, g.tried),
                      goal_constraint(family), GOAL_TOKENS)
        if c is None:
            self.call.log.event("goal_failed", family=family)
            return
        self._accept(family, task, start, c.text.strip(), c.model)

    def _accept(self, family: str, task: str, start: EnvironmentKnowledge, text: str,
                model: str) -> None:
        """Make `text` the family's goal unless it does not compile or holds at `start`."""
        g = self.goals[family]
        name = self.memory.unique_name(f"{family_of(family)}_goal")
        try:
            rule = goal_rule(text, family, name)
        except RuleError as e:
            self._refuse(family, text, e.problem)
            return
        if holds(rule, task, start, self.world):
            why = self._refuted_at_start(rule, family, task, start)
            if why:
                self._refuse(family, text, why)
                return
        quits = quit_rules(rule, family, self.memory)
        self.edits.add(rule, {"source": "goal", "model": model, "condition": text})
        for r in quits:
            self.edits.add(r, {"source": "goal", "model": model, "from": rule.name})
        rules = [rule, *quits]
        g.condition, g.rules = text, [r.name for r in rules]
        self.call.log.event("goal_learned", family=family, condition=text, rules=g.rules)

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
