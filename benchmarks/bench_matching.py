"""Matching + conflict resolution time per agent step, with 30 and with 1,000 rules.

    python benchmarks/bench_matching.py [--reps N]

The situation is real: the hand-written rules run `slice a/an apple` in the testing
kitchen, and the timed work is one decision in that state (the engine's
Agent.applicable: every candidate production matched, binding only actions possible
now; then softmax selection). Rule sets, the hand-written rules (27) plus generated ones:
  30            generated ones in the current task's family;
  1000/spread   generated ones over 200 other task families (realistic: a large memory
                serves many tasks);
  1000/same     generated ones all in the current task's family (worst case: every
                rule's precondition is evaluated).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

from cogagent.engine.agent import Agent
from cogagent.productions.memory import ProceduralMemory, ruleset_path
from cogagent.productions.rule_lang import compile_rules
from cogagent.sim.kitchen import KitchenSim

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


def mid_episode_agent(mem: ProceduralMemory) -> tuple[Agent, KitchenSim]:
    """An agent whose knowledge and task stack are those of a real slicing episode at
    its last decision in the `slice a/an apple` frame before `done`."""
    def fresh(max_steps: int) -> tuple[Agent, KitchenSim]:
        env = KitchenSim()
        obs = env.reset("test_kitchen", 1)
        agent = Agent(ProceduralMemory.load(ruleset_path("handwritten")), seed=0,
                      learn_utilities=False)
        agent.memory.path = None
        agent.run(env, "slice a/an apple", observation=obs, max_steps=max_steps)
        return agent, env

    trace = fresh(200)[0].history
    last = max(r.step for r in trace if r.stack == "slice a/an apple"
               and not r.action.startswith("special action"))
    agent, env = fresh(last - 1)
    agent.memory = mem  # same knowledge and task stack; swap in the rule set under test
    return agent, env


def time_decision(agent: Agent, env: KitchenSim, reps: int, possible: bool = True
                  ) -> list[float]:
    """Seconds per decision; `possible=False` skips dropping the matches whose action is
    not possible now (the matching alone, as the engine did before it dropped them)."""
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        sit = agent.situation()
        applicable = (agent.applicable(env, sit, set()) if possible
                      else agent.memory.applicable(sit))
        if applicable:
            agent.select(applicable)
        times.append(time.perf_counter() - t0)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=300)
    args = ap.parse_args()
    print(f"machine: {platform.machine()} {platform.processor() or ''} python "
          f"{platform.python_version()}")
    rows = []
    for label, total, same in [("30", 30, True), ("1000/spread", 1000, False),
                               ("1000/same", 1000, True)]:
        mem = memory_with(total, same)
        agent, env = mid_episode_agent(mem)
        time_decision(agent, env, 20)  # warm up
        t = time_decision(agent, env, args.reps)
        m = time_decision(agent, env, args.reps, possible=False)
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


if __name__ == "__main__":
    main()
