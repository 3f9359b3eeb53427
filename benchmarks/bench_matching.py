"""Matching + conflict resolution time per agent step, with 30 and with 1,000 rules.

    python benchmarks/bench_matching.py [--reps N] [--kitchen] [--clear]

`--kitchen`: only the kitchen-size table (a minute or two); `--clear`: only the
clearing table.

The situation is real: the hand-written rules run `slice a/an apple` in the testing
kitchen, and the timed work is one decision in that state (the engine's
Agent.applicable: every candidate production matched, binding only actions possible
now; then softmax selection). Rule sets, the hand-written rules (27) plus generated ones:
  30            generated ones in the current task's family;
  1000/spread   generated ones over 200 other task families (realistic: a large memory
                serves many tasks);
  1000/same     generated ones all in the current task's family (worst case: every
                rule's precondition is evaluated).
Kitchen size: the hand-written rules' `find a/an apple` in the testing kitchen, and in
the same kitchen with 10,000 more apples, at the decision that chooses `done`: apples
in the closed receptacles the robot never opens (a big kitchen, mostly unseen), or on the
countertops (the robot knows ~5,000 of them by then, and a rule may read each). The
kitchen remembers its legal actions until the next step or reset, so a repeated decision
reads them back. "First decision in a state" times the decision after real steps that
bring the kitchen back to the same state (untimed, the kitchen asked for its legal
actions in between, as the agent asks at every decision): the robot moves to the
receptacle farthest away, where it sees none of these things, and back (every thing in
view comes into view again); or it picks up the apple it found and puts it back (the
gripper's change turns every `pick up` on and off). The decision then pays for what the
kitchen does to list its legal actions after a step. "Whole step" times the second step
of each pair as the agent takes it: the kitchen's step with its observation, the
knowledge's update from it, the engine's state key of the knowledge (taken twice a step;
also shown alone) and the next decision (the first step of the pair is a whole step too,
untimed); the pairs: the move to the farthest receptacle and back, the pick up and put
back, and the move to the nearest receptacle and back (from there half the apples stay in
view: moving back changes the distance of everything in view, ~5,000 views).
Clearing: the hand-written rules' `clear the countertops` in the testing kitchen, and in
it with 10,000 more apples on the countertops, at the first decision where
`clear_put_away` fires (every countertop explored in the big kitchen: ~10,000 things
known, the nearest object without a twin behind thousands of apples): the decision, and
`clear_put_away`'s own match in it (the rules matched in the engine's order, by name).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from cogagent.engine.agent import Agent
from cogagent.productions.memory import ProceduralMemory, ruleset_path
from cogagent.productions.rule_lang import compile_rules
from cogagent.sim.catalog import RECEPTACLE_TYPES, accepts
from cogagent.sim.kitchen import KitchenSim
from cogagent.sim.scene_file import shipped_scenes

TEMPLATE = """RULE {name}
FAMILY "{family}"
DESCRIPTION "generated for the benchmark"
IF holding(<k>)
AND is_a(<k>, {tool})
AND is_a(<o>, <object>)
AND located_in(<o>, <l>)
AND receptacle(<l>)
AND NOT visible(<o>)
THEN motor action: move to <l>
"""
TOOLS = ["Knife", "ButterKnife", "Spatula", "Fork", "Spoon", "Ladle"]


def memory_with(total: int, same_family: bool) -> ProceduralMemory:
    """The hand-written rules and generated ones, `total` in all."""
    mem = ProceduralMemory.load(ruleset_path("handwritten"))
    mem.path = None
    for i in range(total - len(mem)):
        family = "slice a/an <object>" if same_family else f"task{i % 200} a/an <object>"
        (p,) = compile_rules(TEMPLATE.format(name=f"gen_{i}", family=family,
                                             tool=TOOLS[i % len(TOOLS)]))
        mem.add(p)
    return mem


def mid_episode_agent(mem: ProceduralMemory, task: str = "slice a/an apple",
                      scene: str = "test_kitchen", final: bool = False,
                      seed: int | None = 1) -> tuple[Agent, KitchenSim]:
    """An agent whose knowledge and task stack are those of a real episode of `task` at
    its last decision in the task's own frame before `done` (`final`: at the one that
    chooses `done`); `seed` shuffles where the small objects start."""
    def fresh(max_steps: int) -> tuple[Agent, KitchenSim]:
        return ran(scene, task, max_steps, seed)

    trace = fresh(200)[0].history
    last = max(r.step for r in trace if r.stack == task
               and (final or not r.action.startswith("special action")))
    agent, env = fresh(last - 1)
    agent.memory = mem  # same knowledge and task stack; swap in the rule set under test
    return agent, env


def time_decision(agent: Agent, env: KitchenSim, reps: int, possible: bool = True,
                  steps: Callable[[], None] | None = None) -> list[float]:
    """Seconds per decision; `possible=False` skips dropping the matches whose action is
    not possible now (the matching alone, as the engine did before it dropped them);
    `steps`, untimed before each decision, makes it a state's first decision."""
    times = []
    for _ in range(reps):
        if steps is not None:
            steps()
        t0 = time.perf_counter()
        sit = agent.situation()
        applicable = (agent.applicable(env, sit, set()) if possible
                      else agent.memory.applicable(sit))
        if applicable:
            agent.select(applicable)
        times.append(time.perf_counter() - t0)
    return times


