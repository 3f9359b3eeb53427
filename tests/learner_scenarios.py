"""Learner scenarios run against a real model to record fixtures, and against the
replay backend in tests (tests/test_learner_replay.py).

Record (slow, a real model; run by hand, one model process at a time):
    python tests/learner_scenarios.py --model qwen2.5-coder-1.5b
writes tests/data/learner/<scenario>.jsonl. Each scenario is deterministic given the
recording, so the tests replay exactly the requests recorded here; they ask the paper's
way (`sections`, PAPERS_WAY) whatever the model config's [decide] says.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from cogagent.backends import Backend, TokenLedger

from cogagent.engine.episode import run_episode
from cogagent.knowledge.world import WorldKnowledge
from cogagent.learn.caller import ModelCaller
from cogagent.learn.critic import critique_family
from cogagent.learn.curriculum import load_descriptions
from cogagent.learn.deciders import ModelDecider
from cogagent.learn.log import RunLog
from cogagent.learn.oracle import llm_oracle
from cogagent.learn.sources import LearningSource
from cogagent.productions.memory import ProceduralMemory, ruleset_path
from cogagent.productions.rule_lang import compile_rules
from cogagent.sim.kitchen import KitchenSim

DATA = Path(__file__).parent / "data" / "learner"
FAMILIES = ["explore a/an <receptacle>", "find a/an <object>"]


def handwritten_without(tmp: Path, *drop: str) -> ProceduralMemory:
    """The hand-written rules minus `drop`, saved in `tmp` (the learner writes there)."""
    mem = ProceduralMemory.load(ruleset_path("handwritten"))
    mem.path = None  # never write into the shipped folder
    for name in drop:
        mem.remove(name)
    mem.save(tmp)
    return ProceduralMemory.load(tmp)


def oracle_remembered(backend: Backend, tmp: Path) -> dict:
    """A rule that needs a world-knowledge statement: the oracle is asked once, the
    answer is persisted, and asking again costs nothing."""
    call = ModelCaller(backend, TokenLedger(), RunLog(tmp / "logs"))
    world = WorldKnowledge.load(tmp / "world_knowledge.json", oracle=llm_oracle(call))
    first = world.ask("Egg is commonly stored in Fridge")
    calls_after_first = call.usage.calls
    second = world.ask("egg is commonly stored in the fridge")
    return {"first": first, "second": second, "calls_after_first": calls_after_first,
            "calls": call.usage.calls, "world": world}


LOOPING = '''
RULE loop_go_a
FAMILY "find a/an <object>"
DESCRIPTION "IF the robot is at CounterTop_1715b6aa THEN move to CounterTop_9b72598e."
IF at(CounterTop_1715b6aa)
THEN motor action: move to CounterTop_9b72598e

RULE loop_go_b
FAMILY "find a/an <object>"
DESCRIPTION "IF the robot is not at CounterTop_1715b6aa THEN move to CounterTop_1715b6aa."
IF NOT at(CounterTop_1715b6aa)
THEN motor action: move to CounterTop_1715b6aa
'''


def cycle_broken(backend: Backend, tmp: Path) -> dict:
    """Two rules that send the robot back and forth between two countertops: the cycle
    check blacklists the looping option and the model is asked instead."""
    mem = ProceduralMemory(compile_rules(LOOPING, "looping"))
    mem.save(tmp)
    requests = []
    call = ModelCaller(backend, TokenLedger(), RunLog(tmp / "logs"))
    learning = LearningSource(ModelDecider(call, FAMILIES, descriptions=load_descriptions()),
                              call=call)

    def source(req):
        requests.append((req.reason, list(req.blacklisted)))
        return learning(req)

    res = run_episode(KitchenSim(), "train_kitchen", "find a/an apple", mem, source=source,
                      seed=1, max_steps=6, avoid_revisits=False)  # the cycle check alone
    return {"result": res, "requests": requests}


BAD_RULE = '''
RULE find_quit_at_fridge
FAMILY "find a/an <object>"
DESCRIPTION "IF the robot is in front of any fridge THEN quit the search at once, even \
when the <object> was never looked for. This rule is wrong."
IF at(<f>)
AND is_a(<f>, Fridge)
THEN special action: 'quit'
'''


def critic_verdicts(backend: Backend, tmp: Path) -> dict:
    """The critic on the hand-written find rules plus one wrong rule."""
    mem = ProceduralMemory.load(ruleset_path("handwritten"))
    mem.path = None
    for p in compile_rules(BAD_RULE, "bad"):
        mem.add(p)
    mem.save(tmp)
    mem = ProceduralMemory.load(tmp)
    call = ModelCaller(backend, TokenLedger(), RunLog(tmp / "logs"))
    crit = critique_family(call, "find a/an <object>", FAMILIES, mem, call.log)
    return {"critique": crit, "memory": mem}


SCENARIOS = {"oracle_remembered": oracle_remembered,
             "cycle_broken": cycle_broken, "critic_verdicts": critic_verdicts}


def main() -> None:
    import dataclasses

    from cogagent.backends import load_backend

    from cogagent.learn.decide import PAPERS_WAY

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--model", default="qwen2.5-coder-1.5b")
    ap.add_argument("names", nargs="*", default=list(SCENARIOS))
    args = ap.parse_args()
    DATA.mkdir(parents=True, exist_ok=True)
    for name in args.names:
        rec = DATA / f"{name}.jsonl"
        rec.unlink(missing_ok=True)
        tmp = Path("/tmp") / f"cogagent-scenario-{name}"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        backend = load_backend(args.model, record_to=rec)
        backend.config = dataclasses.replace(backend.config, decide=PAPERS_WAY)  # as recorded
        out = SCENARIOS[name](backend, tmp)
        print(name, {k: v for k, v in out.items() if k not in ("memory", "log", "world")})


if __name__ == "__main__":
    main()
