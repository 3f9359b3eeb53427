"""The induce rule writer, the decision history and the history check, on decisions made
by hand (states written out as the agent would know them), with no model."""

from __future__ import annotations

import re
from dataclasses import replace

from cogagent.knowledge.environment import (
    EnvironmentKnowledge,
    ObjectKnowledge,
    ReceptacleKnowledge,
    knowledge_from_dict,
    knowledge_to_dict,
)
from cogagent.learn.history import DecisionHistory, DecisionRecord
from cogagent.learn.induce import Inducer, check_history
from cogagent.productions.base import DONE, MOTOR_PREFIX, QUIT, SUBTASK_PREFIX
from cogagent.productions.memory import ProceduralMemory
from cogagent.productions.rule_lang import compile_rules
from cogagent.sim.types import GRIPPER

EXPLORE = "explore a/an <receptacle>"
FIND = "find a/an <object>"
FAMILIES = [EXPLORE, FIND]
ID_RE = re.compile(r"[A-Za-z]+_[0-9a-f]{8}")


def knowledge(at=None, recs=(), objs=(), gripper=None) -> EnvironmentKnowledge:
    """recs: (id, type, x, openable, is_open, explored, contents);
    objs: (id, type, location, visible)."""
    k = EnvironmentKnowledge()
    for rid, rtype, x, openable, is_open, explored, contents in recs:
        k.receptacles[rid] = ReceptacleKnowledge(rid, rtype, (float(x), 0.0, 0.0), openable,
                                                 is_open, explored, set(contents))
    for oid, otype, loc, visible in objs:
        k.objects[oid] = ObjectKnowledge(oid, otype, loc, pickupable=True, visible=visible)
    k.location, k.gripper = at, gripper
    if at is not None:
        k.position = k.receptacles[at].position
    return k


def options(k: EnvironmentKnowledge, *extra: str) -> list[str]:
    out = [f"{MOTOR_PREFIX}move to {r}" for r in k.receptacles if r != k.location]
    if k.location and k.receptacles[k.location].openable and \
            not k.receptacles[k.location].is_open:
        out.append(f"{MOTOR_PREFIX}open {k.location}")
    return [*out, *extra, DONE, QUIT]


def decision(family, task, action, k, *extra) -> DecisionRecord:
    return DecisionRecord(family, task, action, options(k, *extra), [], k, decided_by="test")


CAB_A = ("Cabinet_aaaaaaaa", "Cabinet", 1, True, False, 0, ())
CAB_B = ("Cabinet_bbbbbbbb", "Cabinet", 2, True, False, 0, ())
FRIDGE = ("Fridge_cccccccc", "Fridge", 3, True, False, 0, ())


def learn_all(decisions: list[DecisionRecord]) -> tuple[Inducer, ProceduralMemory, list]:
    memory = ProceduralMemory()
    ind = Inducer(memory, FAMILIES)
    hist = DecisionHistory()
    events = []
    for d in decisions:
        hist.add(d)
        events += ind.learn(d, hist.records)
    return ind, memory, events


def two_moves() -> tuple[DecisionRecord, DecisionRecord]:
    """Two explore decisions of one shape: move to the receptacle the task names."""
    return (decision(EXPLORE, "explore a/an Cabinet_aaaaaaaa",
                     f"{MOTOR_PREFIX}move to Cabinet_aaaaaaaa",
                     knowledge(None, [CAB_A, FRIDGE])),
            decision(EXPLORE, "explore a/an Fridge_cccccccc",
                     f"{MOTOR_PREFIX}move to Fridge_cccccccc",
                     knowledge("Cabinet_aaaaaaaa", [CAB_A, FRIDGE])))


def test_two_decisions_of_one_shape_generalise_into_one_rule_that_names_no_id():
    d1, d2 = two_moves()
    ind, memory, events = learn_all([d1, d2])
    assert [e.kind for e in events] == ["learned", "generalised"]
    (rule,) = memory
    assert rule.rule.action == f"{MOTOR_PREFIX}move to <receptacle>"
    assert rule.provenance["source"] == "induce" and rule.provenance["decisions"] == 2
    assert not ID_RE.search(rule.source_text())
    # it serves a receptacle of a type it never saw chosen, in another state
    d3 = decision(EXPLORE, "explore a/an Cabinet_bbbbbbbb", "", knowledge(None, [CAB_B]))
    ok, _ = rule.precondition(ind._sit(d3))
    assert ok and rule.apply() == f"{MOTOR_PREFIX}move to Cabinet_bbbbbbbb"


