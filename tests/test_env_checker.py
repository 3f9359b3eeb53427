"""Every adapter passes the one Environment checker: the kitchen, TextWorld on a
generated game, AI2THOR over the fake controller."""

from __future__ import annotations

import pytest

from cogagent.envs import open_env
from cogagent.sim.checker import EnvCheckError, check_env
from cogagent.sim.kitchen import KitchenSim


def _textworld(tmp_path):
    pytest.importorskip("textworld")
    from cogagent.sim.tw_games import make_game

    game = make_game("--recipe 3 --take 3 --open --cut --go 1", 1, tmp_path)
    return open_env("textworld"), str(game)


def _ai2thor(tmp_path):
    pytest.importorskip("ai2thor.server")
    from fake_thor import factory

    return open_env("ai2thor", controller_factory=factory()), "FloorPlan1"


ADAPTERS = {
    "kitchen": lambda tmp_path: (open_env("kitchen"), "test_kitchen"),
    "textworld": _textworld,
    "ai2thor": _ai2thor,
}


@pytest.mark.parametrize("kind", ADAPTERS)
def test_every_adapter_keeps_the_environment_contract(kind, tmp_path):
    env, scene = ADAPTERS[kind](tmp_path)
    check_env(env, scene, seed=3, steps=25)


def test_the_checker_catches_an_adapter_that_shows_a_closed_fridge_inside():
    class Leaky(KitchenSim):
        def _obj_visible(self, oid):
            return bool(self._objs[oid].parent)  # everything, wherever it lies

    with pytest.raises(EnvCheckError, match="closed|shown"):
        check_env(Leaky(), "test_kitchen")


def test_the_checker_catches_an_adapter_that_fails_without_saying_why():
    from cogagent.sim.types import StepResult

    class Mute(KitchenSim):
        def step(self, action):
            r = super().step(action)
            return StepResult(r.observation, r.success, "")

    with pytest.raises(EnvCheckError, match="without saying why"):
        check_env(Mute(), "test_kitchen")
