"""CLI for practice: learn a rule set's utilities over the curriculum, with no model."""

from __future__ import annotations

import json
from collections import Counter

import click

from .cli_common import rules_option
from .terminal import safe


@click.command()
@rules_option
@click.option("--out", required=True, help="The rules folder to write: the rules as they "
              "are, and utilities.json as learned.")
@click.option("--scene", default="train_kitchen", show_default=True,
              help="The kitchen to practise in (not the one evaluated in).")
@click.option("--attempts", type=click.IntRange(min=1), default=10, show_default=True,
              help="Task instances per curriculum family.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--max-steps", type=click.IntRange(min=1), default=150, show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON summary.")
def practice(rules: str | None, out: str, scene: str, attempts: int, seed: int,
             max_steps: int, as_json: bool) -> None:
    """Learn the utilities of the rules in --rules by running the curriculum in the
    training kitchen (shuffled as the protocol shuffles: nested objects, twins), with no
    model: the rules on the shortest path to each `done` are rewarded (the paper's
    utility learning). The rules themselves are copied unchanged."""
    from .evaluation.protocol import KITCHEN_SHUFFLE
    from .learn.practice import practice as run_practice

    try:
        eps = run_practice(rules, out, scene=scene, attempts=attempts, seed=seed,
                           max_steps=max_steps, options=KITCHEN_SHUFFLE)
    except (FileNotFoundError, ValueError) as e:
        raise click.ClickException(str(e)) from None
    ended = dict(sorted(Counter(e.ended_by for e in eps).items()))
    summary = {"out": out, "episodes": len(eps), "steps": sum(e.steps for e in eps),
               "ended_by": ended}
    if as_json:
        click.echo(json.dumps(summary))
    else:
        click.echo(safe(f"{len(eps)} episodes ({', '.join(f'{k} {v}' for k, v in ended.items())}"
                        f"), {summary['steps']} steps; utilities in {out}/utilities.json"))
