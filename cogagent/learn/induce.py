"""The `induce` rule writer: rules built from decisions in code, not written by a model.

Soar chunks its own problem solving into rules; here whoever decides (a model, a rules
teacher, the look-ahead) is the problem solver, and a rule is built from its decisions:
* the chosen option becomes the action: the task's slots and the option's things become
  <variables> (never an id); decisions of one shape (`move to _`, `done`) are
  anti-unified, a type word that differs becoming `<v:type>` (learn.shapes);
* the candidate conditions are the facts about those things that hold in the decision's
  state (learn.facts; read in each decision by learn.decision_facts); over several
  decisions only the facts common to all remain (least general generalisation);
* the rule takes the fewest of them with which it agrees with every decision of its
  family (fires in its own with their option, elsewhere not or with the option chosen
  there), added one at a time by how many wrong decisions each settles, then pruned; a
  decision no rule can join starts its own (a disjunction is several rules); ending rules
  take no condition about the robot's place or what it came across (facts.robot_centred);
  for the model's decisions (`specific`) also what the robot knew of the task's things;
* each new decision is checked against the family's other rules: one that would now fire
  with another action is specialised, or removed.
Provenance says `induce`.
"""

from __future__ import annotations

import re
from itertools import combinations
from pathlib import Path
from typing import Any

from ..atomic import write_json
from ..knowledge.world import WorldKnowledge
from ..productions.base import DONE, QUIT, SUBTASK_PREFIX, Situation
from ..productions.memory import ProceduralMemory
from ..productions.rule_lang import Rule, RuleError, RuleProduction, RuleSizeError
from ..sim.families import slot_of, task_family, task_variables
from ..userfile import UserFileError, read_json
from .decision_facts import DecisionFacts
from .edits import MemoryEdits
from .facts import (
    Feature,
    canon_type,
    english,
    kept,
    robot_centred,
    thing_kind,
)
from .history import DecisionRecord
from .induced import Event, InducedRule
from .rulegen import same_up_to_type
from .shapes import (
    Term,
    action_shape,
    anti_unify,
    initial_terms,
    is_thing,
    refines,
    render_action,
    same_action,
)

NOT_REACHED = "its decisions were made in episodes that did not reach their goal"
DETOURS = "its decisions were detours of episodes that reached their goal"

MAX_CONDITIONS = 8
"""Conditions a rule may gain beyond the binders of its action's things."""
OWN_RANK = 2
OWN_PAIRS = 2
"""With Inducer.own_first, every choice of up to this many conditions of rank OWN_RANK or
lower about the decision's own things is tried before conditions are added one at a
time: what its own things are like generalises; a fact about other things that happens
to separate the decisions so far (`NOT is_a(<q>, Bread)`) does not."""


def _rename(conds: tuple[str, ...], n: int) -> tuple[str, ...]:
    """Give a feature's own (existential) variables names no other feature uses."""
    return tuple(re.sub(r"<(q|u)>", lambda m: f"<{m.group(1)}{n}>", c) for c in conds)



