"""Named bootstrap budgets (`cogagent bootstrap --budget NAME`), with the wall time each
was measured to take on the default model, so a user knows before starting whether a run
takes an hour or days. Explicit --max-attempts/--max-steps/--max-revisions override."""

from __future__ import annotations

from dataclasses import dataclass

from .rulegen import DEFAULT_MAX_REVISIONS


@dataclass(frozen=True)
class Budget:
    max_attempts: int
    max_steps: int
    max_revisions: int
    measured: str
    """Wall time of the whole default curriculum on qwen2.5-coder-1.5b, 2 CPU cores, as
    measured (benchmarks/RESULTS.md) on its default path (the look-ahead: its config's
    [learn]), and what is known of the paper's path."""


PAPER_BOOTSTRAP_STEPS = 1400
"""The steps the paper's whole bootstrap took (GPT-4, its reproducibility checklist:
"the bootstrapping process contains multiple steps (~1400 steps)"), its one number."""

BUDGETS = {
    "quick": Budget(1, 4, 1, "47 s, measured (30 model calls; its 11 rules solve none of the "
                    "protocol; the paper's path, --decider model: 51 min, 81 calls)"),
    "default": Budget(6, 60, DEFAULT_MAX_REVISIONS,
                      "2 min 42 s, measured (30 model calls: the shipped bootstrapped set; "
                      "the paper's path, --decider model: days, its first 60-step "
                      "episode reached step 24 in 55 min)"),
    "paper": Budget(10, 150, DEFAULT_MAX_REVISIONS,
                    "4 min 51 s, measured (30 model calls; the paper's path, --decider "
                    "model, not run: at its 2.3 min a step the paper's ~1400 steps would "
                    "take about 2 days, the cap at most 12 days)"),
}
"""`paper` follows the paper as far as it says: each family is attempted again until an
instance runs on the rules alone (every budget stops there), with no attempt or step limit
named; an attempt gets the evaluation's 150 steps (`cogagent eval --max-steps`), and the
10 attempts let one family alone run as many steps as the paper's whole bootstrap
(10 x 150 >= PAPER_BOOTSTRAP_STEPS) before the cap ends a run that never converges. The
paper revises a rule that fails its replay without saying how often: the default 2."""
DEFAULT_BUDGET = "default"


def budget_help() -> str:
    def n(k: int, what: str) -> str:
        return f"{k} {what}{'s' * (k != 1)}"

    return "; ".join(f"{name}: {n(b.max_attempts, 'attempt')} of {n(b.max_steps, 'step')}, "
                     f"{n(b.max_revisions, 'revision')}, {b.measured}"
                     for name, b in BUDGETS.items())
