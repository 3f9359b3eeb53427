"""The one place the learner changes procedural memory.

Rule writers (induction, the model's two steps), goal rules and the critic all add,
replace and remove rules through MemoryEdits, so that every change is persisted the
same way (the rule file and utilities.json at once) and carries its provenance: who
wrote the rule, from which decisions, decided by whom.
"""

from __future__ import annotations

from typing import Any

from ..productions.base import Production
from ..productions.memory import ProceduralMemory


class MemoryEdits:
    def __init__(self, memory: ProceduralMemory):
        self.memory = memory

    def add(self, p: Production, provenance: dict[str, Any]) -> None:
        """A new rule, saved, with where it came from."""
        p.provenance = dict(provenance)
        self.memory.add(p)
        self.memory.save_rule(p)

    def replace(self, p: Production, provenance: dict[str, Any]) -> None:
        """`p` in place of the rule of its name (its utility and count carried over)."""
        old = self.memory.productions.get(p.name)
        if old is not None:
            p.utility, p.count = old.utility, old.count
            self.memory.remove(p.name)
        self.add(p, provenance)

    def remove(self, name: str) -> Production | None:
        """Take the rule out (its file deleted); None where there is none of that name."""
        if name not in self.memory.productions:
            return None
        return self.memory.remove(name)


__all__ = ["MemoryEdits"]