class Inducer(DecisionFacts):
    """Builds and keeps the induced rules of a bootstrap, from its decision history (read
    as learn.decision_facts.DecisionFacts reads it)."""

    def __init__(self, memory: ProceduralMemory, families: list[str],
                 state_path: str | Path | None = None, *, own_first: bool = False,
                 specific: bool = False, typed: bool = False, typed_places: bool = False,
                 edits: MemoryEdits | None = None):
        super().__init__(memory, families, own_first=own_first, specific=specific)
        self.typed = typed
        """With `specific`: a rule's thing of a slot's kind is, or is not, of the type the
        task's slot names, as in every decision it was built from (_typed_binders)."""
        self.typed_places = typed_places
        """With `typed`: a rule's receptacle also holds, or does not hold, a thing of the
        type an object slot names, as far as the robot knows (_typed_binders)."""
        self.edits = edits if edits is not None else MemoryEdits(memory)
        """Where every change to the rules goes (learn.edits)."""
        self.state_path = Path(state_path) if state_path is not None else None
        self.oversized: list[str] = []
        """The size problems of the rules the last fit composed and the rule language
        refused (RuleSizeError), so that a fit that fails says why."""
        self.rules: dict[str, InducedRule] = {}
        if self.state_path is not None and self.state_path.exists():
            data = read_json(self.state_path, "induced rules file")
            try:
                self.rules = {d["name"]: InducedRule.from_dict(d) for d in data["rules"]
                              if d["name"] in memory.productions}
                self.vocab = {f: set(v) for f, v in data.get("vocab", {}).items()}
            except (KeyError, TypeError, ValueError, AttributeError) as e:
                raise UserFileError(f"{self.state_path}: not an induced rules file "
                                    f"cogagent wrote ({e})") from None

    def save(self) -> None:
        if self.state_path is not None:
            write_json(self.state_path, {
                "rules": [r.to_dict() for r in self.rules.values()],
                "vocab": {f: sorted(v) for f, v in self.vocab.items()}})

    # ---------------------------------------------------------------- fitting
    def _lgg(self, rule: InducedRule, history: dict[str, DecisionRecord]
             ) -> list[Feature] | None:
        common: dict[str, Feature] | None = None
        for k in rule.support:
            fs = self._features(rule, history[k])
            if fs is None:
                return None
            common = dict(fs) if common is None else {
                key: f for key, f in common.items() if key in fs}
        assert common is not None
        return sorted(common.values(), key=lambda f: f.rank)

    def _binders(self, rule: InducedRule, history: dict[str, DecisionRecord]
                 ) -> list[str] | None:
        out = []
        for t in rule.terms:
            if t.kind not in ("var", "tvar"):
                continue
            kinds = set()
            for k in rule.support:
                d = history[k]
                a = self._anchors(rule, d)
                if a is None:
                    return None
                kinds.add(thing_kind(self._sit(d), a[t.value]))
            if len(kinds) != 1:
                return None
            out.append(("receptacle" if kinds == {"R"} else "object") + f"(<{t.value}>)")
        if not self.specific:
            return out
        typed = self._typed_binders(rule, history) if self.typed else []
        return None if typed is None else out + typed + self._slot_properties(rule)

    def _typed_binders(self, rule: InducedRule, history: dict[str, DecisionRecord]
                       ) -> list[str] | None:
        """Whether each of the rule's things of a slot's kind is of the type the task's
        slot names (`is_a(<a2>, <receptacle>)`, or NOT), where its decisions agree; None
        where they differ, so a decision on a thing of another type starts a rule of its
        own. Why: the model put a tomato on a countertop for `... in/on a/an cabinet` in
        an episode that failed, that decision generalised the rule it joined (put where
        the robot stands) to any receptacle in reach, and after it was forgotten the rule
        put things into the sink in every clearing episode. With `typed_places`, a
        receptacle also holds a thing of an object slot's type or does not (`move to
        <a1>` where the egg lies, or elsewhere): the model's move to the egg joined its
        moves between cabinets, and the rule wandered between cabinets."""
        seen: dict[tuple[str, ...], bool] = {}
        kinds = {slot: "R" if slot_of(rule.family, slot).kind == "receptacle" else "O"
                 for slot in re.findall(r"<([a-z_][a-z0-9_]*)>", rule.family)}
        for k in rule.support:
            d = history[k]
            anchors, fs = self._anchors(rule, d), self._features(rule, d)
            if anchors is None or fs is None:
                return None
            sit = self._sit(d)
            slots = self._slots(d)
            for t in rule.terms:
                if t.kind != "var":
                    continue
                thing = thing_kind(sit, anchors[t.value])
                for slot in slots:
                    if slot in anchors:
                        continue
                    if kinds.get(slot) == thing:
                        conds: tuple[str, ...] = (f"is_a(<{t.value}>, <{slot}>)",)
                        holds = conds[0] in fs
                    elif self.typed_places and thing == "R":  # where such a thing lies
                        inside = f"<in_{t.value}>"
                        conds = (f"is_a({inside}, <{slot}>)",
                                 f"located_in({inside}, <{t.value}>)")
                        holds = self._holds(rule.family, Feature(conds, 2), sit,
                                            {**slots, **anchors})
                    else:
                        continue
                    if seen.setdefault(conds, holds) != holds:
                        return None
        return [c for conds, holds in seen.items()
                for c in (conds if holds else [f"NOT {conds[0]}" if len(conds) == 1
                                               else f"NOT ({' AND '.join(conds)})"])]

    @staticmethod
    def _slot_properties(rule: InducedRule) -> list[str]:
        """For a rule attending to a subtask, the property each thing it fills an object
        slot with must have (`Slot.want`: `pickupable(<a1>)` for pick and place): one
        model decision to put away the bread must not make a rule that attends to
        putting away the stove knob. Only for the model decider (`specific`): the
        look-ahead's set was induced without."""
        action = render_action(rule.key, rule.terms)
        if not action.startswith(SUBTASK_PREFIX):
            return []
        task = action[len(SUBTASK_PREFIX):]
        sub = task_family(task)
        if sub is None:
            return []
        things = {f"<{t.value}>" for t in rule.terms if t.kind == "var"}
        return [f"{slot_of(sub.pattern, slot).want}({value})"
                for slot, value in task_variables(task, sub.pattern).items()
                if value in things and slot_of(sub.pattern, slot).kind == "object"]

    def compose(self, rule: InducedRule, feats: list[Feature], binders: list[str]
                ) -> RuleProduction | None:
        conds: list[str] = list(binders)
        for n, f in enumerate(feats, 1):
            for c in _rename(f.conds, n):
                if c not in conds:
                    conds.append(c)
        conds.sort(key=lambda c: c.startswith("NOT "))
        action = render_action(rule.key, rule.terms)
        text = english(conds, action).replace('"', "'")
        try:
            p = self._compile(rule.family, conds, action, rule.name)
        except RuleSizeError as e:
            self.oversized.append(e.problem)
            return None
        except RuleError:
            return None
        return RuleProduction(Rule(p.rule.name, p.rule.family, text, p.rule.conditions,
                                   p.rule.action), "induce")

    def consistent(self, p: RuleProduction, d: DecisionRecord, own: bool) -> bool:
        """Whether rule p agrees with decision d: in its own decisions it fires with the
        option chosen (or the same on another thing of that type that it would also
        take; for the model's, `specific`, on any receptacle it would also take:
        other_places); elsewhere it does not fire, or fires with the option chosen there.
        Options are compared as the environment takes them (`same_action`)."""
        sit = self._sit(d)
        ok, _ = p.precondition(sit)
        if not ok:
            return not own
        got = p.apply()
        if not own and any(same_action(got, b) for b in d.blacklisted):
            return True
        if any(same_action(got, a) for a in [d.action, *d.acceptable]):
            return True
        return any(refines(got, a, sit) or ((same_up_to_type(got, a, sit)
                                             or self.specific and other_places(got, a, sit))
                                            and p.can_give(sit, a))
                   for a in [d.action, *d.acceptable])

    def _wrong(self, p: RuleProduction, rule: InducedRule,
               decisions: list[DecisionRecord]) -> list[DecisionRecord]:
        own = set(rule.support)
        return [d for d in decisions if not (d.failed and d.key not in own)
                and not self.consistent(p, d, d.key in own)]

    def fit(self, rule: InducedRule, start: list[str], history: dict[str, DecisionRecord],
            decisions: list[DecisionRecord]) -> tuple[list[str], RuleProduction] | None:
        """The fewest candidate conditions (beyond `start`) with which the rule agrees
        with every decision; None when no choice of them does (`oversized` says which
        choices the rule language refused as too large)."""
        self.oversized = []
        cands = self._lgg(rule, history)
        binders = self._binders(rule, history)
        if cands is None or binders is None:
            return None
        if rule.key in (DONE, QUIT):
            # Whether a task is over depends on its things, not on where the robot
            # stands, what it holds or sees of other things (`IF at(<here>) AND
            # openable(<here>) THEN done` agreed with every decision of a training run
            # and ended clearing early).
            cands = [f for f in cands if not robot_centred(f)]
        by_key = {f.key: f for f in cands}
        chosen = [by_key[k] for k in start if k in by_key]
        keep: list[Feature] = []
        if self.specific and rule.key not in (DONE, QUIT):
            keep = implied_away([f for f in cands if kept(f, rule.family)], binders)
            chosen = [*keep, *(f for f in chosen if f not in keep)]
        if self.own_first:  # every choice of a few conditions about its own things first
            own = [f"<{t.value}>" for t in rule.terms if t.kind in ("var", "tvar")]
            own_things = [f for f in cands if f not in chosen and f.rank <= OWN_RANK
                          and any(v in f.key for v in own)]
            for size in range(OWN_PAIRS + 1):
                for extra in combinations(own_things, size):
                    q = self.compose(rule, [*chosen, *extra], binders)
                    if q is not None and (chosen or binders or extra) \
                            and not self._wrong(q, rule, decisions):
                        return self._prune(rule, [*chosen, *extra], binders, decisions, q,
                                           keep)
        return self._greedy(rule, cands, chosen, binders, history, decisions, keep)

    def _greedy(self, rule: InducedRule, cands: list[Feature], chosen: list[Feature],
                binders: list[str], history: dict[str, DecisionRecord],
                decisions: list[DecisionRecord], keep: list[Feature] = ()
                ) -> tuple[list[str], RuleProduction] | None:
        """Conditions from `cands` added one at a time (fit), each the one that settles
        most of the decisions the rule still gets wrong; None when they cannot make it
        agree with every decision."""
        chosen = list(chosen)
        for _ in range(MAX_CONDITIONS + 1):
            p = self.compose(rule, chosen, binders)
            if p is None:
                return None
            wrong = self._wrong(p, rule, decisions)
            if not wrong and (chosen or binders):
                return self._prune(rule, chosen, binders, decisions, p, keep)
            pool = wrong or [history[k] for k in rule.support]
            best, best_score = None, -1
            for f in cands:
                if f in chosen:
                    continue
                q = self.compose(rule, [*chosen, f], binders)
                if q is None:
                    continue
                own = set(rule.support)
                score = sum(self.consistent(q, d, d.key in own) for d in pool)
                if score > best_score:
                    best, best_score = f, score
            if best is None or (wrong and best_score == 0) \
                    or len(chosen) - len(keep) >= MAX_CONDITIONS:
                return None
            chosen.append(best)
        return None

    def _prune(self, rule: InducedRule, chosen: list[Feature], binders: list[str],
               decisions: list[DecisionRecord], p: RuleProduction, keep: list[Feature] = ()
               ) -> tuple[list[str], RuleProduction]:
        """Drop every condition the rule still agrees with all decisions without (the
        earliest chosen first: those were picked when little was known), but `keep`."""
        for f in list(chosen):
            if f in keep:
                continue
            if len(chosen) == 1 and not binders:
                break
            rest = [g for g in chosen if g is not f]
            q = self.compose(rule, rest, binders)
            if q is not None and not self._wrong(q, rule, decisions):
                chosen, p = rest, q
        return [f.key for f in chosen], p

    # --------------------------------------------------------------- learning
    def learn(self, d: DecisionRecord, history: list[DecisionRecord],
              provenance: dict[str, Any] | None = None) -> list[Event]:
        """Take decision d (already in `history`) into the family's rules."""
        fam = d.family
        sit = self._sit(d)
        shape = self._shape(d)
        slots = self._slots(d)
        term_slots = self._term_slots(d)
        voc = self.vocab.setdefault(fam, set())
        for v in shape.values:
            if not is_thing(sit, v) and v not in slots.values():
                voc.add(canon_type(v, sit))
            elif is_thing(sit, v):
                voc.add(sit.env.type_of(v) or "")
        voc.discard("")
        decisions = [r for r in history if r.family == fam]
        by_key = {r.key: r for r in decisions}
        events: list[Event] = []
        placed = None
        for r in [r for r in self.rules.values() if r.family == fam and r.key == shape.key]:
            terms = anti_unify(r.terms, shape, sit, term_slots)
            if terms is None:
                continue
            cand = InducedRule(r.name, fam, r.key, terms, [*r.support, d.key], [])
            got = self.fit(cand, r.features, by_key, decisions)
            if got is not None:
                cand.features = got[0]
                self._put(cand, got[1], provenance)
                events.append(Event("generalised", r.name, fam,
                                    f"{len(cand.support)} decisions", got[1].source_text()))
                placed = r.name
                break
        if placed is None:
            base = re.sub(r"[^a-z0-9]+", "_", (fam.split()[0] + "_" + render_action(
                shape.key, initial_terms(shape, sit, term_slots)).split(": ", 1)[-1]).lower())
            name = self.memory.unique_name(base.strip("_")[:40])
            rule = InducedRule(name, fam, shape.key, initial_terms(shape, sit, term_slots),
                               [d.key])
            got = self.fit(rule, [], by_key, decisions)
            if got is None:
                events.append(Event("rejected", name, fam,
                                    f"no conjunction of the facts of {d.action!r} agrees "
                                    "with the family's decisions" + self._oversized()))
            else:
                rule.features = got[0]
                self._put(rule, got[1], provenance)
                events.append(Event("learned", name, fam, "", got[1].source_text()))
                placed = name
        for r in [r for r in self.rules.values() if r.family == fam and r.name != placed]:
            p = self.memory.productions.get(r.name)
            if not isinstance(p, RuleProduction) or self.consistent(p, d, d.key in r.support):
                continue
            got = self.fit(r, r.features, by_key, decisions)
            if got is not None:
                r.features = got[0]
                self._put(r, got[1], None)
                events.append(Event("specialised", r.name, fam,
                                    f"counter-example: chose {d.action!r}",
                                    got[1].source_text()))
            else:
                self.edits.remove(r.name)
                del self.rules[r.name]
                events.append(Event("removed", r.name, fam,
                                    f"counter-example: chose {d.action!r} in {d.task!r}"
                                    + self._oversized()))
        self.save()
        return events

    def forget(self, keys: set[str], why: str = NOT_REACHED,
               history: list[DecisionRecord] | None = None) -> list[Event]:
        """Take decisions out of every rule's support (`why`: their episode did not reach
        its goal, or they were its detours); a rule no decision supports any more is
        removed. Given the `history` (the forgotten decisions marked failed in it), a rule
        left with fewer is fitted again to the decisions left, so that what only the
        forgotten ones taught goes with them: Qwen's wrong step in one failed clearing
        episode (exploring a cabinet for a lettuce it had seen on a countertop) had
        generalised the find rule to explore where the thing's place is known, and it
        did so in every later episode. Without `history` its conditions stay."""
        events = []
        for r in list(self.rules.values()):
            if not keys & set(r.support):
                continue
            r.support = [k for k in r.support if k not in keys]
            if r.support:
                p = self.memory.productions.get(r.name)
                if p is not None:
                    p.provenance["decisions"] = len(r.support)
                if history is not None:
                    events += self._refit(r, history, why)
                continue
            self.edits.remove(r.name)
            del self.rules[r.name]
            events.append(Event("removed", r.name, r.family, why))
        self.save()
        return events

    def _refit(self, r: InducedRule, history: list[DecisionRecord], why: str) -> list[Event]:
        """Rule r fitted again to its support and its family's decisions (forget)."""
        decisions = [d for d in history if d.family == r.family]
        old = self.memory.productions.get(r.name)
        got = self.fit(r, r.features, {d.key: d for d in decisions}, decisions)
        if got is None:
            return [Event("unfitted", r.name, r.family,
                          f"kept as it was: fitted again to the {len(r.support)} decisions "
                          f"left ({why}), no conjunction agrees" + self._oversized())]
        if not isinstance(old, RuleProduction) or got[1].source_text() == old.source_text():
            return []
        r.features = got[0]
        self._put(r, got[1], None)
        return [Event("specialised", r.name, r.family,
                      f"fitted again to the {len(r.support)} decisions left ({why})",
                      got[1].source_text())]

    def _oversized(self) -> str:
        """What the last fit's failure owes to the rule language's size limit, if anything."""
        if not self.oversized:
            return ""
        return (f"; {len(self.oversized)} of the conjunctions tried were too large for a "
                f"rule (the last: {self.oversized[-1]})")

    def _put(self, rule: InducedRule, p: RuleProduction, provenance: dict | None) -> None:
        old = self.memory.productions.get(rule.name)
        prov = dict(old.provenance) if old is not None else {"source": "induce",
                                                             **(provenance or {})}
        prov["decisions"] = len(rule.support)
        self.edits.replace(p, prov)
        self.rules[rule.name] = rule


