"""The engine: utility learning (the paper's two worked examples), cycles, the task
stack, conflict resolution, procedural memory on disk, Python rules."""

import math

import pytest

from cogagent.engine.agent import Agent, Decision
from cogagent.engine.graph import TransitionGraph
from cogagent.engine.utility import GAMMA, reward_path
from cogagent.knowledge.world import WorldKnowledge, normalize_statement
from cogagent.productions.base import DONE, Production, Situation
from cogagent.productions.memory import ProceduralMemory, RulesFolderError
from cogagent.productions.rule_lang import compile_rules
from cogagent.sim.kitchen import KitchenSim
from cogagent.sim.scene_file import load_scene
from cogagent.usage import Usage


def counters(scene="train_kitchen"):
    return sorted(r.id for r in load_scene(scene).receptacles if r.type == "CounterTop")


class Named(Production):
    def __init__(self, name, family="t"):
        super().__init__()
        self.name, self.family = name, family


def test_paper_example_one_only_shortest_path_is_updated():
    # S0 -P1-> S1 -P2-> S2 -P3-> S0 -P4-> S4 -P5-> S5 -Pdone->
    g = TransitionGraph("S0")
    for src, p, dst in [("S0", "P1", "S1"), ("S1", "P2", "S2"), ("S2", "P3", "S0"),
                        ("S0", "P4", "S4"), ("S4", "P5", "S5")]:
        g.add(src, p, p, dst)
    assert g.shortest_path("S5") == ["P4", "P5"]
    prods = {n: Named(n) for n in ["P1", "P2", "P3", "P4", "P5", "Pdone"]}
    reward_path([prods[n] for n in g.shortest_path("S5")], prods["Pdone"])
    assert prods["P4"].utility == pytest.approx(GAMMA ** 2) == pytest.approx(0.9025)
    assert prods["P5"].utility == pytest.approx(0.95)
    assert prods["Pdone"].utility == pytest.approx(1.0)
    for n in ["P1", "P2", "P3"]:
        assert prods[n].count == 0 and prods[n].utility == 1.0
    # a second backup averages: U <- (N*U + gamma^dt)/(N+1)
    prods["P4"].utility, prods["P4"].count = 0.5, 1
    reward_path([prods["P4"]], None)
    assert prods["P4"].utility == pytest.approx((1 * 0.5 + GAMMA) / 2)
    assert prods["P4"].count == 2


def test_the_cycle_is_detected_by_dfs():
    g = TransitionGraph("S0")
    assert not g.add("S0", "P1", "a", "S1")
    assert not g.add("S1", "P2", "b", "S2")
    assert g.add("S2", "P3", "c", "S0")
    assert g.add("S0", "P9", "z", "S0")  # a failed action that changes nothing


def python_rule(name, family, when, action):
    class R(Production):
        def precondition(self, s: Situation):
            return (True, "") if when(s) else (False, "no")

        def apply(self):
            return action

    r = R()
    r.name, r.family, r.description = name, family, name
    return r


def test_paper_example_two_subtask_is_its_own_pathway():
    # A0 -P1-> A1 -P2-> [B3 -Q3-> B4 -Q4-> B5 -Qdone] A6 -Pdone
    c1, c2, c3 = counters()
    at = lambda r: lambda s: s.env.location == r  # noqa: E731
    prev_b = lambda s: ("task b", True) in s.previous_tasks  # noqa: E731
    rules = [
        python_rule("P1", "task a", lambda s: s.env.location is None,
                    f"motor action: move to {c1}"),
        python_rule("P2", "task a", lambda s: at(c1)(s) and not prev_b(s),
                    "attend to subtask: task b"),
        python_rule("Pdone", "task a", lambda s: prev_b(s) and at(c3)(s), DONE),
        python_rule("Q3", "task b", at(c1), f"motor action: move to {c2}"),
        python_rule("Q4", "task b", at(c2), f"motor action: move to {c3}"),
        python_rule("Qdone", "task b", at(c3), DONE),
    ]
    mem = ProceduralMemory(rules)
    env = KitchenSim()
    obs = env.reset("train_kitchen")
    agent = Agent(mem, seed=0)
    res = agent.run(env, "task a", observation=obs)
    assert res.ended_by == "done"
    assert [r.production for r in res.trace] == ["P1", "P2", "Q3", "Q4", "Qdone", "Pdone"]
    u = {p.name: p.utility for p in mem}
    assert u == pytest.approx({"P1": 0.9025, "P2": 0.95, "Pdone": 1.0,
                               "Q3": 0.9025, "Q4": 0.95, "Qdone": 1.0})
    assert all(p.count == 1 for p in mem)
    assert agent.stack.previous == [("task b", True), ("task a", True)]