def test_a_counter_example_specialises_a_rule():
    # find an apple: nothing seen, so the nearest unexplored receptacle is explored ...
    k1 = knowledge(None, [CAB_A, CAB_B])
    d1 = decision(FIND, "find a/an apple", f"{SUBTASK_PREFIX}explore a/an Cabinet_aaaaaaaa",
                  k1, f"{SUBTASK_PREFIX}{EXPLORE}")
    # ... and once an apple is in view the task is done, unexplored receptacles or not
    cab_a = ("Cabinet_aaaaaaaa", "Cabinet", 1, True, True, 2, ("Apple_dddddddd",))
    k2 = knowledge("Cabinet_aaaaaaaa", [cab_a, CAB_B],
                   [("Apple_dddddddd", "Apple", "Cabinet_aaaaaaaa", True)])
    d2 = decision(FIND, "find a/an apple", DONE, k2, f"{SUBTASK_PREFIX}{EXPLORE}")
    ind, memory, events = learn_all([d1, d2])
    explore = memory.productions["find_explore_a_an_a1"]
    assert {e.kind for e in events} >= {"learned"}
    for d in (d1, d2):  # every rule agrees with every decision
        for p in memory:
            assert ind.consistent(p, d, d.key in ind.rules[p.name].support), (p.name, d.action)
    ok, _ = explore.precondition(ind._sit(d2))
    assert not ok  # it no longer explores with an apple in view
    assert "NOT" in explore.source_text()


def test_a_rule_with_no_condition_never_survives_a_choice_against_it():
    k1 = knowledge(None, [CAB_A])
    d1 = decision(EXPLORE, "explore a/an Cabinet_aaaaaaaa", DONE, k1)
    d2 = decision(EXPLORE, "explore a/an Cabinet_aaaaaaaa",
                  f"{MOTOR_PREFIX}move to Cabinet_aaaaaaaa", knowledge(None, [CAB_A, CAB_B]))
    ind, memory, _events = learn_all([d1, d2])
    assert memory
    for p in memory:
        assert p.rule.conditions, p.source_text()
        for d in (d1, d2):
            assert ind.consistent(p, d, d.key in ind.rules[p.name].support)


def test_the_history_check_rejects_the_recorded_over_general_find_rule():
    """Qwen's find rule that passed its single-state replay check and then sent the
    robot back to explored cabinets (examples/rules/lookahead/README.md)."""
    (rule,) = compile_rules('RULE find_move\nFAMILY "find a/an <object>"\n'
                            "IF fully_explored(<receptacle>)\n"
                            "THEN motor action: move to <receptacle>\n")
    explored = ("Cabinet_aaaaaaaa", "Cabinet", 1, True, True, 2, ())
    own = decision(FIND, "find a/an apple", f"{MOTOR_PREFIX}move to Cabinet_aaaaaaaa",
                   knowledge(None, [explored, CAB_B]))
    later = decision(FIND, "find a/an apple", f"{SUBTASK_PREFIX}explore a/an Cabinet_bbbbbbbb",
                     knowledge("Cabinet_bbbbbbbb", [explored, CAB_B]),
                     f"{SUBTASK_PREFIX}{EXPLORE}")
    assert check_history(rule, [own], own) is None  # its own state alone: it passes
    assert check_history(rule, [own, later], own) is later
    failed = replace(later, failed=True)
    assert check_history(rule, [own, failed], own) is None  # a failed choice is no evidence


def test_a_put_in_rule_agrees_with_a_put_on_of_the_same_things():
    """`put X in Y` and `put X on Y` are one motor action: a `put ... in` rule firing where
    `put ... on` was chosen is no counter-example (the look-ahead's pick and place rule
    kept `sliceable(<a1>)` when it was one)."""
    place = "pick and place a/an <object> in/on a/an <receptacle>"
    (rule,) = compile_rules(f'RULE put_in\nFAMILY "{place}"\n'
                            "IF holding(<a1>)\nAND is_a(<a2>, <receptacle>)\n"
                            "THEN motor action: put <a1> in <a2>\n")
    top = ("CounterTop_aaaaaaaa", "CounterTop", 1, False, None, 2, ())
    k = knowledge("CounterTop_aaaaaaaa", [top, CAB_B],
                  [("Plate_dddddddd", "Plate", None, True)], gripper="Plate_dddddddd")
    k.objects["Plate_dddddddd"].location = GRIPPER
    on = f"{MOTOR_PREFIX}put Plate_dddddddd on CounterTop_aaaaaaaa"
    d = DecisionRecord(place, "pick and place a/an plate in/on a/an countertop", on,
                       options(k, on), [], k, decided_by="test")
    other = replace(d, action=f"{MOTOR_PREFIX}move to Cabinet_bbbbbbbb")
    assert check_history(rule, [d], other) is None
    assert check_history(rule, [other], d) is other