def kitchen_with_apples(folder: Path, extra: int, on_counters: bool) -> str:
    """The testing kitchen with `extra` more apples spread over its countertops, or over
    the closed receptacles the robot never opens while it finds an apple."""
    data = json.loads(shipped_scenes()["test_kitchen"].read_text())
    agent, _ = mid_episode_agent(ProceduralMemory(), "find a/an apple", final=True,
                                 seed=None)
    seen = {r for r, k in agent.situation().env.receptacles.items() if k.explored}
    places = [r["id"] for r in data["receptacles"] if accepts(r["type"], "Apple") and (
        r["type"] == "CounterTop" if on_counters else RECEPTACLE_TYPES[r["type"]]
        and r["id"] not in seen and r["id"] not in data.get("open", []))]
    data["objects"] += [{"id": f"Apple_{0x10000000 + i:08x}", "type": "Apple",
                         "in": places[i % len(places)]} for i in range(extra)]
    path = folder / f"test_kitchen_{extra}_{on_counters}.json"
    path.write_text(json.dumps({**data, "name": path.stem}))
    return str(path)


Pair = tuple[str, Callable[[], str]]
"""A step, then the one that undoes it (found after the first)."""


def step_pairs(env: KitchenSim) -> tuple[Pair, Pair, Pair]:
    """Three pairs of steps that leave the kitchen as it was: move to the farthest
    receptacle and back; pick up the apple in view and put it back; move to the
    nearest receptacle and back (what stays in view is seen from elsewhere: every
    distance in view changes)."""
    here = env.location
    assert here is not None
    obs = env.observe()
    far = max(obs.receptacles, key=lambda r: r.distance).id
    near = min((r for r in obs.receptacles if r.id != here), key=lambda r: (r.distance, r.id))
    apple = next(o for o in obs.objects if o.type == "Apple" and o.pickupable)

    def put_back() -> str:
        return next(a for a in env.legal_actions()
                    if a.startswith(f"put {apple.id} ") and a.endswith(" " + apple.parent))

    return ((f"move to {far}", lambda: f"move to {here}"), (f"pick up {apple.id}", put_back),
            (f"move to {near.id}", lambda: f"move to {here}"))


def taking(env: KitchenSim, pair: Pair) -> Callable[[], None]:
    """Both steps of the pair, the legal actions asked for after the first."""
    def take() -> None:
        first, then = pair
        assert env.step(first).success, first
        env.legal_actions()
        second = then()
        assert env.step(second).success, second
    return take