def test_quit_gives_no_update():
    c1 = counters()[0]
    rules = [python_rule("go", "t", lambda s: s.env.location is None,
                         f"motor action: move to {c1}"),
             python_rule("give_up", "t", lambda s: s.env.location == c1,
                         "special action: 'quit'")]
    mem = ProceduralMemory(rules)
    env = KitchenSim()
    res = Agent(mem).run(env, "t", observation=env.reset("train_kitchen"))
    assert res.ended_by == "quit"
    assert all(p.utility == 1.0 and p.count == 0 for p in mem)


def back_and_forth():
    """Two counters and two rules that move between them for ever: a cycle."""
    c1, c2 = counters()[:2]
    rules = [python_rule("there", "t", lambda s: s.env.location != c2,
                         f"motor action: move to {c2}"),
             python_rule("back", "t", lambda s: s.env.location == c2,
                         f"motor action: move to {c1}")]
    return c1, c2, rules


def asking(why):
    """A source that keeps every request it is asked and answers done (`why`)."""
    requests = []

    def source(req):
        requests.append(req)
        return Decision(DONE, why, usage=Usage(1, 7))
    return requests, source


def test_cycle_asks_the_source_with_the_looping_option_blacklisted():
    c1, c2, rules = back_and_forth()
    requests, source = asking("break the loop")

    env = KitchenSim()
    res = Agent(ProceduralMemory(rules), source=source, avoid_revisits=False).run(
        env, "t", observation=env.reset("train_kitchen"), max_steps=20)
    assert res.ended_by == "done"
    assert len(requests) == 1 and requests[0].reason == "cycle"
    # c1 is back in a state seen before (both counters explored, robot at c1): the option
    # taken from that state the first time, moving to c2, is the one that loops.
    assert requests[0].situation.location == c1
    assert requests[0].blacklisted == [f"motor action: move to {c2}"]
    assert f"motor action: move to {c2}" not in requests[0].options
    assert res.usage == Usage(1, 7)


def test_cycle_without_source_takes_another_rule_or_stops():
    c1, c2, rules = back_and_forth()
    env = KitchenSim()
    res = Agent(ProceduralMemory(rules), avoid_revisits=False).run(
        env, "t", observation=env.reset("train_kitchen"), max_steps=50)
    assert res.ended_by == "no_rule" and "loops" in res.detail
    assert res.steps < 10


