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


def test_the_kitchen_copies_itself_and_the_process_backed_adapters_say_they_cannot():
    """The look-ahead simulates options on copies: the kitchen declares `copy`; TextWorld
    and AI2THOR, whose worlds live in another process, refuse it in one line."""
    from cogagent.learn.lookahead import LookAhead
    from cogagent.sim.textworld_env import TextWorldEnv
    from cogagent.sim.thor import ThorEnv
    from cogagent.sim.types import CopyUnsupported

    kitchen = open_env("kitchen")
    kitchen.reset("test_kitchen", seed=1)
    twin = kitchen.copy()
    twin.step(twin.legal_actions()[0])
    assert kitchen.world_state() == kitchen.start_state != twin.world_state()
    assert twin.scene is kitchen.scene  # the data file, which no step changes, is shared
    for env in (TextWorldEnv(), ThorEnv(controller_factory=lambda **kw: None)):
        assert not env.copyable
        with pytest.raises(CopyUnsupported, match="process"):
            env.copy()
        with pytest.raises(CopyUnsupported, match=f"look-ahead.*{type(env).__name__} cannot"):
            LookAhead(env, {}.get, [])


def test_an_unknown_reset_option_is_refused_by_the_base_class():
    with pytest.raises(ValueError, match="unknown reset option 'nope'; this environment takes "
                                         "countertop_objects, twins, nesting"):
        open_env("kitchen").reset("test_kitchen", options={"nope": 1})