def time_whole_step(agent: Agent, env: KitchenSim, reps: int, pair: Pair
                    ) -> tuple[list[float], list[float]]:
    """Seconds per whole agent step, the second of the pair: the kitchen's step (its
    observation included), the knowledge's update from that observation, the engine's
    state key of that knowledge, which it takes twice a step (the transition's, the next
    decision's), and the next decision (matching and selection); and the two keys alone.
    The first step, untimed, is a whole step too."""
    def step(action: str) -> tuple[float, float]:
        t0 = time.perf_counter()
        res = env.step(action)
        assert res.success, action
        agent.env_knowledge.update(res.observation)
        t1 = time.perf_counter()
        agent.state()
        agent.state()
        t2 = time.perf_counter()
        sit = agent.situation()
        applicable = agent.applicable(env, sit, set())
        if applicable:
            agent.select(applicable)
        t3 = time.perf_counter()
        return t3 - t0, t2 - t1

    whole, keys = [], []
    first, then = pair
    for _ in range(reps):
        step(first)
        w, k = step(then())
        whole.append(w)
        keys.append(k)
    return whole, keys


def kitchen_rows(reps: int) -> list[tuple]:
    """(label, objects in the kitchen, objects the robot knows, median ms, max ms,
    matching alone median ms, first decision median ms after a move back, after a pick
    up and put back, whole step median ms: the move back, the put back, the move back
    from the nearest receptacle; the engine's two state keys of a put back, median ms)
    for the testing kitchen and for it with 10,000 more apples."""
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for extra, on_counters in ((0, True), (10_000, False), (10_000, True)):
            scene = kitchen_with_apples(Path(d), extra, on_counters)
            mem = ProceduralMemory.load(ruleset_path("handwritten"))
            mem.path = None
            agent, env = mid_episode_agent(mem, "find a/an apple", scene, final=True,
                                           seed=None)
            time_decision(agent, env, 5)  # warm up
            t = time_decision(agent, env, reps)
            m = time_decision(agent, env, reps, possible=False)
            known_count = len(agent.situation().env.objects)
            move, pick, side = step_pairs(env)
            before = env.legal_actions()
            time_decision(agent, env, 2, steps=taking(env, pick))  # warm up
            f = time_decision(agent, env, reps, steps=taking(env, move))
            g = time_decision(agent, env, reps, steps=taking(env, pick))
            assert env.legal_actions() == before  # the same state again
            for pair in (move, pick, side):  # warm up; the robot now knows them all
                time_whole_step(agent, env, 2, pair)
            known = agent.state()
            w_move, _ = time_whole_step(agent, env, reps, move)
            w_pick, keys = time_whole_step(agent, env, reps, pick)
            w_side, _ = time_whole_step(agent, env, reps, side)
            assert env.legal_actions() == before and agent.state() == known
            where = " on the countertops" if on_counters else " where it does not look"
            rows.append((f"+{extra:,} apples" + (where if extra else ""),
                         len(env.world_state().objects), known_count, statistics.median(t) * 1e3,
                         max(t) * 1e3, statistics.median(m) * 1e3,
                         statistics.median(f) * 1e3, statistics.median(g) * 1e3,
                         statistics.median(w_move) * 1e3, statistics.median(w_pick) * 1e3,
                         statistics.median(w_side) * 1e3, statistics.median(keys) * 1e3))
    return rows


def ran(scene: str, task: str, max_steps: int, seed: int | None = None
        ) -> tuple[Agent, KitchenSim]:
    """An agent with the hand-written rules after `max_steps` steps of `task` (in the
    kitchen `seed` shuffles)."""
    env = KitchenSim()
    obs = env.reset(scene, seed)
    agent = Agent(ProceduralMemory.load(ruleset_path("handwritten")), seed=0,
                  learn_utilities=False)
    agent.memory.path = None
    agent.run(env, task, observation=obs, max_steps=max_steps)
    return agent, env