def test_a_move_back_into_a_state_the_task_has_been_in_is_left_out_before_the_loop():
    c1, c2, rules = back_and_forth()
    requests, source = asking("nothing new to see")

    env = KitchenSim()
    res = Agent(ProceduralMemory(rules), source=source).run(
        env, "t", observation=env.reset("train_kitchen"), max_steps=20)
    # start -> c2 -> c1 -> c2 (each a new state: at c1 the robot saw c1's contents), then
    # going back to c1 would only repeat the state the robot was in there: no rule may
    # take it, so the source is asked (no_rule, not a cycle: the loop never closed),
    # without that move among its options.
    assert [r.action for r in res.trace[:3]] == [f"motor action: move to {c}"
                                                 for c in (c2, c1, c2)]
    assert len(requests) == 1 and requests[0].reason == "no_rule"
    assert requests[0].situation.location == c2 and requests[0].blacklisted == []
    assert f"motor action: move to {c1}" not in requests[0].options
    assert any(o.startswith("motor action: move to ") for o in requests[0].options)
    assert res.ended_by == "done" and res.steps == 4
    # Without a source the rules stop there, sooner than the cycle check stops them.
    env = KitchenSim()
    alone = Agent(ProceduralMemory(rules)).run(env, "t", observation=env.reset("train_kitchen"),
                                               max_steps=50)
    assert alone.ended_by == "no_rule" and alone.steps == 3
    env = KitchenSim()
    kept = Agent(ProceduralMemory(rules), avoid_revisits=False).run(
        env, "t", observation=env.reset("train_kitchen"), max_steps=50)
    assert kept.steps > alone.steps


def test_a_move_is_a_revisit_only_where_the_knowledge_is_the_same():
    """Coming back with something new in the gripper (or anything else learned since) is
    a new state: the move is offered."""
    c1, c2, _ = back_and_forth()
    env = KitchenSim()
    agent = Agent(ProceduralMemory())
    agent.env_knowledge.update(env.reset("train_kitchen"))
    agent.stack.push("t", agent.state())
    for r in (c1, c2, c1):  # c2's contents seen from c2, then back at c1
        before = agent.state()
        agent.env_knowledge.update(env.step(f"move to {r}").observation)
        agent.stack.top.graph.add(before, None, f"motor action: move to {r}", agent.state())
    assert agent.revisits(env, agent.state()) == {f"motor action: move to {c2}"}
    other = agent.state()[:1] + ("Apple_0",) + agent.state()[2:]  # something now held
    assert agent.revisits(env, other) == set()


def test_a_subtask_that_ended_with_the_knowledge_the_agent_has_now_is_left_out():
    """A subtask run again after nothing was learned would end as it did, the robot
    having only walked: rules may not take it and the source's options lack it."""
    c1, c2 = counters()[:2]
    last = lambda s: s.previous_tasks[-1][0] if s.previous_tasks else ""  # noqa: E731
    rules = [python_rule("to_b", "t", lambda s: last(s) != "task b", "attend to subtask: task b"),
             python_rule("to_c", "t", lambda s: last(s) == "task b", "attend to subtask: task c")]
    for name, where in (("b", c1), ("c", c2)):
        rules += [python_rule(f"{name}_go", f"task {name}", lambda s, w=where: s.env.location != w,
                              f"motor action: move to {where}"),
                  python_rule(f"{name}_done", f"task {name}",
                              lambda s, w=where: s.env.location == w, DONE)]
    requests, source = asking("nothing new to do")

    env = KitchenSim()
    res = Agent(ProceduralMemory(rules), source=source).run(
        env, "t", observation=env.reset("train_kitchen"), max_steps=40)
    # b (c1 seen), c (c2 seen), b again (something was learned since b ended: allowed),
    # and then c, as b, would end as it did, with the knowledge it ended with: left out.
    subtasks = [r.action for r in res.trace if r.action.startswith("attend to subtask")]
    assert subtasks == ["attend to subtask: task b", "attend to subtask: task c",
                        "attend to subtask: task b"]
    assert len(requests) == 1 and requests[0].reason == "no_rule"
    assert requests[0].left_out == ["attend to subtask: task b", "attend to subtask: task c"]
    assert requests[0].blacklisted == [] and res.ended_by == "done"
    from cogagent.learn.selection import build_options
    assert "attend to subtask: task c" not in build_options(requests[0], {}).legal
    # Without revisits left out, c runs again and the cycle check sees the loop after it.
    env = KitchenSim()
    kept = Agent(ProceduralMemory(rules), avoid_revisits=False).run(
        env, "t", observation=env.reset("train_kitchen"), max_steps=40)
    assert [r.action for r in kept.trace].count("attend to subtask: task c") >= 2


