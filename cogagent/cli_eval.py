"""CLI for evaluation: `cogagent eval` runs the paper's protocol, `cogagent report` renders a
bootstrap or evaluation directory as one HTML page."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from .cli_common import USER_ENV_HELP, allow_python_option, rules_option
from .terminal import MAX_MESSAGE_CHARS, safe
from .usage import Usage

MAX_TRIALS = 1000
"""The most shuffles per target: the paper's protocol is 3, and every episode is listed
before the first runs (100,000,000 trials ran out of memory listing them)."""


def _split(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def _progress(i: int, n: int, rec: dict, resumed: bool) -> None:
    toks = Usage.from_record(rec).tokens
    verdict = "error" if rec.get("ended_by") == "error" else \
        "success" if rec.get("success") else "failure"
    units = f" {rec.get('achieved')}/{rec.get('units')}" if rec.get("units", 1) != 1 else ""
    seed = "" if rec.get("seed") is None else f", seed {rec['seed']}"
    line = (f"[{i:>{len(str(n))}}/{n}] {rec['agent']:<12} {rec['task']} (trial {rec['trial']}"
            f"{seed}): {verdict}{units}, ended by {rec.get('ended_by')}, {rec.get('steps')} "
            f"steps, {toks} tokens, {float(rec.get('seconds', 0)):.2f}s"
            + (" (already done)" if resumed else ""))
    if rec.get("ended_by") == "error":
        line += f"\n      {rec.get('detail')}"
    click.echo("\n".join(safe(part, MAX_MESSAGE_CHARS) for part in line.split("\n")), err=True)


def text_table(header: list[str], rows: list[list[str]]) -> str:
    """Columns padded to their widest cell under a header row, for a terminal."""
    cells = [header, *[[str(c) for c in r] for r in rows]]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
                     for r in cells)


@click.command("eval")
@rules_option
@click.option("--model", default=None,
              help="Model id or config file (see `cogagent models`). Needed by the "
                   "action-only agent; without it the bootstrapped agent runs on rules alone.")
@click.option("--replay", default=None,
              help="Serve completions from this recording (a JSONL file, or a folder written "
                   "by --record) instead of running --model.")
@click.option("--record", is_flag=True,
              help="Record every completion under OUT/recordings/, a file an episode "
              "(replayable with --replay OUT/recordings).")
@click.option("--scene", default=None,
              help="Kitchen name or file (kitchen), AI2THOR scene (ai2thor), or what your "
              "adapter's reset takes [default: test_kitchen; \"\" for your adapter].")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Output folder; an interrupted evaluation resumes from it.")
@click.option("--agents", default=None,
              help="Comma-separated agents [default: bootstrapped,action-only with --model, "
                   "else bootstrapped].")
@click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
              help="Episodes run in this many processes (results do not depend on it).")
@click.option("--executor", type=click.Choice(["process", "ray"]), default="process",
              show_default=True, help="Where episodes run: worker processes on this machine, "
              "or Ray tasks (extra ray): a local Ray of --workers CPUs, or the cluster at "
              "--address (then --out must be on a filesystem every node sees).")
@click.option("--address", default=None,
              help="A Ray cluster's address (ray://HOST:10001 or HOST:6379), with --executor "
              "ray [default: start a local Ray].")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Base seed: trial t of every target uses shuffle seed SEED+t.")
@click.option("--env", "env_kind", default="kitchen", show_default=True,
              help="The simulator: kitchen (embedded), textworld (with --games), ai2thor, "
              + USER_ENV_HELP + " An adapter's tasks are filled from its world as in "
              "AI2THOR: the objects its world_state() holds after reset(--scene).")
@click.option("--games", type=click.Path(file_okay=False), default=None,
              help="Folder of TextWorld games (--env textworld); every game's valid tasks.")
@click.option("--tasks", default=None,
              help="Comma-separated families to run: find, slice, clear (and place on "
                   "TextWorld) [default: all of the protocol].")
@click.option("--trials", type=click.IntRange(min=1, max=MAX_TRIALS), default=3,
              show_default=True,
              help="Shuffles per target (kitchen). The paper's protocol is 3.")
@click.option("--max-steps", type=click.IntRange(min=1), default=150, show_default=True)
@click.option("--learn", default=None, type=click.Path(file_okay=False),
              help="Learn while working (needs --model; one worker): the episodes run in "
              "order and the model's decisions are chunked into this folder's rules, which "
              "the next episode uses. A new folder starts as a copy of --rules (empty "
              "without it); an existing one goes on from itself. results.json then lists "
              "each episode's model calls and tokens (`learning`).")
@allow_python_option
@click.option("--json", "as_json", is_flag=True, help="Print results.json to standard output.")
def eval_cmd(rules: str | None, model: str | None, replay: str | None, record: bool,
             scene: str | None, out_dir: str, agents: str | None, workers: int, executor: str,
             address: str | None, seed: int,
             env_kind: str, games: str | None, tasks: str | None, trials: int, max_steps: int,
             learn: str | None, allow_python: bool, as_json: bool) -> None:
    """Run the paper's evaluation protocol and write results, traces, ledgers and plots.

    Kitchen protocol: find 5 targets (one absent: the right ending is quit) x TRIALS
    shuffles, slice 5 sliceable objects x TRIALS shuffles, clear the countertops TRIALS
    times with 5 objects on them (success per object relocated). In AI2THOR and your own
    adapter the targets are the types of the objects the scene's reset makes, and the
    countertops hold what it puts there; on TextWorld every game's valid tasks. Writes
    OUT/results.json, OUT/results.md, OUT/success.png, OUT/tokens.png and OUT/episodes/ (with
    --learn also OUT/learning.png, the learning curve: model tokens and success per
    episode). Exits with 1 when an episode ended in an error (the results are written all
    the same)."""
    from . import api
    from .backends import BackendError
    from .evaluation.api import EvalError, EvalUsageError
    from .evaluation.report import HEADER, table_rows

    out = Path(out_dir)
    errors = 0

    def progress(i: int, n: int, rec: dict, resumed: bool) -> None:
        nonlocal errors
        errors += rec.get("ended_by") == "error"
        _progress(i, n, rec, resumed)

    try:
        results = api.evaluate(
            out, rules=rules, model=model, replay=replay, record=record, scene=scene,
            agents=None if agents is None else _split(agents), workers=workers,
            executor=executor, address=address, seed=seed,
            env=env_kind, games=games, tasks=None if tasks is None else _split(tasks),
            trials=trials, max_steps=max_steps, allow_python=allow_python, learn=learn,
            progress=progress, log=lambda m: click.echo(safe(m), err=True)).to_dict()
    except EvalUsageError as e:
        raise click.UsageError(str(e)) from None
    except EvalError as e:
        raise click.ClickException(str(e)) from None
    except BackendError as e:  # the model could not be loaded or served at all
        raise click.ClickException(f"{type(e).__name__}: {e}") from None
    except KeyboardInterrupt:
        click.echo(f"interrupted: finished episodes are kept in {out}/episodes; run the "
                   "same command again to resume", err=True)
        sys.exit(130)
    click.echo(safe(f"wrote {out / 'results.json'}, {out / 'results.md'}"), err=True)
    if results.get("learning"):
        from .evaluation.report import LEARNING_PNG, learning_entries, learning_summary

        curve = learning_entries(results["learning"], out / "results.json")
        png = out / LEARNING_PNG
        click.echo(safe(f"learning curve: {learning_summary(curve)}"
                        + (f" Plotted in {png}." if png.is_file() else "")), err=True)
    if as_json:
        click.echo(json.dumps(results, indent=2, sort_keys=True))
    else:
        click.echo(text_table(HEADER, table_rows(results)))
    if errors:  # the results are written, but they do not measure what was asked
        raise click.ClickException(
            f"{errors} of {results.get('episodes', errors)} episodes ended in an error "
            f"(their records in {out / 'episodes'} say why); run the same command again "
            "to rerun them")


@click.command("report")
@click.argument("directory", type=click.Path(exists=True, file_okay=False))
def report(directory: str) -> None:
    """Render a bootstrap or evaluation DIRECTORY as one self-contained HTML page
    (DIRECTORY/report.html): tokens per curriculum task, the rules as decision trees,
    the results table and plots; for a run that learned while working (an `eval --learn`
    folder, or a `--learn` folder itself) the learning curve, model tokens and success per
    episode, also written to DIRECTORY/learning.png."""
    from .evaluation.report import write_report

    try:
        path = write_report(directory)
    except FileNotFoundError as e:
        raise click.ClickException(str(e)) from None
    click.echo(str(path))
