"""The `cogagent` command. Each group of subcommands lives in the module of the layer it
drives; this file only assembles them, importing nothing heavy."""

from __future__ import annotations

import click

from . import __version__
from .cli_engine import rules, run
from .cli_eval import eval_cmd, report
from .cli_learn import bootstrap
from .cli_models import models
from .cli_practice import practice
from .cli_sim import play, scenes
from .terminal import MAX_MESSAGE_CHARS, safe


def _message(e: BaseException) -> str:
    if isinstance(e, OSError) and e.filename is not None:
        return f"{e.filename}: {e.strerror or e}"
    return str(e) or type(e).__name__


def _input_errors() -> tuple[type[BaseException], ...]:
    """What a bad file or value a user gives raises, wherever it is found (imported only
    when an error is raised, so a command starts without them)."""
    from .backends import BackendError
    from .learn.bootstrap import BootstrapError
    from .productions.rule_lang import RuleError
    from .sim.scene_file import SceneError
    from .sim.thor import ThorUnavailableError
    from .userfile import UserFileError

    return (UserFileError, RuleError, SceneError, BackendError, BootstrapError,
            ThorUnavailableError, OSError)


class _Main(click.Group):
    """The command group: each input error ends a command with one line and exit code 1."""

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """Each command's first sentence in full (click cuts it to fit one line)."""
        rows = [(name, cmd.get_short_help_str(limit=1000))
                for name in self.list_commands(ctx)
                if (cmd := self.get_command(ctx, name)) is not None and not cmd.hidden]
        with formatter.section("Commands"):
            formatter.write_dl(rows)

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except click.ClickException as e:
            e.message = safe(e.message, MAX_MESSAGE_CHARS)
            raise
        except _input_errors() as e:
            raise click.ClickException(safe(_message(e), MAX_MESSAGE_CHARS)) from None


@click.group(cls=_Main, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="cogagent")
def main() -> None:
    """Bootstrap a cognitive agent from a language model, and run it."""


main.add_command(scenes)
main.add_command(play)
main.add_command(models)
main.add_command(run)
main.add_command(rules)
main.add_command(bootstrap)
main.add_command(practice)
main.add_command(eval_cmd)
main.add_command(report)


if __name__ == "__main__":  # pragma: no cover
    main()