def test_no_applicable_production_is_reported():
    env = KitchenSim()
    res = Agent(ProceduralMemory()).run(env, "find a/an apple",
                                        observation=env.reset("train_kitchen"))
    assert res.ended_by == "no_rule"
    assert res.detail == ("no applicable production for task 'find a/an apple'; there are "
                          "no rules")
    env = KitchenSim()
    res = Agent(ProceduralMemory(list(OVER_GENERAL))).run(
        env, "find a/an apple", observation=env.reset("train_kitchen"))
    assert res.detail == ("no applicable production for task 'find a/an apple'; no rule is "
                          "for this kind of task (the rules' task families: explore a/an "
                          "<receptacle>)")


def test_subtask_cannot_recurse_into_itself():
    rules = [python_rule("self", "t", lambda s: True, "attend to subtask: t")]
    env = KitchenSim()
    res = Agent(ProceduralMemory(rules)).run(env, "t", observation=env.reset("train_kitchen"))
    assert res.ended_by == "no_rule"


def test_softmax_prefers_utility_and_is_seeded():
    a, b = Named("a"), Named("b")
    a.utility, b.utility = 1.0, 0.5
    agent = Agent(ProceduralMemory([a, b]), seed=3, temperature=0.1)
    picks = [agent.select([(a, "x"), (b, "y")])[0].name for _ in range(2000)]
    share = picks.count("a") / len(picks)
    expected = 1 / (1 + math.exp(-5))
    assert abs(share - expected) < 0.02
    agent2 = Agent(ProceduralMemory([Named("a"), Named("b")]), seed=3, temperature=0.1)
    assert picks[:50] == [agent2.select([(a, "x"), (b, "y")])[0].name for _ in range(50)]


def test_a_goal_rules_done_is_taken_over_step_rules_of_higher_utility():
    step, goal, other_done = Named("pick_up"), Named("t_goal"), Named("induced_done")
    step.utility, goal.utility, other_done.utility = 1.0, 0.2, 0.2
    goal.provenance = {"source": "goal"}
    agent = Agent(ProceduralMemory([step, goal, other_done]), seed=0, temperature=0.1)
    picks = {agent.select([(step, "motor action: pick up x"), (goal, DONE)])[0].name
             for _ in range(200)}
    assert picks == {"t_goal"}
    # a done from any other rule has no such priority: the softmax over utilities
    picks = [agent.select([(step, "motor action: pick up x"), (other_done, DONE)])[0].name
             for _ in range(200)]
    assert picks.count("pick_up") > 150


def test_world_knowledge_is_tristate_normalised_and_persisted(tmp_path):
    wk = WorldKnowledge.load(tmp_path / "wk.json")
    assert wk.get("Egg is commonly stored in Fridge") is None
    wk.set("Egg is commonly stored in Fridge", True)
    assert wk.get("egg is commonly stored in the fridge.") is True
    wk.set("Egg is commonly stored in the Microwave", False)
    again = WorldKnowledge.load(tmp_path / "wk.json")
    assert again.get("egg is commonly stored in microwave") is False
    assert again.get("egg is commonly stored in a cabinet") is None
    assert normalize_statement("Sink_Basin is  wet") == normalize_statement("sink basin is wet")


def test_memory_round_trips_and_writes_one_file_per_rule(tmp_path):
    mem = ProceduralMemory.load("examples/rules/handwritten")
    mem.productions["find_done"].utility, mem.productions["find_done"].count = 0.7, 3
    mem.save(tmp_path / "rules_copy")
    files = sorted(p.name for p in (tmp_path / "rules_copy" / "rules").glob("*.rule"))
    assert files == sorted(f"{n}.rule" for n in mem.productions)
    back = ProceduralMemory.load(tmp_path / "rules_copy")
    assert set(back.productions) == set(mem.productions)
    assert back.productions["find_done"].utility == 0.7
    assert back.productions["find_done"].count == 3
    for name, p in mem.productions.items():
        assert back.productions[name].source_text() == p.source_text()
    # the same agent: same seed, same episode
    def run(m):
        env = KitchenSim()
        return [r.action for r in Agent(m, seed=5).run(
            env, "slice a/an apple", observation=env.reset("test_kitchen", 2)).trace]
    assert run(ProceduralMemory.load(tmp_path / "rules_copy")) == run(
        ProceduralMemory.load(tmp_path / "rules_copy"))


