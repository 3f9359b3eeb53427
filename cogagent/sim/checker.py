"""Check an adapter against the Environment contract, the way every adapter is tested.

    check_env(KitchenSim(), "test_kitchen")

It resets twice with one seed (the same world both times), walks a few steps through the
legal actions, and at each step checks what the agent is shown: only what the robot
perceives, nothing inside a closed receptacle, never the ground truth the goal checkers
read. A broken rule raises EnvCheckError naming it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from .actions import ActionParseError, parse_action
from .types import Environment, Observation, StepResult
from .world_state import WorldState

NOT_AN_ACTION = "fly to the moon"


class EnvCheckError(AssertionError):
    """The adapter breaks the Environment contract; the message says where."""


def _require(ok: bool, what: str) -> None:
    if not ok:
        raise EnvCheckError(what)


def _holds_ground_truth(value: Any) -> bool:
    """Whether a WorldState is anywhere inside what the agent is handed."""
    if isinstance(value, WorldState):
        return True
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return any(_holds_ground_truth(getattr(value, f.name))
                   for f in dataclasses.fields(value))
    if isinstance(value, dict):
        return any(_holds_ground_truth(v) for v in value.values())
    if isinstance(value, (list, tuple, set, frozenset)):
        return any(_holds_ground_truth(v) for v in value)
    return False


def check_observation(env: Environment, obs: Observation, where: str) -> None:
    """What the agent is shown agrees with what the robot perceives, and no more."""
    _require(isinstance(obs, Observation), f"{where}: not an Observation: {obs!r}")
    _require(not _holds_ground_truth(obs), f"{where}: the observation holds a WorldState")
    truth = env.world_state()
    shown = {o.id for o in obs.objects}
    _require(shown == set(truth.visible),
             f"{where}: objects shown {sorted(shown)} are not those perceived "
             f"{sorted(truth.visible)}")
    _require(obs.gripper == truth.gripper, f"{where}: gripper {obs.gripper!r} is not "
             f"{truth.gripper!r}")
    _require({r.id for r in obs.receptacles} == set(truth.receptacles),
             f"{where}: the receptacles shown are not the world's")
    for r in obs.receptacles:
        if r.is_open is False:
            _require(not r.contents, f"{where}: closed {r.id} shows its contents")
            inside = sorted(o for o in shown if truth.top(o) == r.id)
            _require(not inside, f"{where}: {inside} shown inside closed {r.id}")
        if not r.visible:
            _require(r.is_open is None and r.contents is None,
                     f"{where}: {r.id} is out of sight but its state is shown")


def check_step(env: Environment, result: StepResult, action: str) -> None:
    """A step answers with a StepResult whose error is stated exactly when it failed."""
    _require(isinstance(result, StepResult), f"{action!r}: not a StepResult")
    _require(isinstance(result.success, bool), f"{action!r}: success is not a bool")
    if result.success:
        _require(result.error == "", f"{action!r} succeeded with an error {result.error!r}")
    else:
        _require(bool(result.error.strip()), f"{action!r} failed without saying why")
    _require(not _holds_ground_truth(result.info), f"{action!r}: info holds a WorldState")
    check_observation(env, result.observation, action)


def check_env(env: Environment, scene: str, *, seed: int = 0, steps: int = 12) -> None:
    """Raise EnvCheckError where `env` breaks the contract (see the module doc)."""
    first = env.reset(scene, seed)
    start = env.start_state
    _require(isinstance(start, WorldState), "reset left no start_state")
    _require(env.world_state() == start, "world_state() after reset is not start_state")
    check_observation(env, first, "reset")
    again = env.reset(scene, seed)
    _require(again == first and env.start_state == start,
             f"reset({scene!r}, {seed}) twice gave two worlds")
    try:
        env.reset(scene, seed, options={"no_such_option": 1})
    except ValueError:
        pass
    else:
        raise EnvCheckError("an unknown reset option was accepted")
    env.reset(scene, seed)
    before = env.world_state()
    wrong = env.step(NOT_AN_ACTION)
    check_step(env, wrong, NOT_AN_ACTION)
    _require(not wrong.success and env.world_state() == before,
             f"{NOT_AN_ACTION!r} did something")
    for i in range(steps):
        legal = env.legal_actions()
        _require(isinstance(legal, list) and bool(legal), f"step {i}: no legal action")
        for a in legal:
            try:
                parse_action(a)
            except ActionParseError as e:
                raise EnvCheckError(f"step {i}: legal action {a!r} does not parse: {e}") from None
        action = legal[(i * 7) % len(legal)]  # a walk that opens, takes and moves
        result = env.step(action)
        check_step(env, result, action)
        if result.done:
            break
    env.close()
    env.close()  # twice is harmless
    with env as entered:
        _require(entered is env, "`with env` does not give the environment")


__all__ = ["EnvCheckError", "check_env", "check_observation", "check_step"]
