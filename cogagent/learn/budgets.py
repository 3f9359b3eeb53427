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
    measured (benchmarks/RESULTS.md), or what is known of it."""


PAPER_BOOTSTRAP_STEPS = 1400
"""The steps the paper's whole bootstrap took (GPT-4, its reproducibility checklist:
"the bootstrapping process contains multiple steps (~1400 steps)"), its one number."""

BUDGETS = {
    "quick": Budget(1, 4, 1, "51 min, measured (81 model calls; the shipped bootstrapped "
                    "rule set, examples/rules/bootstrapped/README.md)"),
    "default": Budget(6, 60, DEFAULT_MAX_REVISIONS,
                      "not measured to its end: its first 60-step episode reached step "
                      "24 in 55 min (about 2.3 h an episode, up to 30 episodes: days)"),
    "paper": Budget(10, 150, DEFAULT_MAX_REVISIONS,
                    "not run to its end here (not started): at the 2.3 min a step the "
                    "default budget measured, the paper's ~1400 steps would take about 2 "
                    "days, and the cap (10 x 150 steps for each of the 5 families) at "
                    "most 12 days"),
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