def test_malformed_rule_file_names_file_and_line(tmp_path):
    d = tmp_path / "bad"
    (d / "rules").mkdir(parents=True)
    (d / "rules" / "oops.rule").write_text('RULE oops\nFAMILY "t"\nIF wat()\nTHEN x\n')
    with pytest.raises(Exception) as e:
        ProceduralMemory.load(d)
    assert "oops.rule:line 3: rule oops: unknown predicate 'wat'" in str(e.value)


def test_python_rules_load_from_files_only_when_asked(tmp_path):
    d = tmp_path / "py"
    (d / "python").mkdir(parents=True)
    (d / "python" / "mine.py").write_text(
        "from cogagent.productions.base import Production, DONE\n"
        "class Always(Production):\n"
        "    name = 'always_done'\n    family = 'find a/an <object>'\n"
        "    description = 'give up at once'\n"
        "    def precondition(self, s):\n        return True, ''\n"
        "    def apply(self):\n        return DONE\n")
    with pytest.raises(RulesFolderError, match=r"python holds Python rules \(mine\.py\).*"
                       r"--allow-python"):
        ProceduralMemory.load(d)
    skipped = ProceduralMemory.load(d, python="skip")
    assert len(skipped) == 0 and skipped.skipped_python == [d / "python" / "mine.py"]
    mem = ProceduralMemory.load(d, python="run")
    env = KitchenSim()
    res = Agent(mem).run(env, "find a/an apple", observation=env.reset("train_kitchen"))
    assert res.ended_by == "done" and res.steps == 1
    assert mem.productions["always_done"].provenance["source"] == "python"


def test_learned_rule_from_the_source_is_added_and_saved(tmp_path):
    (rule,) = compile_rules('RULE give_up\nFAMILY "find a/an <object>"\n'
                            "THEN special action: 'quit'\n")
    mem = ProceduralMemory()
    mem.path = tmp_path
    calls = []

    def source(req):
        calls.append(req.reason)
        return Decision("special action: 'quit'", production=rule, usage=Usage(1))

    env = KitchenSim()
    res = Agent(mem, WorldKnowledge(), source=source).run(
        env, "find a/an apple", observation=env.reset("train_kitchen"))
    assert res.ended_by == "quit" and calls == ["no_rule"]
    assert (tmp_path / "rules" / "give_up.rule").read_text() == rule.source_text()
    assert "give_up" in ProceduralMemory.load(tmp_path).productions


OVER_GENERAL = compile_rules(
    # learned by Qwen2.5-Coder-1.5B (a revision dropped at(...) instead of negating it):
    # right where it came from, but in front of the closed cabinet it moves there again
    'RULE explore_move\nFAMILY "explore a/an <receptacle>"\n'
    "IF NOT explored(<receptacle>)\nTHEN motor action: move to <receptacle>\n")


def test_a_rule_whose_action_cannot_be_taken_now_does_not_fire():
    cab = "Cabinet_1941c8ae"
    asked = []

    def source(req):
        asked.append(req)
        return Decision(DONE, "seen")

    env = KitchenSim()
    res = Agent(ProceduralMemory(list(OVER_GENERAL)), source=source).run(
        env, f"explore a/an {cab}", observation=env.reset("train_kitchen"), max_steps=5)
    # step 1: the rule moves to the cabinet; step 2 it would move there again (the
    # environment would refuse: already there), so no rule applies and the source is asked
    assert [(r.production, r.action, r.success) for r in res.trace] == [
        ("explore_move", f"motor action: move to {cab}", True), (None, DONE, True)]
    assert [r.reason for r in asked] == ["no_rule"]
    assert asked[0].situation.env.location == cab

    env = KitchenSim()
    res = Agent(ProceduralMemory(list(OVER_GENERAL))).run(
        env, f"explore a/an {cab}", observation=env.reset("train_kitchen"), max_steps=5)
    assert res.ended_by == "no_rule" and res.steps == 1


