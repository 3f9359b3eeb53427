"""CLI for the agent: run one episode, show and explain rules."""

from __future__ import annotations

import json
import re
from collections import Counter

import click

from .cli_common import USER_ENV_HELP, allow_python_option, env_kind_of, rules_option
from .engine.episode import format_step
from .envs import UnknownEnvError, default_scene, env_class, open_env
from .productions.explain import provenance_label, to_dot, to_mermaid
from .productions.memory import ProceduralMemory
from .productions.rule_lang import RuleError
from .sim.scene_file import SceneError
from .terminal import safe


def _load_memory(rules: str | None) -> ProceduralMemory:
    """The rules of a rules folder (read-only) to show: Python rules are code, never run
    to be shown; a note says which were left out."""
    from .productions.memory import load_ruleset

    try:
        memory = load_ruleset(rules, python="skip")[0]
    except (FileNotFoundError, RuleError) as e:
        raise click.ClickException(str(e)) from None
    for f in memory.skipped_python:
        click.echo(f"note: {f} not loaded: Python rules are code, run only by `cogagent "
                   "run/eval` with --allow-python or the folder in the user's allow-python "
                   "file", err=True)
    return memory


def _env_class(kind: str) -> type:
    """envs.env_class with its errors (no such module or class, an optional simulator
    missing) as click errors."""
    try:
        return env_class(kind)
    except (ImportError, UnknownEnvError) as e:
        raise click.ClickException(f"--env {kind}: {e}") from None


def _open_env(kind: str):
    """envs.open_env with its errors (a missing optional simulator) as click errors."""
    from .sim.thor import ThorUnavailableError

    try:
        return open_env(kind)
    except (ImportError, ThorUnavailableError, UnknownEnvError) as e:
        raise click.ClickException(f"--env {kind}: {e}") from None


EXIT_NOT_SUCCEEDED = 3
"""`cogagent run`'s exit code when the episode did not succeed (1 and 2 are click's input
and usage errors), so that a script can tell a failed episode from a broken command."""


def succeeded(result) -> bool:
    """Whether `cogagent run` exits 0: the goal checker's yes; with no checker for the
    task (explore), the agent ending with done."""
    return bool(result.success) if result.success is not None else result.ended_by == "done"


ID_LIKE = re.compile(r"\b[A-Z][A-Za-z]*_[0-9A-Za-z]+\b")
"""What reads as a thing's id in a task (`Fridge_d90c928b`): ids differ between kitchens."""


def _unknown_ids(task: str, scene: str) -> list[str]:
    """The ids the task names that the embedded kitchen `scene` does not have (a task
    written for another kitchen never succeeds, and would only end with no_rule)."""
    from .sim.scene_file import load_scene

    try:
        kitchen = load_scene(scene)
    except SceneError:
        return []  # run_task reports a bad scene
    known = {r.id for r in kitchen.receptacles} | {o.id for o in kitchen.objects}
    return [t for t in ID_LIKE.findall(task) if t not in known]


@click.command()
@click.argument("task")
@click.option("--scene", default=None,
              help="A shipped kitchen name or a kitchen .json file (or an AI2THOR scene, or "
              "what your adapter's reset takes) [default: test_kitchen; \"\" for your "
              "adapter].")
@click.option("--env", "env_kind", default="kitchen", show_default=True,
              help="The simulator: kitchen (embedded), textworld (with --game), ai2thor, "
              + USER_ENV_HELP)
@click.option("--game", default=None, help="A TextWorld game file (with --env textworld).")
@rules_option
@click.option("--agent", type=click.Choice(["bootstrapped", "action-only"]),
              default="bootstrapped", show_default=True,
              help="bootstrapped: the rules (asking --model for one action where they run "
              "out); action-only: the paper's baseline, the model at every step.")
@click.option("--model", default=None, help="A model config id or TOML path (see `cogagent "
              "models`). Without it the bootstrapped agent runs on rules alone.")
@click.option("--record", default=None, help="Record every model call to this JSONL file.")
@click.option("--decide", default=None, help="How the model is asked for an option: "
              "sections, option or score[:sum|mean|pmi|yesno[:paper|compact|listed|examples]], "
              "optionally :conversation (option:examples:conversation) "
              "[default: the model config's [decide]].")
@click.option("--learn", "learn", default=None, type=click.Path(file_okay=False),
              help="Learn while working (needs --model): where no rule applies the model "
              "decides and its decision is chunked into this folder's rules, which the "
              "next episode uses. A new folder starts as a copy of --rules (empty without "
              "it); an existing one goes on from itself.")
