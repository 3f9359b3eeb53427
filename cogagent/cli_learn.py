"""CLI for the learner: `cogagent bootstrap`."""

from __future__ import annotations

import json
import sys

import click

from .backends import BOOTSTRAP_MODEL, BackendError
from .cli_common import DECIDE_HELP, USER_ENV_HELP
from .learn.budgets import BUDGETS, DEFAULT_BUDGET, budget_help
from .terminal import safe
from .usage import Usage


@click.command()
@click.option("--curriculum", "curriculum_file", default=None,
              help="A curriculum file (one task family per line); default: the paper's.")
@click.option("--env", "env_kind", default="kitchen", show_default=True,
              help="Where it learns: kitchen, textworld (with --games), ai2thor (with "
              "--scene), " + USER_ENV_HELP)
@click.option("--scene", default=None,
              help="The training scene: a kitchen's shipped name or .json file [default: "
              "train_kitchen], an AI2THOR scene (FloorPlan1), or what your adapter's reset "
              "takes [default: \"\"].")
@click.option("--games", type=click.Path(file_okay=False), default=None,
              help="--env textworld: the folder of TextWorld games whose valid tasks are "
              "the curriculum's instances.")
@click.option("--model", default=None,
              help=f"A model config id (see `cogagent models`) or a TOML path "
              f"[default: {BOOTSTRAP_MODEL}; none with --teacher].")
@click.option("--teacher", default=None,
              help="Who decides instead of the model: a rules folder or shipped set (e.g. "
              "handwritten), or `lookahead` (a search in copies of the training kitchen, "
              "which sees its hidden state, for each family's goal rule; the model ranks "
              "the goals): no tokens a step; tests the learner apart from the model's "
              "choices, and a set it taught says so.")
@click.option("--reward", type=click.Choice(["agent", "env"]), default=None,
              help="What tells training an episode reached its goal: `agent`, the agent's "
              "own done (the paper's), or `env`, the training kitchen's goal checker "
              "(environment reward; the summary says so) [default: agent].")
@click.option("--rule-writer", type=click.Choice(["llm", "induce"]), default=None,
              help="Who writes a rule from a decision: the model (the paper's two steps) or "
              "induction from the decisions [default: induce with --teacher, else the "
              "model config's [learn] rule_writer, else llm].")
@click.option("--goal-rules", type=click.Choice(["compare", "rank", "state", "none"]),
              default=None,
              help="Each family's done and quit rules from a goal condition the model gives "
              "once: `rank` scores the candidate goals the rule vocabulary offers by "
              "P(yes) to 'is the task achieved when ...?', `compare` then asks a close "
              "call again as one question among its candidates, `state` has the model write "
              "it; the model is then no longer offered done or quit for the family "
              "[default: compare with --rule-writer induce and a model deciding, else none].")
@click.option("--decider", type=click.Choice(["model", "lookahead"]), default=None,
              help="Who decides the steps: the model, or `lookahead`: a search in copies of "
              "the training kitchen for each family's goal rule, no tokens (needs goal "
              "rules from a model; the rule writer defaults to induce; the same as "
              "--teacher lookahead) [default: the model config's [learn] decider, else "
              "model].")
@click.option("--out", required=True, help="Output folder; an existing one is resumed.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--budget", type=click.Choice(list(BUDGETS)), default=DEFAULT_BUDGET,
              show_default=True, help="Named budgets (wall time of the whole curriculum on "
              f"the default model, 2 CPU cores): {budget_help()}.")
@click.option("--max-attempts", type=int, default=None,
              help="Attempts per task family before moving on (reported) [default: the "
              "budget's].")
@click.option("--max-steps", type=int, default=None,
              help="Steps per attempt [default: the budget's].")
@click.option("--settle", type=int, default=None,
              help="Attempts in a row that must end on the rules alone (no model decision) "
              "before a family counts as learned and its other attempts are skipped "
              "[default: 1].")