def test_a_rule_action_is_compared_with_the_possible_options_parsed():
    env = KitchenSim()
    env.reset("train_kitchen")
    assert env.step("move to CounterTop_baf361f8").success
    pick = next(a for a in env.legal_actions() if a.startswith("pick up "))
    held = pick.removeprefix("pick up ")
    cab = "Cabinet_1941c8ae"
    for a in (pick, f"move to {cab}", f"open {cab}"):
        assert env.step(a).success, a
    # the kitchen words it `put <held> in <cabinet>`; the rule says `on`
    assert f"put {held} in {cab}" in env.legal_actions()
    (put,) = compile_rules(
        'RULE put_here\nFAMILY "t"\nIF holding(<o>)\nAND at(<r>)\n'
        "THEN motor action: put <o> on <r>\n")
    res = Agent(ProceduralMemory([put])).run(env, "t", observation=env.observe(), max_steps=1)
    assert [(r.production, r.action, r.success) for r in res.trace] == [
        ("put_here", f"motor action: put {held} on {cab}", True)]


def test_the_legal_actions_are_parsed_only_when_a_motor_action_is_asked_about():
    """A decision hands the situation the legal actions as words; they are parsed into
    `possible` at the first motor action asked about (5,000 in a big kitchen), never for
    done, quit or a subtask."""
    from cogagent.knowledge.environment import EnvironmentKnowledge

    sit = Situation("t", EnvironmentKnowledge(), WorldKnowledge(),
                    legal=["put Apple_1 in Fridge_1", "pick up Apple_2"])
    assert sit.can_take(DONE) and sit.can_take("attend to subtask: find a/an apple")
    assert sit.possible is None
    assert sit.can_take("motor action: put Apple_1 on Fridge_1")
    assert sit.possible is not None and len(sit.possible) == 2
    assert not sit.can_take("motor action: pick up Apple_1")
    assert not sit.can_take("motor action: fly away")
    assert Situation("t", EnvironmentKnowledge(), WorldKnowledge()).can_take(
        "motor action: fly away")  # nothing known: every action counts


def test_a_rule_binds_the_nearest_thing_whose_action_can_be_taken_now():
    (to_counter,) = compile_rules('RULE to_counter\nFAMILY "t"\nIF is_a(<c>, CounterTop)\n'
                                  "THEN motor action: move to <c>\n")
    env = KitchenSim()
    agent = Agent(ProceduralMemory([to_counter]), learn_utilities=False)
    agent.run(env, "t", observation=env.reset("train_kitchen"), max_steps=1)
    here = env.location
    assert here in counters()
    # the nearest counter is the one it stands at; moving there is not possible, so the
    # rule binds the next nearest instead of failing in the environment
    nearest = [c for c in agent.situation().receptacles_by_distance if c in counters()]
    assert nearest[0] == here
    res = agent.run(env, "t", max_steps=1)
    assert [(r.action, r.success) for r in res.trace[-1:]] == [
        (f"motor action: move to {nearest[1]}", True)]