def implied_away(keep: list[Feature], binders: list[str]) -> list[Feature]:
    """`keep` less what a binder already says: with `is_a(<a1>, <object>)` and
    `holding(<a1>)`, some thing of the type is held (`is_a(<q>, <object>) AND
    holding(<q>)`). The same rule, in fewer conditions (a rule has at most 32)."""
    own = {f.key for f in keep}
    out = []
    for f in keep:
        first, *props = f.conds
        m = re.fullmatch(r"is_a\(<q>, (<[a-z_]+>)\)", first)
        if m and any(b.startswith("is_a(<") and b.endswith(f", {m.group(1)})")
                     and all(p.replace("<q>", b[5:b.index(">") + 1]) in own for p in props)
                     for b in binders):
            continue
        out.append(f)
    return out


def other_places(a: str, b: str, sit: Situation) -> bool:
    """Whether two options differ only in which receptacles they name: for the model's
    decisions (Inducer.specific), which place it searched first is no evidence against a
    rule that would also search it (the engine chooses among a rule's bindings); which
    object it took is (the knife, not the egg)."""
    x, y = a.split(), b.split()
    return len(x) == len(y) and all(u == v or (u in sit.env.receptacles
                                               and v in sit.env.receptacles)
                                    for u, v in zip(x, y, strict=True))


def check_history(p: RuleProduction, history: list[DecisionRecord], own: DecisionRecord,
                  world: WorldKnowledge | None = None) -> DecisionRecord | None:
    """For a rule written by any writer from decision `own`: the first recorded decision
    of its family where it would fire with another option than the one chosen there (a
    choice that did not fail), or None when it agrees with them all."""
    ind = Inducer(ProceduralMemory(), [])
    ind.world = world or WorldKnowledge()
    for d in history:
        if d.family != own.family or d.key == own.key or d.failed:
            continue
        if not ind.consistent(p, d, False):
            return d
    return None


__all__ = ["Event", "Inducer", "InducedRule", "Term", "action_shape", "anti_unify",
           "check_history", "english"]