@click.option("--section-scale", type=float, default=None,
              help="Scale the length bound of every free-text reply section "
              "(default 0.5: small models write less).")
@click.option("--max-revisions", type=int, default=None,
              help="Revisions of a rule that fails its replay check before it is discarded "
              "[default: the budget's].")
@click.option("--critic/--no-critic", default=None,
              help="Run the critic after each family, or skip it [default: the model "
              "config's [learn] critic (off for qwen2.5-coder-1.5b), else on].")
@click.option("--foresight/--no-foresight", default=None,
              help="Where a move would end the task by what the robot knows and the "
              "family's goal rule, take it without asking the model (induce writer) "
              "[default: on].")
@click.option("--typed/--no-typed", "typed_arguments", default=None,
              help="A rule from the model's decisions keeps whether its things are of the "
              "types the task names; a decision on a thing of another type starts its own "
              "rule [default: on].")
@click.option("--typed-places/--no-typed-places", "typed_places", default=None,
              help="With --typed, a rule's receptacle also holds a thing of the type the "
              "task names, as far as the robot knows, or does not [default: off].")
@click.option("--record", default=None,
              help="Also record every model call to this JSONL file (for the replay backend).")
@click.option("--decide", default=None, help=DECIDE_HELP)
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def bootstrap(curriculum_file, env_kind, scene, games, model, teacher, reward, rule_writer,
              goal_rules, decider, out, seed, budget, max_attempts, max_steps, settle,
              section_scale,
              max_revisions, critic, foresight, typed_arguments, typed_places, record,
              decide, as_json) -> None:
    """Learn rules, utilities and world knowledge from a model over a curriculum.

    Progress goes to standard error: a line per attempt, model call, rule learned or
    discarded (with why), and the time left at most; on a terminal also a progress bar
    and a live line for the model call in progress (tokens so far, tokens/s).

    --env picks the environment and its task source: the kitchen's scene, TextWorld's
    games (--games), an AI2THOR scene, or your own adapter; a family the environment has
    nothing to pose on is reported as not posed. The look-ahead decider needs copies of
    the world, which TextWorld and AI2THOR cannot give: refused there."""
    from . import api
    from .learn.bootstrap import BootstrapError
    from .learn.progress import watch_for
    from .sim.scene_file import SceneError

    watch = watch_for(sys.stderr, lambda s: click.echo(s, err=True))
    try:
        summary = api.bootstrap(
            out, model=model, teacher=teacher, rule_writer=rule_writer, budget=budget,
            scene=scene, curriculum=curriculum_file, seed=seed, max_attempts=max_attempts,
            max_steps=max_steps, settle=settle, max_revisions=max_revisions,
            section_scale=section_scale, critic=critic, record=record,
            goal_rules=None if goal_rules is None else "" if goal_rules == "none" else goal_rules,
            decider=decider, decide=decide, reward=reward, env=env_kind, games=games,
            foresight=foresight, typed_arguments=typed_arguments,
            typed_places=typed_places, progress=watch.line,
            watch=watch).to_dict()
    except (BootstrapError, SceneError, BackendError) as e:
        raise click.ClickException(str(e)) from None
    except KeyboardInterrupt:
        watch.close()
        click.echo(f"interrupted; rerun the same command to resume {out}", err=True)
        sys.exit(130)
    finally:
        watch.close()
    if as_json:
        click.echo(json.dumps(summary))
    else:
        click.echo(safe(f"{summary['rules']} rules in {out}; {summary['episodes']} episodes, "
                        f"{summary['llm_calls']} LLM calls, "
                        f"{Usage.from_record(summary).tokens} tokens, "
                        f"{summary['seconds']} s of model time"))
        for fam, st in summary["families"].items():
            click.echo(safe(f"  {fam}: {st.get('result', '?')}"
                            + (f" ({st['why']})" if st.get("why") else "")))
        click.echo(f"decided by {summary['decider']}; reward: "
                   + ("the training kitchen's goal checker (environment reward)"
                      if summary["reward"] == "env" else "the agent's own done"))
