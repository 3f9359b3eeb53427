"""What a recorded decision says about an induced rule's things, for learn.induce.

A decision is read in its situation (the goal rules' achieved subtasks refused there for
`specific` induction), its task's slots and its option's shape; a rule's things are bound
to the ids they stand for in it, and the candidate conditions about them (learn.facts) are
kept where they hold there. Each is asked many times while a rule is fitted, so the
situations, the conditions that hold and the compiled probes are cached.
"""

from __future__ import annotations

from ..knowledge.world import WorldKnowledge
from ..productions.base import DONE, SUBTASK_PREFIX, Situation
from ..productions.memory import ProceduralMemory
from ..productions.rule_lang import RuleError, RuleProduction, compile_rules
from ..sim.families import family_regex, task_family, task_match
from ..sim.types import GRIPPER
from .curriculum import named_by_id
from .facts import Feature, candidate_features
from .history import DecisionRecord
from .induced import InducedRule
from .shapes import Shape, action_shape, is_thing, nearest_of_type, object_of_type


class DecisionFacts:
    """The decisions of a bootstrap as its induced rules see them: a decision's
    situation, slots and option shape, a rule's things bound in it, and the candidate
    conditions that hold there with them bound (cached: fitting asks again and again)."""

    def __init__(self, memory: ProceduralMemory, families: list[str], *,
                 own_first: bool = False, specific: bool = False):
        self.memory = memory
        self.own_first = own_first
        """Prefer conditions about a decision's own things (induce.OWN_PAIRS), the family's
        tools ranked as its slots' types: for the look-ahead, whose choices follow what
        the robot knows of the option's own things (learn.lookahead.signature)."""
        self.specific = specific
        """A step rule keeps every `kept` fact common to its decisions (the most specific
        rule, as Soar's chunks are): for a decider nothing checks as rules fire (the
        model), so a rule fires only where the task had got as far as its decisions."""
        self.families = families
        self.vocab: dict[str, set[str]] = {}
        """Family -> the types its decisions' options named or took a thing of: the
        types its candidate conditions may name (learn.facts)."""
        self.world = WorldKnowledge()
        self._sits: dict[str, Situation] = {}
        self._feats: dict[tuple, dict[str, Feature] | None] = {}
        self._probes: dict[tuple[str, str], RuleProduction | None] = {}

    def _sit(self, d: DecisionRecord) -> Situation:
        """The decision's situation; with `specific`, one where a rule attends to no
        subtask the goal rules say is achieved there, as the engine fires it (not for the
        other deciders: the shipped look-ahead set was induced without, and its
        recording must replay to it)."""
        s = self._sits.get(d.key)
        if s is None:
            s = self._sits[d.key] = d.situation(self.world)
            if not self.specific:
                return s
            memory, sit = self.memory, s
            s.refused = lambda a: a.startswith(SUBTASK_PREFIX) and memory.achieved(
                a[len(SUBTASK_PREFIX):].strip(), sit)
        return s

    def _slots(self, d: DecisionRecord) -> dict[str, str]:
        return task_match(d.task, family_regex(d.family)) or {}

    def _term_slots(self, d: DecisionRecord) -> dict[str, str]:
        """The slots an option's argument may be written as: a slot the curriculum fills
        with an id (explore's receptacle), or one holding a type word. A subtask may name
        one thing of a typed slot by its id (put away this cup); a rule still says
        `is_a(<o>, <object>)`, which holds of that very thing, rather than `<object>`."""
        sit = self._sit(d)
        return {s: v for s, v in self._slots(d).items()
                if named_by_id(d.family, s) or not is_thing(sit, v)}

    def _shape(self, d: DecisionRecord) -> Shape:
        return action_shape(d.action, self._sit(d), set(self.families)
                            | set(self.memory.families()))

    def _anchors(self, rule: InducedRule, d: DecisionRecord) -> dict[str, str] | None:
        """Variable -> id for the rule's things in decision d (None: it has none)."""
        sit = self._sit(d)
        ids = {k.lower(): k for k in [*sit.env.receptacles, *sit.env.objects]}
        out = {}
        for slot, value in self._slots(d).items():
            if named_by_id(d.family, slot) and value.lower() in ids:
                out[slot] = ids[value.lower()]
        shape = self._shape(d)
        if shape.key != rule.key:
            return None
        for t, v in zip(rule.terms, shape.values, strict=True):
            if t.kind == "var":
                thing = v if is_thing(sit, v) else object_of_type(sit, v)
                if thing is None:
                    return None
                out[t.value] = thing
            elif t.kind == "tvar":
                near = nearest_of_type(sit, v)
                if near is None:
                    return None
                out[t.value] = near
        return out

    def _features(self, rule: InducedRule, d: DecisionRecord) -> dict[str, Feature] | None:
        """The candidate conditions that hold in decision d with the rule's things bound
        as chosen there (None: the rule's action cannot be bound in d)."""
        vocab = tuple(sorted(self.vocab.get(rule.family, ())))
        ck = (d.key, rule.key, tuple(rule.terms), vocab)
        if ck in self._feats:
            return self._feats[ck]
        anchors = self._anchors(rule, d)
        out: dict[str, Feature] | None = None
        if anchors is not None:
            sit = self._sit(d)
            slots = self._slots(d)
            words = {s: v for s, v in slots.items() if s not in anchors}
            theta = {**slots, **anchors}
            env = sit.env
            if env.gripper and env.gripper in env.objects:
                theta["held"] = env.gripper
            if env.location:
                theta["here"] = env.location
            for v, ident in anchors.items():
                o = env.objects.get(ident)
                if o is not None and o.location and o.location != GRIPPER:
                    theta[f"{v}_in"] = o.location
            out = {}
            tf = task_family(rule.family) if self.own_first else None
            for f in candidate_features(anchors, sit, words, vocab, tf.tools if tf else (),
                                        contents=self.own_first):
                if self._holds(rule.family, f, sit, theta):
                    out[f.key] = f
        self._feats[ck] = out
        return out

    def _holds(self, family: str, f: Feature, sit: Situation, theta: dict[str, str]) -> bool:
        """Whether feature f holds in sit with the decision's things bound (theta); a
        feature that does not compile (a type the rule language cannot write) never."""
        pk = (family, f.key)
        if pk not in self._probes:
            try:
                self._probes[pk] = self._compile(family, list(f.conds), DONE, "probe")
            except RuleError:
                self._probes[pk] = None
        probe = self._probes[pk]
        return probe is not None and probe.holds_with(sit, theta)

    def _compile(self, family: str, conds: list[str], action: str, name: str
                 ) -> RuleProduction:
        text = (f'RULE {name}\nFAMILY "{family}"\n'
                + "".join(("IF " if i == 0 else "AND ") + c + "\n"
                          for i, c in enumerate(conds))
                + f"THEN {action}\n")
        return compile_rules(text, source="induce")[0]


__all__ = ["DecisionFacts"]
