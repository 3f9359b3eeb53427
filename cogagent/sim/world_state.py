"""Ground truth snapshots, for goal checkers only (the agent never sees these)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class WorldState:
    receptacles: dict[str, str]
    """receptacle id -> type"""
    objects: dict[str, tuple[str, str, bool]]
    """object id -> (type, parent id, is_sliced)"""
    gripper: str | None
    visible: frozenset[str]
    """object ids the robot perceives now"""
    lost: bool = False
    """The environment itself ended the episode as lost (a TextWorld game): scored as a
    failure whatever the goal says."""
    location: str | None = None
    """The receptacle the robot stands in front of (None: nowhere, or not reported)."""
    open: frozenset[str] | None = None
    """The openable receptacles that are open; None where the environment does not say
    (then exploring cannot be judged)."""

    def type_of(self, ident: str) -> str:
        if ident in self.receptacles:
            return self.receptacles[ident]
        return self.objects[ident][0]

    def top(self, ident: str) -> str:
        """The large receptacle (or gripper) an object ultimately lies in: an apple on a
        plate on a countertop is on that countertop."""
        parent = self.objects[ident][1]
        seen = {ident}
        while parent in self.objects and parent not in seen:
            seen.add(parent)
            parent = self.objects[parent][1]
        return parent
