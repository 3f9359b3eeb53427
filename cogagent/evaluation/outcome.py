"""One evaluation episode's scored outcome, typed: what `execute` writes as the episode's
`.json` and what the statistics and reports read back.

The file keeps the flat keys it has always had (`llm_calls`, `prompt_tokens`, ...), so
results written before this type existed still load.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from ..usage import Usage
from .protocol import EpisodeSpec


@dataclass
class EpisodeOutcome:
    spec: EpisodeSpec
    ended_by: str
    """As EpisodeResult.ended_by, or 'error' for an episode that crashed."""
    steps: int = 0
    usage: Usage = Usage()
    seconds: float = 0.0
    cost: float = 0.0
    success: bool | None = False
    """The score (sim.goals.score_episode); None where nothing can judge the task."""
    achieved: int = 0
    units: int = 1
    scored_by: str = ""
    agent_success: bool | None = None
    """What run_episode said, before the evaluation's own scoring."""
    detail: str = ""
    model: str = "none"
    config: str = ""
    """The settings' fingerprint (EvalSettings.fingerprint)."""
    trace: str = ""
    ledger: str = ""
    traceback: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    """Keys of a record this type does not name, kept as they were."""

    _SCALARS = ("ended_by", "steps", "seconds", "cost", "success", "achieved", "units",
                "scored_by", "agent_success", "detail", "model", "config", "trace",
                "ledger", "traceback")

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {**self.spec.to_dict(), "model": self.model,
                             "config": self.config, "trace": self.trace,
                             "ledger": self.ledger, "ended_by": self.ended_by,
                             "steps": self.steps, **self.usage.to_record(),
                             "seconds": self.seconds, "cost": self.cost,
                             "agent_success": self.agent_success, "detail": self.detail,
                             "success": self.success, "achieved": self.achieved,
                             "units": self.units, "scored_by": self.scored_by,
                             **self.extra}
        if self.traceback:
            d["traceback"] = self.traceback
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EpisodeOutcome:
        spec_keys = {f.name for f in fields(EpisodeSpec)}
        spec = EpisodeSpec(**{k: v for k, v in d.items() if k in spec_keys})
        known = spec_keys | set(cls._SCALARS) | {"key", *Usage().to_record()}
        given = {k: d[k] for k in cls._SCALARS if d.get(k) is not None}
        given.setdefault("ended_by", "?")
        given.setdefault("achieved", int(bool(d.get("success"))))  # a record of one unit
        if "success" in d:
            given["success"] = d["success"]  # None is a verdict: nothing could judge
        return cls(spec=spec, usage=Usage.from_record(d), **given,
                   extra={k: v for k, v in d.items() if k not in known})


__all__ = ["EpisodeOutcome"]
