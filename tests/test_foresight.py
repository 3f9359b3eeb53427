"""The agent's own one-step look-ahead (learn.foresight): a move after which the task's
goal rule holds by what the robot knows is taken without asking the model; nothing the
robot has not seen predicts anything."""

from learn_helpers import PAPER_CURRICULUM, _caller

from cogagent.engine.agent import Agent, DecisionRequest
from cogagent.learn.curriculum import load_descriptions
from cogagent.learn.deciders import ModelDecider
from cogagent.learn.foresight import AGENT, reaching_moves
from cogagent.productions.memory import ProceduralMemory
from cogagent.productions.rule_lang import compile_rules
from cogagent.sim.kitchen import KitchenSim

FIND_GOAL = ('RULE find_goal\nFAMILY "find a/an <object>"\nIF is_a(<o>, <object>)\n'
             "AND in_gripper_or_view(<o>)\nTHEN special action: 'done'\n")


def seen_then_left():
    """An agent that has seen a thing on a countertop and walked on to a place from
    which it is out of view; the find goal rule is the agent's (provenance goal)."""
    (goal,) = compile_rules(FIND_GOAL)
    goal.provenance = {"source": "goal"}
    env = KitchenSim()
    agent = Agent(ProceduralMemory([goal]))
    k = agent.env_knowledge
    k.update(env.reset("train_kitchen"))
    counters = sorted(r for r in k.receptacles if r.startswith("CounterTop"))
    for c in counters:
        k.update(env.step(f"move to {c}").observation)
        if k.receptacles[c].contents:
            break
    thing = sorted(k.receptacles[c].contents)[0]
    far = max(k.receptacles, key=k.distance_to)
    k.update(env.step(f"move to {far}").observation)
    assert not k.objects[thing].visible
    task = f"find a/an {k.objects[thing].type.lower()}"
    agent.stack.push(task, agent.state())
    return env, agent, c, thing, task


def test_a_move_to_where_the_robot_saw_the_thing_reaches_the_find_goal():
    env, agent, place, thing, task = seen_then_left()
    request = DecisionRequest(agent.situation(), agent.options(env), [], "no_rule", agent)
    moves = reaching_moves(request, agent.memory.achieved)
    assert f"motor action: move to {place}" in moves
    k = agent.env_knowledge
    assert all(any(k.objects[o].type == k.objects[thing].type
                   for o in k.receptacles[m.split("move to ")[1]].contents) for m in moves)
    assert not k.objects[thing].visible  # the prediction is a copy
    assert k.after_move(place).objects[thing].visible
    # a thing the robot has not seen is found by searching: nothing predicts it
    other = DecisionRequest(agent.situation(), agent.options(env), [], "no_rule", agent)
    other.situation.task = "find a/an unicorn"
    assert reaching_moves(other, agent.memory.achieved) == []


def test_the_model_decider_takes_that_move_without_a_model_call():
    env, agent, place, _thing, _task = seen_then_left()
    call, backend = _caller([])  # any model call would fail: no reply scripted
    decider = ModelDecider(call, PAPER_CURRICULUM, descriptions=load_descriptions(),
                           achieved=agent.memory.achieved, foresight=True)
    request = DecisionRequest(agent.situation(), agent.options(env), [], "no_rule", agent)
    answer = decider.decide(request)
    assert answer.by == AGENT and answer.option in reaching_moves(request,
                                                                  agent.memory.achieved)
    assert f"motor action: move to {place}" in answer.acceptable
    assert backend.prompts == []  # the model was not asked