@allow_python_option
@click.option("--seed", type=int, default=None, help="Shuffle where small objects start.")
@click.option("--max-steps", type=click.IntRange(min=1), default=100, show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON summary at the end.")
def run(task: str, scene: str | None, env_kind: str, game: str | None, rules: str | None,
        agent: str, model: str | None, record: str | None, decide: str | None, learn: str | None,
        allow_python: bool, seed: int | None, max_steps: int, as_json: bool) -> None:
    """Run one episode of TASK, like "slice a/an apple", with a rule set or the baseline.

    Exit code 0 when the episode succeeded, 3 when it did not (the goal not reached, or,
    for a task with no goal checker such as explore, an ending other than done); 1 for a
    bad file or value, 2 for a bad option."""
    from . import api
    from .backends import BackendError

    if agent == "action-only" and model is None:
        raise click.UsageError("--agent action-only needs --model")
    if learn is not None and model is None:
        raise click.UsageError("--learn needs --model: the model decides where no rule "
                               "applies")
    if learn is not None and agent != "bootstrapped":
        raise click.UsageError("--learn is for the bootstrapped agent (the action-only "
                               "agent has no rules to learn)")
    env_kind = env_kind_of(env_kind)
    if env_kind == "textworld":
        if game is None:
            raise click.UsageError("--env textworld needs --game PATH (a TextWorld game file)")
        scene = game
    elif game is not None:
        raise click.UsageError("--game is only for --env textworld")
    elif scene is None:
        scene = default_scene(env_kind)
    if env_kind == "kitchen" and (unknown := _unknown_ids(task, scene)):
        raise click.ClickException(
            f"the task names {', '.join(unknown)}, which the kitchen {scene} does not have "
            f"(`cogagent scenes` lists each kitchen's receptacles and objects)")
    _env_class(env_kind)  # an adapter that cannot be imported: said before any model loads
    backend = None
    if model is not None:
        from .cli_common import open_backend
        backend = open_backend(model, record, decide)
    on_step = None if as_json else (lambda r: click.echo(safe(format_step(r))))
    with _open_env(env_kind) as env:
        try:
            result = api.run_episode(task, scene=scene, rules=rules, model=backend,
                                     agent=agent, env=env, seed=seed, max_steps=max_steps,
                                     on_step=on_step, allow_python=allow_python,
                                     learn=learn)
        except (FileNotFoundError, RuleError, SceneError, BackendError, ValueError) as e:
            raise click.ClickException(str(e)) from None
    if as_json:
        click.echo(json.dumps(result.summary()))
    else:
        goal = ("no goal checker for this task" if result.success is None else
                f"goal {'reached' if result.success else 'not reached'}")
        click.echo(safe(f"ended by {result.ended_by} after {result.steps} steps; {goal}; "
                        f"{result.usage.calls} LLM calls, {result.usage.tokens} tokens"
                        + (f"; {result.detail}" if result.detail else "")))
    if learn is not None:
        from .learn.working import episodes

        eps = episodes(learn)
        click.echo(safe(f"learning in {learn}: {eps[-1]['rules']} rules after "
                        f"{len(eps)} episodes"), err=True)
    if not succeeded(result):
        click.get_current_context().exit(EXIT_NOT_SUCCEEDED)


@click.group()
def rules() -> None:
    """Show and explain the rules in a rules folder."""


@rules.command("show")
@click.argument("rules_dir")
@click.option("--json", "as_json", is_flag=True)
def rules_show(rules_dir: str, as_json: bool) -> None:
    """Every rule with its English description, utility U and count N, and the conditions
    and action it was compiled to (what it does; a learned rule's English may say
    otherwise)."""
    memory = _load_memory(rules_dir)
    items = sorted(memory, key=lambda p: (p.family, -p.utility, p.name))
    if as_json:
        click.echo(json.dumps([{"name": p.name, "family": p.family, "description":
                                p.description, "utility": p.utility, "count": p.count,
                                "provenance": p.provenance,
                                "provenance_label": provenance_label(p),
                                "source": p.source_text(),
                                **compiled(p)} for p in items], indent=2))
        return
    family = None
    for p in items:
        if p.family != family:
            family = p.family
            click.echo(f"\n== {safe(family)}")
        click.echo(f"{p.name}  U={p.utility:.3f}  N={p.count}\n  {safe(p.description)}")
        code = compiled(p)
        for i, c in enumerate(code["conditions"]):
            click.echo(f"    {'IF' if i == 0 else 'AND'} {safe(c)}")
        click.echo(f"    THEN {safe(code['action'])}")
        click.echo(f"  from: {safe(provenance_label(p))}")
    counts = Counter(provenance_label(p) for p in items)
    click.echo("\n" + f"{len(items)} rules: " + "; ".join(
        f"{n} {safe(k)}" for k, n in counts.most_common()))


def compiled(p) -> dict:
    """A rule's conditions and action as compiled (the rule language's text of each)."""
    rule = getattr(p, "rule", None)
    if rule is None:  # a Python rule: its code is the class
        return {"conditions": [], "action": f"(Python rule {type(p).__name__})"}
    return {"conditions": [c.text() for c in rule.conditions], "action": rule.action}


@rules.command("tree")
@click.argument("rules_dir")
@click.option("--format", "fmt", type=click.Choice(["dot", "mermaid"]), default="mermaid",
              show_default=True)
def rules_tree(rules_dir: str, fmt: str) -> None:
    """The rules of each family as a decision tree, and the task hierarchy."""
    memory = _load_memory(rules_dir)
    text = to_dot(memory) if fmt == "dot" else to_mermaid(memory)
    click.echo("".join(safe(line) + "\n" for line in text.splitlines()), nl=False)
