"""`cogagent models`: list model configs and whether they can run here; check one.

Imports no backend library until `check` loads a model.
"""

from __future__ import annotations

import json
import sys

import click

from .terminal import MAX_MESSAGE_CHARS, safe

CHECK_OPTIONS = ["motor action: open Fridge_1", "motor action: pick up Egg_2",
                 "special action: 'done'", "attend to subtask: find a/an <object>"]


@click.group("models", invoke_without_command=True)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@click.pass_context
def models(ctx: click.Context, as_json: bool) -> None:
    """List every model config and whether it can run here now."""
    if ctx.invoked_subcommand is not None:
        return
    from cogagent.backends import availability, shipped_configs

    rows = []
    for cfg in shipped_configs():
        ok, why = availability(cfg)
        rows.append({"id": cfg.id, "backend": cfg.backend, "runnable": ok, "detail": why,
                     "description": cfg.description})
    if as_json:
        click.echo(json.dumps(rows, indent=2))
        return
    for r in rows:
        mark = "yes" if r["runnable"] else "no "
        click.echo(f"{r['id']:<28} {r['backend']:<13} {mark}  {r['detail']}")


def _rate(tokens: int, seconds: float) -> float | None:
    return round(tokens / seconds, 1) if seconds > 0 and tokens > 0 else None


def run_check(model: str) -> dict:
    """Load `model`, run one constrained request, report speed and whether it held."""
    from cogagent.backends import (
        BackendError,
        ConstraintViolation,
        GenerationParams,
        Message,
        SectionReply,
        load_backend,
    )

    backend = load_backend(model)
    load_s = backend.load_seconds
    constraint = SectionReply([("Current Task", 80), ("Option Suggestion", 1),
                               ("Purpose", 80)], "Option Suggestion", CHECK_OPTIONS)
    msgs = [Message("system", "You control a kitchen robot. Reply in this format:\n"
                    + constraint.format_hint()),
            Message("user", "[Current Task] find a/an egg\n[Possible Options]\n"
                    + "\n".join(f" * {o}" for o in CHECK_OPTIONS))]
    out: dict = {"model": backend.config.id, "backend": backend.config.backend,
                 "load_seconds": round(load_s, 3)}
    try:
        c = backend.complete(msgs, constraint, GenerationParams(max_tokens=160, max_retries=0))
        held, error = True, None
    except ConstraintViolation as e:
        c, held, error = e.completion, False, e.error
    except BackendError as e:
        out.update(ok=False, error=str(e))
        return out
    ps = c.extra.get("prompt_seconds")
    cs = c.extra.get("completion_seconds", c.seconds)
    new_prompt = c.prompt_tokens - (c.cached_tokens or 0)
    out.update(ok=True, constraint_held=held, error=error, prompt_tokens=c.prompt_tokens,
               completion_tokens=c.completion_tokens, cached_tokens=c.cached_tokens,
               seconds=round(c.seconds, 3),
               prompt_tok_per_s=_rate(new_prompt, ps) if ps is not None else None,
               completion_tok_per_s=_rate(c.completion_tokens, cs),
               option=c.parsed.option if held and c.parsed else None, reply=c.text)
    return out


@models.command("check")
@click.argument("model")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def check(model: str, as_json: bool) -> None:
    """Load MODEL (id or .toml path), run one constrained request, report speed."""
    from cogagent.backends import BackendError

    try:
        r = run_check(model)
    except BackendError as e:
        r = {"model": model, "ok": False, "error": str(e)}
    if as_json:
        click.echo(json.dumps(r, indent=2))
    elif not r.get("ok"):
        click.echo(safe(f"{model}: FAILED: {r.get('error')}", MAX_MESSAGE_CHARS))
    else:
        click.echo(safe(f"model               {r['model']} ({r['backend']})"))
        click.echo(f"load seconds        {r['load_seconds']}")
        prompt_rate = r["prompt_tok_per_s"]
        if prompt_rate is None:  # a server reports no prompt/completion split
            prompt_rate = "n/a (not reported by the backend)"
        cached = "unknown" if r["cached_tokens"] is None else r["cached_tokens"]
        click.echo(f"prompt tokens/s     {prompt_rate}  ({r['prompt_tokens']} tokens, "
                   f"{cached} cached)")
        click.echo(f"completion tokens/s {r['completion_tok_per_s']}  "
                   f"({r['completion_tokens']} tokens)")
        click.echo(safe(f"constraint held     "
                        f"{'yes' if r['constraint_held'] else 'NO: ' + r['error']}"))
        if r["option"]:
            click.echo(f"chosen option       {safe(r['option'])}")
    if not r.get("ok") or not r.get("constraint_held"):
        sys.exit(1)
