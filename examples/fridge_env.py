"""A whole environment adapter (README, "Bootstrapping in any environment"): a mug on a
countertop and a bottle in a closed fridge, three metres apart. `cogagent bootstrap --env
fridge_env:FridgeWorld` learns in it (with examples/ on PYTHONPATH), and `cogagent run` and
`eval` with the same --env work in it, as the tests do."""

from cogagent.sim import types as sim
from cogagent.sim.actions import same_motor_action
from cogagent.sim.world_state import WorldState

PLACES = {"CounterTop_1": 0.0, "Fridge_1": 3.0}  # receptacle id -> x position (metres)
START = {"Mug_1": "CounterTop_1", "Bottle_1": "Fridge_1"}  # object id -> where it lies


class FridgeWorld(sim.Environment):
    def reset(self, scene, seed=None, *, options=None):
        self.reset_options(options)  # it takes none
        self.at, self.opened, self.parent = None, set(), dict(START)
        self.start_state = self.world_state()
        return self.observe()

    def seen(self, r):  # things are seen from in front of their place, not in a shut fridge
        return r == sim.GRIPPER or r == self.at and (r != "Fridge_1" or r in self.opened)

    def world_state(self):
        held = [o for o, p in self.parent.items() if p == sim.GRIPPER]
        return WorldState({r: r[:-2] for r in PLACES},
                          {o: (o[:-2], p, False) for o, p in self.parent.items()},
                          held[0] if held else None,
                          frozenset(o for o, p in self.parent.items() if self.seen(p)),
                          location=self.at, open=frozenset(self.opened))

    def observe(self):
        x, ws = PLACES.get(self.at, 0.0), self.world_state()
        recs = tuple(sim.ReceptacleView(
            r, r[:-2], (px, 0.9, 0.0), abs(px - x), r == "Fridge_1", r == self.at,
            (r in self.opened if r == "Fridge_1" else None) if r == self.at else None,
            tuple(o for o, p in self.parent.items() if p == r) if self.seen(r) else None)
            for r, px in PLACES.items())
        objs = tuple(sim.ObjectView(o, o[:-2], self.parent[o], pickupable=True,
                                    receptacle=o == "Mug_1") for o in sorted(ws.visible))
        return sim.Observation(self.at, (x, 0.0, 0.0), ws.gripper, recs, objs)

    def _moves(self):  # every action possible now, and what it does
        moves = {f"move to {r}": (lambda r=r: setattr(self, "at", r)) for r in PLACES}
        if self.at == "Fridge_1":
            verb = "close" if self.at in self.opened else "open"
            moves[f"{verb} Fridge_1"] = lambda: self.opened.symmetric_difference_update({
                "Fridge_1"})
        held = self.world_state().gripper
        for o in [] if held else sorted(self.world_state().visible):
            moves[f"pick up {o}"] = lambda o=o: self.parent.__setitem__(o, sim.GRIPPER)
        if held and self.at and self.seen(self.at):
            moves[f"put {held} in/on {self.at}"] = lambda: self.parent.__setitem__(
                held, self.at)
        return moves

    def legal_actions(self):
        return list(self._moves())

    def step(self, action):  # `put X on Y` or `in Y` is `put X in/on Y` (as rules write it)
        do = next((f for a, f in self._moves().items() if same_motor_action(a, action)), None)
        if do is not None:
            do()
        return sim.StepResult(self.observe(), do is not None,
                              "" if do else f"{action!r} is not possible now")