def test_no_rule_attends_to_a_subtask_its_goal_rule_says_is_achieved():
    """A subtask whose family's goal rule holds now would end at once: no rule attends to
    it; a rule binds the nearest thing whose subtask is not achieved yet (the induced
    clearing rule re-attended an explored countertop), and the source is asked where
    none is left."""
    rules = compile_rules(
        'RULE explore_goal\nFAMILY "explore a/an <receptacle>"\n'
        "IF explored(<receptacle>)\nTHEN special action: 'done'\n"
        'RULE explore_move\nFAMILY "explore a/an <receptacle>"\n'
        "IF NOT at(<receptacle>)\nTHEN motor action: move to <receptacle>\n"
        'RULE clear_explore\nFAMILY "clear the countertops"\n'
        "IF is_a(<c>, CounterTop)\nTHEN attend to subtask: explore a/an <c>\n")
    asked = []

    def source(req):
        asked.append(req)
        return Decision("", "stop", end="failed")

    def run(goal_source):
        rules[0].provenance = {"source": goal_source}
        env = KitchenSim()
        agent = Agent(ProceduralMemory(rules), source=source)
        res = agent.run(env, "clear the countertops", observation=env.reset("train_kitchen"),
                        max_steps=12)
        return agent, res, [r.action.split(": ", 1)[1] for r in res.trace
                            if r.action.startswith("attend")]

    agent, res, attended = run("goal")
    assert attended == [f"explore a/an {c}" for c in counters()]  # each once, nearest first
    assert res.ended_by == "failed" and [r.reason for r in asked] == ["no_rule"]
    sit = agent.situation()
    assert all(agent.achieved(t, sit) for t in attended)
    # a done rule that is not a goal rule (provenance) says nothing of what is achieved:
    # the clearing rule attends to the explored countertop again (the cycle check's job)
    asked.clear()
    agent, res, attended = run("induce")
    assert not agent.achieved(attended[0], agent.situation())
    assert len(attended) > len(set(attended))


def test_the_detours_of_a_task_are_the_steps_off_its_shortest_way_to_its_end():
    g = TransitionGraph("s")
    for src, action, dst in [("s", "a", "A"), ("A", "b", "B"), ("B", "back", "A"),
                             ("A", "c", "C")]:
        g.add(src, None, action, dst)
    assert [a for _, _, a in g.path_edges("C")] == ["a", "c"]
    assert g.detours("C") == {("A", "b"), ("B", "back")}
    assert g.detours("nowhere") == set()


def test_an_agent_keeps_the_detours_of_each_task_that_ended_done():
    """Picking a thing up and putting it back where it was is a way round to the same
    state: once the task ends done, both steps are detours; the move is not."""
    env = KitchenSim()
    obs = env.reset("train_kitchen")
    c1 = counters()[0]
    env.step(f"move to {c1}")
    thing = next(o.id for o in env.observe().objects
                 if o.pickupable and o.parent == c1)
    env.reset("train_kitchen")
    script = iter([f"motor action: move to {c1}", f"motor action: pick up {thing}",
                   f"motor action: put {thing} on {c1}", DONE])
    agent = Agent(ProceduralMemory(), source=lambda req: Decision(next(script)))
    res = agent.run(env, f"explore a/an {c1}", observation=obs, max_steps=10)
    assert res.ended_by == "done" and res.steps == 4
    assert {a for _, a in agent.detours} == {f"motor action: pick up {thing}",
                                             f"motor action: put {thing} on {c1}"}


def test_a_move_that_showed_nothing_new_and_was_followed_by_another_move_is_a_detour():
    m = "motor action: move to "
    g = TransitionGraph((None, "K0"))
    steps = [((None, "K0"), m + "A", ("A", "K0")),     # nothing new at A, then a move
             (("A", "K0"), m + "B", ("B", "K1")),      # B showed something (K1)
             (("B", "K1"), m + "C", ("C", "K1")),      # nothing new at C, then opened it
             (("C", "K1"), "motor action: open C", ("C", "K2")),
             (("C", "K2"), m + "D", ("D", "K2")),      # nothing new, then a subtask
             (("D", "K2"), "attend to subtask: explore a/an D", ("D", "K3"))]
    for src, action, dst in steps:
        g.add(src, None, action, dst)
    assert g.detours(("D", "K3"), m) == {((None, "K0"), m + "A")}
    assert g.detours(("D", "K3")) == set()  # the shortest way alone: every step on it