def test_the_history_persists_and_a_decision_is_recorded_once(tmp_path):
    k = knowledge("Cabinet_aaaaaaaa", [CAB_A], [("Apple_dddddddd", "Apple",
                                                 "Cabinet_aaaaaaaa", True)])
    assert knowledge_to_dict(knowledge_from_dict(knowledge_to_dict(k))) == knowledge_to_dict(k)
    old = knowledge_to_dict(k)  # a record made when the knowledge kept each object's distance
    old["objects"] = [{**o, "distance": 1.25} for o in old["objects"]]
    assert knowledge_to_dict(knowledge_from_dict(old)) == knowledge_to_dict(k)
    path = tmp_path / "decisions.jsonl"
    h = DecisionHistory(path)
    d = decision(FIND, "find a/an apple", DONE, k)
    assert h.add(d) and not h.add(decision(FIND, "find a/an apple", DONE, k))
    h.mark_failed(d)
    again = DecisionHistory(path)
    assert len(again) == 1 and again.records[0].failed and again.records[0].key == d.key
    # a line cut by a kill is dropped (the decision is made again on resume) ...
    with path.open("a") as f:
        f.write('{"family": "find a/an <ob')
    assert len(DecisionHistory(path)) == 1
    # ... but a broken line in the middle is an error naming the file and line
    path.write_text('{"x": 1}\n' + path.read_text())
    try:
        DecisionHistory(path)
    except ValueError as e:
        assert f"{path}:1" in str(e)
    else:
        raise AssertionError("a corrupt decisions file was accepted")


def test_decisions_of_an_episode_that_missed_its_goal_are_forgotten():
    d1, d2 = two_moves()
    ind, memory, _ = learn_all([d1, d2])
    (rule,) = memory
    assert ind.forget({d2.key}) == []  # d1 still supports it
    assert ind.rules[rule.name].support == [d1.key] and rule.provenance["decisions"] == 1
    (ev,) = ind.forget({d1.key})
    assert ev.kind == "removed" and ev.rule == rule.name and "did not reach" in ev.detail
    assert len(memory) == 0 and not ind.rules


def test_what_only_a_forgotten_decision_taught_is_forgotten_with_it():
    """Given the history, a rule that loses a decision is fitted again to those left:
    the condition the forgotten one had generalised away comes back (the model's rule is
    `specific`); without it the rule keeps its conditions."""
    d1, d2 = two_moves()

    def learned(ds):
        memory, hist = ProceduralMemory(), DecisionHistory()
        ind = Inducer(memory, FAMILIES, specific=True)
        for d in ds:
            hist.add(d)
            ind.learn(d, hist.records)
        return ind, memory, hist
    _, alone, _ = learned([d1])
    ind, memory, hist = learned([d1, d2])
    (rule,) = memory
    assert rule.source_text() != next(iter(alone)).source_text()  # d2 generalised it
    general = rule.source_text()
    hist.mark_failed(d2)
    (ev,) = ind.forget({d2.key}, history=hist.records)
    assert ev.kind == "specialised" and "1 decisions left" in ev.detail
    (rule,) = memory
    assert rule.source_text() == next(iter(alone)).source_text()
    ind, memory, hist = learned([d1, d2])
    hist.mark_failed(d2)
    assert ind.forget({d2.key}) == [] and next(iter(memory)).source_text() == general


def test_a_decision_made_again_in_a_state_on_record_marks_the_record():
    k = knowledge("Cabinet_aaaaaaaa", [CAB_A])
    h = DecisionHistory()
    first = decision(EXPLORE, "explore a/an Cabinet_aaaaaaaa", DONE, k)
    again = decision(EXPLORE, "explore a/an Cabinet_aaaaaaaa", DONE, k)
    assert h.add(first) and not h.add(again)
    h.mark_failed(again)  # its later episode missed its goal
    assert first.failed and again.failed and h.records == [first]


