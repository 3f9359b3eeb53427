"""What several commands share: opening a model backend from --model and its options,
--env's kinds."""

from __future__ import annotations

import click

from .backends import BackendError

DECIDE_HELP = ("How the model is asked for an option: sections (the paper's reply), option, "
               "or score, optionally :NORMALISE (sum, mean, pmi, yesno) and :PROMPT (paper, "
               "compact, listed, examples), e.g. score:pmi:compact or option:paper, and "
               "on the listed prompts :conversation (the episode as one growing chat), "
               "e.g. option:examples:conversation; where a teacher decides the steps it "
               "still says how the world-knowledge oracle is asked (score: no generation) "
               "[default: the model config's [decide]].")

allow_python_option = click.option(
    "--allow-python", is_flag=True, help="Run the rules folder's Python rules (python/*.py): "
    "code, so only for a folder you trust (or list the folder in "
    "~/.config/cogagent/allow-python, one absolute path a line).")
"""The --allow-python flag of every command that runs a rules folder."""

rules_option = click.option(
    "--rules", default=None,
    help="A rules folder, or a shipped rule set by name (default: the shipped default set).")
"""The --rules option of every command that runs a rules folder (run, eval, practice)."""


USER_ENV_HELP = ("or your own adapter: a name registered with cogagent.envs.register_env or "
                 "an installed package's `cogagent.envs` entry point, or module:Class "
                 "(README, Bootstrapping in any environment).")
"""The tail of every command's --env help: the user's adapters it takes (envs.env_kind)."""


def env_kind_of(text: str) -> str:
    """--env's kind (envs.env_kind), or the one-line error every command gives for it."""
    from .envs import UnknownEnvError, env_kind

    try:
        return env_kind(text)
    except UnknownEnvError as e:
        raise click.ClickException(f"--env: {e}") from None


def open_backend(model: str, record: str | None = None, decide: str | None = None):
    """Load a model config by id or path; click-friendly errors. `decide` (--decide)
    replaces the config's [decide] way of asking (cogagent.learn.decide)."""
    import dataclasses

    from .backends import load_backend
    from .learn.decide import DecideConfig

    try:
        backend = load_backend(model, record_to=record)
    except BackendError as e:
        raise click.ClickException(str(e)) from None
    if decide:
        try:
            d = DecideConfig.parse(backend.config.decide, decide)
        except ValueError as e:
            raise click.BadParameter(str(e), param_hint="--decide") from None
        backend.config = dataclasses.replace(backend.config, decide=d.table())
    return backend
