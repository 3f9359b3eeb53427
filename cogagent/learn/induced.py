"""An induced rule's record as `induced.json` keeps it (its action's terms, the decisions
it must agree with, its conditions), and what a decision did to the rules (an Event)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from .shapes import Term


@dataclass
class InducedRule:
    name: str
    family: str
    key: str
    terms: list[Term]
    support: list[str]
    """Keys of the decisions whose option this rule must give."""
    features: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "family": self.family, "key": self.key,
                "terms": [[t.kind, t.value] for t in self.terms], "support": self.support,
                "features": self.features}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> InducedRule:
        return cls(str(d["name"]), str(d["family"]), str(d["key"]),
                   [Term(str(k), str(v)) for k, v in d["terms"]],
                   [str(s) for s in d["support"]], [str(f) for f in d["features"]])


@dataclass
class Event:
    kind: str
    """'learned', 'generalised', 'specialised', 'removed', 'rejected', or 'unfitted' (a
    rule left with fewer decisions that no conjunction fits again: kept as it was)."""
    rule: str
    family: str
    detail: str = ""
    text: str = ""


__all__ = ["Event", "InducedRule"]