def test_with_own_first_a_rule_may_say_its_receptacle_holds_a_thing_of_the_tasks_type():
    """Go back to where the apple lies: which receptacle the robot moves to is told by what
    it is known to hold (Inducer.own_first offers `is_a(<q>, <object>) AND
    located_in(<q>, <a1>)`), not by anything else about it."""
    def state(apple_in: str, fork_in: str) -> EnvironmentKnowledge:
        recs = [(rid, rtype, x, True, True, 2, [a for a, loc in (
                    ("Apple_dddddddd", apple_in), ("Fork_eeeeeeee", fork_in)) if loc == rid])
                for rid, rtype, x in (("Cabinet_aaaaaaaa", "Cabinet", 1),
                                      ("Drawer_bbbbbbbb", "Drawer", 2))]
        return knowledge("Fridge_cccccccc", [*recs, FRIDGE],
                         [("Apple_dddddddd", "Apple", apple_in, False),
                          ("Fork_eeeeeeee", "Fork", fork_in, False)])
    decisions = [decision(FIND, "find a/an apple", f"{MOTOR_PREFIX}move to {to}",
                          state(to, other))
                 for to, other in (("Drawer_bbbbbbbb", "Cabinet_aaaaaaaa"),
                                   ("Cabinet_aaaaaaaa", "Drawer_bbbbbbbb"))]
    memory = ProceduralMemory()
    ind = Inducer(memory, FAMILIES, own_first=True)
    hist = DecisionHistory()
    for d in decisions:
        hist.add(d)
        ind.learn(d, hist.records)
    (rule,) = memory
    text = rule.source_text()
    assert re.search(r"located_in\(<q\d*>, <a1>\)", text) and "is_a(<q" in text, text
    assert not ID_RE.search(text)
    for d in decisions:
        ok, _ = rule.precondition(ind._sit(d))
        assert ok and rule.apply() == d.action


def test_a_specific_rule_fires_only_where_the_task_had_got_as_far_as_its_decision():
    """Inducer.specific (the model decides, nothing checks a rule as it fires): a rule
    from one decision keeps what the robot knew of the task's things there, so it does
    not fire once the task has moved on (the target in view); a second decision of its
    shape in another state generalises it. The fewest-conditions rule fires anywhere."""
    find = "find a/an apple"
    unknown = knowledge(None, [CAB_A, CAB_B])
    first = decision(FIND, find, f"{MOTOR_PREFIX}move to Cabinet_aaaaaaaa", unknown)
    seen = knowledge(None, [CAB_A, CAB_B], [("Apple_dddddddd", "Apple", "Cabinet_aaaaaaaa",
                                             True)])
    probe = decision(FIND, find, f"{MOTOR_PREFIX}move to Cabinet_aaaaaaaa", seen)

    def rule_after(specific, *decisions):
        memory = ProceduralMemory()
        ind = Inducer(memory, FAMILIES, specific=specific)
        for i, d in enumerate(decisions):
            ind.learn(d, list(decisions[:i + 1]))
        (p,) = list(memory)
        return p

    general = rule_after(False, first)
    assert general.precondition(probe.situation())[0]  # fires with the apple in view
    specific = rule_after(True, first)
    text = specific.source_text()
    assert "NOT (is_a(" in text and "in_gripper_or_view(" in text and ID_RE.search(
        text.split("THEN")[0]) is None
    assert specific.precondition(first.situation())[0]
    assert not specific.precondition(probe.situation())[0]
    # the model moving there with the apple in view too: one rule, the difference dropped
    both = rule_after(True, first, probe)
    assert both.precondition(probe.situation())[0] and both.precondition(first.situation())[0]


def test_a_model_decided_subtask_rule_needs_its_slots_property_of_what_it_fills():
    """A rule attending to putting away a thing it binds (`pick and place a/an <a1> ...`)
    from the model's decision (`specific`) requires the slot's property of it
    (`Slot.want`, pickupable): from putting away the bread it must not attend to putting
    away the stove knob beside it, which cannot be picked up."""
    clear, place = "clear the countertops", "pick and place a/an <object> in/on a/an <receptacle>"
    counter = ("CounterTop_eeeeeeee", "CounterTop", 0, False, None, 1,
               ("Bread_dddddddd", "StoveKnob_ffffffff"))
    k = knowledge("CounterTop_eeeeeeee", [counter, CAB_A],
                  [("Bread_dddddddd", "Bread", "CounterTop_eeeeeeee", True),
                   ("StoveKnob_ffffffff", "StoveKnob", "CounterTop_eeeeeeee", True)])
    k.objects["StoveKnob_ffffffff"].pickupable = False
    act = f"{SUBTASK_PREFIX}pick and place a/an bread in/on a/an cabinet"
    d = DecisionRecord(clear, clear, act, options(k, act), [], k, decided_by="test")
    for specific, says in ((True, True), (False, False)):
        memory = ProceduralMemory()
        Inducer(memory, [clear, place, FIND], specific=specific).learn(d, [d])
        (p,) = list(memory)
        assert ("pickupable(<a1>)" in p.source_text()) == says
        knob_only = knowledge("CounterTop_eeeeeeee", [counter[:6] + (("StoveKnob_ffffffff",),),
                                                      CAB_A],
                              [("StoveKnob_ffffffff", "StoveKnob", "CounterTop_eeeeeeee", True)])
        knob_only.objects["StoveKnob_ffffffff"].pickupable = False
        knob = DecisionRecord(clear, clear, act, options(knob_only), [], knob_only,
                              decided_by="test")
        assert p.precondition(d.situation())[0]
        assert p.precondition(knob.situation())[0] != specific