def clear_rows(reps: int) -> list[tuple]:
    """(label, objects known, decision median ms, max ms, clear_put_away's match median
    ms, max ms) at the first decision where `clear_put_away` fires."""
    rows = []
    task = "clear the countertops"
    with tempfile.TemporaryDirectory() as d:
        for extra in (0, 10_000):
            scene = kitchen_with_apples(Path(d), extra, True)
            step = next(r.step for r in ran(scene, task, 60)[0].history
                        if r.stack == task and r.production == "clear_put_away")
            agent, env = ran(scene, task, step - 1)
            time_decision(agent, env, 3)  # warm up
            t = time_decision(agent, env, reps)
            m = []
            for _ in range(reps):
                sit = agent.situation()
                sit.legal = env.legal_actions()
                for p in sorted(agent.memory.candidates(task), key=lambda p: p.name):
                    t0 = time.perf_counter()
                    p.holds(sit)
                    if p.name == "clear_put_away":
                        m.append(time.perf_counter() - t0)
            rows.append((f"+{extra:,} apples" + (" on the countertops" if extra else ""),
                         len(agent.situation().env.objects), statistics.median(t) * 1e3,
                         max(t) * 1e3, statistics.median(m) * 1e3, max(m) * 1e3))
    return rows


def clear_table(reps: int) -> None:
    rows = clear_rows(reps)
    print("\ntask at the timed step: 'clear the countertops' (clear_put_away fires)")
    print("| kitchen | objects known | median ms/decision | max ms | clear_put_away's "
          "match, median ms | max ms |")
    print("|---|---|---|---|---|---|")
    for label, known, med, mx, rule, rule_max in rows:
        print(f"| {label} | {known} | {med:.3f} | {mx:.3f} | {rule:.3f} | {rule_max:.3f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=300)
    ap.add_argument("--kitchen", action="store_true",
                    help="only the kitchen-size table")
    ap.add_argument("--clear", action="store_true", help="only the clearing table")
    args = ap.parse_args()
    print(f"machine: {platform.machine()} {platform.processor() or ''} python "
          f"{platform.python_version()}")
    if not (args.kitchen or args.clear):
        rule_table(args.reps)
    if not args.clear:
        kitchen_table(max(10, args.reps // 10))
    if not args.kitchen:
        clear_table(max(10, args.reps // 10))


def rule_table(reps: int) -> None:
    rows = []
    for label, total, same in [("30", 30, True), ("1000/spread", 1000, False),
                               ("1000/same", 1000, True)]:
        mem = memory_with(total, same)
        agent, env = mid_episode_agent(mem)
        time_decision(agent, env, 20)  # warm up
        t = time_decision(agent, env, reps)
        m = time_decision(agent, env, reps, possible=False)
        rows.append((label, len(mem), statistics.median(t) * 1e3, max(t) * 1e3,
                     len(agent.memory.candidates(agent.stack.top.task)),
                     statistics.median(m) * 1e3))
    base = rows[0][2]
    print(f"task at the timed step: {agent.stack.top.task!r}")
    print("| rules | count | candidates for the task | median ms/step | max ms | vs 30 rules "
          "| matching alone, median ms | step vs matching alone |")
    print("|---|---|---|---|---|---|---|---|")
    for label, n, med, mx, cands, alone in rows:
        print(f"| {label} | {n} | {cands} | {med:.3f} | {mx:.3f} | {med / base:.1f}x "
              f"| {alone:.3f} | {med / alone:.2f}x |")


def kitchen_table(reps: int) -> None:
    rows = kitchen_rows(reps)
    print("\ntask at the timed step: 'find a/an apple'")
    print("| kitchen | objects in it | objects known | median ms/step | max ms | vs the "
          "testing kitchen | matching alone, median ms | first decision in a state, "
          "median ms: after a move back | after a pick up and put back | whole step "
          "(env.step + update + 2 state keys + decision), median ms: the move back | the "
          "put back | the move back from the nearest receptacle | the engine's 2 state "
          "keys alone, in the put back, median ms |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for label, n, known, med, mx, alone, first, second, w_move, w_pick, w_side, keys in rows:
        print(f"| {label} | {n} | {known} | {med:.3f} | {mx:.3f} | {med / rows[0][3]:.1f}x "
              f"| {alone:.3f} | {first:.3f} | {second:.3f} | {w_move:.3f} | {w_pick:.3f} "
              f"| {w_side:.3f} | {keys:.3f} |")


if __name__ == "__main__":
    main()
