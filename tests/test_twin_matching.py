"""The twin check, "no other thing of its type" (`NOT (is_a(<o2>, <t>) AND NOT same(<o2>,
<o>))`), read from a count of the known things per type, and `located_in(<o>, <l>)`
binding both as a binder whose later conditions are filters (issue 16, item 6): the
matcher gives the bindings, in the same order, the action and the reason that trying the
conditions one by one as written gives, on random states where they hold and where not."""

import json
import random
from itertools import islice
from pathlib import Path

import pytest

from cogagent.knowledge.environment import EnvironmentKnowledge
from cogagent.knowledge.world import WorldKnowledge
from cogagent.productions.base import Situation
from cogagent.productions.memory import ProceduralMemory, ruleset_path
from cogagent.productions.predicates import PREDICATES
from cogagent.productions.rule_lang import _SMALL, MAX_BINDINGS, _id_index, compile_rules
from cogagent.sim.kitchen import KitchenSim
from cogagent.sim.scene_file import parse_scene, shipped_scenes

VARIANTS = (Path(__file__).parent / "data" / "twin_variants.rule").read_text("utf-8")
"""Rules that take the new paths: the twin group with its type from the thing, from its
place, from the task; the other thing fixed; a variable bound between (not a filter);
the group before the type is bound (not a filter); the group tested per binding
(t_walked: is_a binding two variables is no binder); places two up."""


def _naive(s: Situation, conds, b):
    """The bindings under which the conditions hold, tried one by one as written: each
    free variable over the known things of its kind, nearest first, every predicate
    tested (is_a of a type that is a known id names that thing alone, as matching does)."""
    if not conds:
        yield b
        return
    c, rest = conds[0], conds[1:]
    if c.group:
        if next(_naive(s, c.group, b), None) is None:
            yield from _naive(s, rest, b)
    elif c.negated:
        if next(_ground(s, c, b), None) is None:
            yield from _naive(s, rest, b)
    else:
        for b2 in _ground(s, c, b):
            yield from _naive(s, rest, b2)


def _ground(s: Situation, c, b):
    p = PREDICATES[c.predicate]
    values = [b.get(a.value) if a.kind == "var" else a.value for a in c.args]
    if None not in values:
        if p.test(s, tuple(values)):
            yield b
        return
    i = values.index(None)
    known = s.env.receptacles.keys() | s.env.objects.keys()
    if c.predicate == "is_a" and i == 0 and values[1] is not None and values[1] in known:
        cands = [values[1]]
    elif p.kinds[i] == "T":
        t = s.env.type_of(values[0]) if values[0] is not None else None
        cands = [t] if t else []
    else:
        cands = {"R": s.receptacles_by_distance, "O": s.objects_by_distance}.get(
            p.kinds[i], s.things_by_distance)
    for x in cands:
        yield from _ground(s, c, {**b, c.args[i].value: x})


def _naive_precondition(p, s: Situation):
    """(holds, bindings, reason) as the engine's precondition defines them, naively."""
    ids = _id_index(s)
    start = {k: ids.get(v.lower(), v) for k, v in p.match_task(s.task).items()}
    conds = p.rule.conditions
    impossible = ""
    for n, b in enumerate(_naive(s, conds, dict(start))):
        p.bindings = b
        if s.can_take(action := p.apply()):
            return True, b, ""
        impossible = impossible or action
        if n + 1 >= MAX_BINDINGS:
            break
    if impossible:
        return False, None, f"it holds, but its action cannot be taken now: {impossible}"
    k = max(k for k in range(len(conds) + 1)
            if next(_naive(s, conds[:k], dict(start)), None) is not None)
    return False, None, f"condition {k + 1} does not hold: {conds[k].text()}"


def _crowded(apples: int):
    """The testing kitchen with more apples on its countertops than a binder tests one by
    one (its filters are then read as sets)."""
    data = json.loads(shipped_scenes()["test_kitchen"].read_text())
    counters = [r["id"] for r in data["receptacles"] if r["type"] == "CounterTop"]
    data["objects"] += [{"id": f"Apple_{0x10000000 + i:08x}", "type": "Apple",
                         "in": counters[i % len(counters)]} for i in range(apples)]
    return parse_scene(data)


def _states(scene, seed: int, twins: int, steps: int = 48):
    """Random walks (nesting on, `twins` extra things of a type the kitchen has): the
    knowledge and the legal actions every fourth step."""
    rng = random.Random(seed)
    env = KitchenSim()
    if scene == "crowded":
        obs = env.reset(_crowded(24))
    else:
        obs = env.reset(scene, seed, options={"nesting": True, "twins": twins})
    k = EnvironmentKnowledge()
    k.update(obs)
    for step in range(steps):
        legal = env.legal_actions()
        if step % 4 == 0:
            yield k, legal, rng
        others = [a for a in legal if not a.startswith("move to ")]
        k.update(env.step(rng.choice(others if others and rng.random() < 0.6
                                     else legal)).observation)


@pytest.mark.parametrize("scene, seed, twins", [
    ("test_kitchen", 1, 0), ("test_kitchen", 2, 1), ("train_kitchen", 3, 2),
    ("home_kitchen", 1, 1), ("crowded", 1, 0)])
def test_twin_matching_equals_trying_the_conditions_as_written(scene, seed, twins):
    memory = ProceduralMemory.load(ruleset_path("handwritten"))
    rules = [p for p in memory.productions.values() if p.family == "clear the countertops"]
    rules += compile_rules(VARIANTS)
    held, most = {}, 0
    for k, legal, rng in _states(scene, seed, twins):
        most = max(most, len(k.objects))
        types = sorted({o.type for o in k.objects.values()}) or ["Apple"]
        thing = rng.choice(sorted(k.objects)).lower() if k.objects else "apple"
        for task in ("clear the countertops", f"find a/an {rng.choice(types)}",
                     "find a/an Mug", f"find a/an {thing}"):
            for with_legal in (False, True):
                s = Situation(task, k, WorldKnowledge(), legal=legal if with_legal else None)
                for p in rules:
                    if p.match_task(task) is None:
                        continue
                    ok, reason = p.precondition(s)
                    got = (ok, dict(p.bindings) if ok else None, reason)
                    assert got == _naive_precondition(p, s), (p.name, task)
                    every = islice(p._solve(s, 0, dict(p._start), [0]), 300)
                    assert list(every) == list(islice(_naive(s, p.rule.conditions,
                                                             dict(p._start)), 300))
                    held.setdefault(p.name, set()).add(ok)
    assert held  # some rule's precondition was compared
    if scene == "crowded":  # the twin rules both held and did not, on sets of apples
        assert most > _SMALL
        for name in ("clear_put_away", "clear_put_away_twin", "t_plain", "t_reversed",
                     "t_walked", "t_bound_between"):
            assert held[name] == {True, False}, name