def test_for_the_model_which_place_it_searched_first_is_no_counter_example():
    """The model explores the cabinet, then (the cabinet explored) the drawer, where the
    rule learned from the first would explore the fridge, the nearer one: for the model's
    decisions (`specific`) the rule that would also explore the drawer agrees (the engine
    chooses among a rule's bindings) and generalises; for a teacher's, which place comes
    first is its choice, and the rule must say why (a second rule or a condition naming
    the drawer's type)."""
    drawer = ("Drawer_dddddddd", "Drawer", 5, True, False, 0, ())
    k1 = knowledge(None, [CAB_A, FRIDGE, drawer])
    d1 = decision(FIND, "find a/an apple", f"{SUBTASK_PREFIX}explore a/an Cabinet_aaaaaaaa",
                  k1, f"{SUBTASK_PREFIX}{EXPLORE}")
    cab_a = ("Cabinet_aaaaaaaa", "Cabinet", 1, True, True, 2, ())
    k2 = knowledge("Cabinet_aaaaaaaa", [cab_a, FRIDGE, drawer])
    d2 = decision(FIND, "find a/an apple", f"{SUBTASK_PREFIX}explore a/an Drawer_dddddddd",
                  k2, f"{SUBTASK_PREFIX}{EXPLORE}")
    for specific in (True, False):
        memory, hist = ProceduralMemory(), DecisionHistory()
        ind = Inducer(memory, FAMILIES, specific=specific)
        kinds = []
        for d in (d1, d2):
            hist.add(d)
            kinds += [e.kind for e in ind.learn(d, hist.records)]
        if specific:
            assert kinds == ["learned", "generalised"]
            (p,) = memory
            assert "Drawer" not in p.source_text() and "Fridge" not in p.source_text()
        else:
            assert kinds != ["learned", "generalised"]
        for p in memory:  # every rule agrees with every decision, whoever decided
            for d in (d1, d2):
                assert ind.consistent(p, d, d.key in ind.rules[p.name].support)


def test_a_typed_rule_keeps_whether_its_thing_is_of_the_slots_type():
    """Inducer.typed: the model put a knife on the countertop for `... a/an countertop`,
    then a tomato on the countertop for `... a/an cabinet` in an episode that failed.
    Untyped, the second generalised the first's rule, and once it was forgotten the rule
    still put things on a countertop beside the open cabinet; typed, the second starts a
    rule of its own (`NOT is_a(<a2>, <receptacle>)`), which goes with it, and the first's
    puts only on a receptacle of the type the task names."""
    place = "pick and place a/an <object> in/on a/an <receptacle>"
    top = ("CounterTop_aaaaaaaa", "CounterTop", 1, False, None, 2, ())
    cab = ("Cabinet_bbbbbbbb", "Cabinet", 2, True, True, 2, ())

    def holding(oid, otype, at):
        k = knowledge(at, [top, cab], [(oid, otype, GRIPPER, True)], gripper=oid)
        return k

    def put(task, oid, otype, at):
        act = f"{MOTOR_PREFIX}put {oid} on CounterTop_aaaaaaaa"
        k = holding(oid, otype, at)
        return DecisionRecord(place, task, act, options(k, act), [], k, decided_by="test")
    knife = put("pick and place a/an knife in/on a/an countertop", "Knife_dddddddd", "Knife",
                "CounterTop_aaaaaaaa")
    tomato = put("pick and place a/an tomato in/on a/an cabinet", "Tomato_eeeeeeee",
                 "Tomato", "Cabinet_bbbbbbbb")
    for typed in (False, True):
        memory, hist = ProceduralMemory(), DecisionHistory()
        ind = Inducer(memory, [place], specific=True, typed=typed)
        kinds = []
        for d in (knife, tomato):
            hist.add(d)
            kinds += [e.kind for e in ind.learn(d, hist.records)]
        assert kinds == (["learned", "learned"] if typed else ["learned", "generalised"])
        hist.mark_failed(tomato)
        ind.forget({tomato.key})
        (p,) = memory
        assert ("is_a(<a2>, <receptacle>)" in p.source_text()) == typed
        assert p.precondition(knife.situation())[0]
        assert p.precondition(tomato.situation())[0] != typed


