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
    measured (benchmarks/RESULTS.md) on its default path (the model deciding: its
    config's [learn]), and on the look-ahead teacher's."""


PAPER_BOOTSTRAP_STEPS = 1400
"""The steps the paper's whole bootstrap took (GPT-4, its reproducibility checklist:
"the bootstrapping process contains multiple steps (~1400 steps)"), its one number."""

BUDGETS = {
    "quick": Budget(1, 4, 1, "not measured on the default path (with the llm rule writer "
                    "and the critic: 51 min, 81 calls; --teacher lookahead: 47 s, 30 "
                    "calls)"),
    "default": Budget(6, 60, DEFAULT_MAX_REVISIONS,
                      "10-17 min, measured on partly shared cores (111-156 model calls; "
                      "its sets solve 38 / 45, 22 / 45 and 30 / 45 of the testing kitchen "
                      "on seeds 0-2; "
                      "--teacher lookahead: 2 min 42 s, 30 calls)"),
    "paper": Budget(10, 150, DEFAULT_MAX_REVISIONS,
                    "not run on the default path (about 2.5 times the default's steps; "
                    "--teacher lookahead: 4 min 51 s, 30 calls)"),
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