def test_with_typed_places_a_move_to_where_the_thing_lies_is_a_rule_of_its_own():
    """Inducer.typed_places: holding the knife, the model moved from one cabinet to
    another, then (the egg seen on the countertop) to the countertop. Untyped, the second
    move generalised the first's rule; with typed places it is its own rule, which moves
    only to a place the robot knows holds a thing of the task's type."""
    sl = "slice a/an <object>"
    top = ("CounterTop_eeeeeeee", "CounterTop", 4, False, None, 2, ("Egg_dddddddd",))
    cab_a = ("Cabinet_aaaaaaaa", "Cabinet", 1, True, True, 2, ())

    def holding_knife(at, recs, objs=()):
        k = knowledge(at, recs, [("Knife_ffffffff", "Knife", GRIPPER, True), *objs],
                      gripper="Knife_ffffffff")
        return k
    wander = decision(sl, "slice a/an egg", f"{MOTOR_PREFIX}move to Cabinet_bbbbbbbb",
                      holding_knife("Cabinet_aaaaaaaa", [cab_a, CAB_B, top[:6] + ((),)]))
    k = holding_knife("Cabinet_aaaaaaaa", [cab_a, CAB_B, top],
                      [("Egg_dddddddd", "Egg", "CounterTop_eeeeeeee", False)])
    to_egg = decision(sl, "slice a/an egg", f"{MOTOR_PREFIX}move to CounterTop_eeeeeeee", k)
    for places in (False, True):
        memory, hist = ProceduralMemory(), DecisionHistory()
        ind = Inducer(memory, [sl, FIND], specific=True, typed=True, typed_places=places)
        kinds = []
        for d in (wander, to_egg):
            hist.add(d)
            kinds += [e.kind for e in ind.learn(d, hist.records)]
        assert kinds == (["learned", "learned"] if places else ["learned", "generalised"])
        if places:
            egg_rule = next(p for p in memory if ind.rules[p.name].support == [to_egg.key])
            assert "located_in(<in_a1>, <a1>)" in egg_rule.source_text()
            sit = to_egg.situation()
            assert egg_rule.precondition(sit)[0]
            assert egg_rule.apply() == f"{MOTOR_PREFIX}move to CounterTop_eeeeeeee"


def test_a_fit_the_rule_languages_size_limit_refused_says_so(monkeypatch):
    """Where every conjunction that would agree is too large for a rule, the rejection
    says so (it used to read as if no conjunction agreed), and a rule fitted again after
    a forgetting that hits the limit is reported as kept as it was."""
    from cogagent.productions import rule_lang
    d1, d2 = two_moves()

    def learned(ds):
        memory, hist = ProceduralMemory(), DecisionHistory()
        ind = Inducer(memory, FAMILIES, specific=True)
        events = []
        for d in ds:
            hist.add(d)
            events += ind.learn(d, hist.records)
        return ind, memory, hist, events
    ind, memory, hist, _ = learned([d1, d2])
    (rule,) = memory
    before = rule.source_text()
    monkeypatch.setattr(rule_lang, "MAX_CONDITIONS", 1)
    rule_lang._parse.cache_clear()  # texts parsed before were checked against 32
    hist.mark_failed(d2)
    (ev,) = ind.forget({d2.key}, history=hist.records)
    assert ev.kind == "unfitted" and "kept as it was" in ev.detail
    assert "too large for a rule" in ev.detail and "at most 1" in ev.detail
    assert next(iter(memory)).source_text() == before
    _, memory, _, events = learned([d1])
    (ev,) = events
    assert ev.kind == "rejected" and "too large for a rule" in ev.detail and not memory
    monkeypatch.undo()
    rule_lang._parse.cache_clear()
    _, _, _, events = learned([d1])
    assert [e.kind for e in events] == ["learned"]
