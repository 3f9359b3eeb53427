"""CLI for the environment layer: list the shipped kitchens, drive the robot by hand."""

from __future__ import annotations

import json
import sys

import click

from .sim.kitchen import KitchenSim
from .sim.scene_file import Scene, SceneError, load_scene, load_scene_file, shipped_scenes
from .sim.types import Observation
from .terminal import safe
from .userfile import read_line


@click.command()
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")
@click.option("--check", "check", type=click.Path(dir_okay=False), default=None,
              help="Validate a kitchen file instead: print it like a shipped one, or the error.")
def scenes(as_json: bool, check: str | None) -> None:
    """List the shipped kitchens with their receptacles and objects."""
    loaded: list[Scene] = []
    try:
        if check is not None:
            loaded.append(load_scene_file(check))
        else:
            loaded += [load_scene(name) for name in sorted(shipped_scenes())]
    except SceneError as e:
        raise click.ClickException(str(e)) from None
    out = []
    for sc in loaded:
        out.append({
            "name": sc.name,
            "description": sc.description,
            "receptacles": [{"id": r.id, "type": r.type, "position": list(r.position)}
                            for r in sc.receptacles],
            "objects": [{"id": o.id, "type": o.type, "in": o.parent} for o in sc.objects],
        })
    if as_json:
        click.echo(json.dumps(out, indent=2))
        return
    for sc in out:
        click.echo(f"{safe(sc['name'])}: {safe(sc['description'])}")
        click.echo(f"  receptacles ({len(sc['receptacles'])}): "
                   + ", ".join(r["id"] for r in sc["receptacles"]))
        click.echo(f"  objects ({len(sc['objects'])}): "
                   + ", ".join(f"{o['id']} in {o['in']}" for o in sc["objects"]))


def describe(obs: Observation) -> str:
    """A person-readable view of one observation."""
    lines = [f"location: {obs.location or 'start position'}",
             f"gripper: {obs.gripper or 'empty'}"]
    for r in obs.receptacles:
        if not r.visible:
            continue
        state = "" if r.is_open is None else (" (open)" if r.is_open else " (closed)")
        inside = "unknown" if r.contents is None else (", ".join(r.contents) or "nothing")
        lines.append(f"  {r.id}{state} {r.distance:.1f} m: {inside}")
    for o in obs.objects:
        attrs = [a for a, v in (("sliced", o.is_sliced), ("on", o.is_toggled),
                                ("open", o.is_open and o.openable)) if v]
        lines.append(f"  sees {o.id} at {o.parent}" + (f" ({', '.join(attrs)})" if attrs else ""))
    return "\n".join(lines)


@click.command()
@click.option("--scene", required=True, help="A shipped kitchen name or a kitchen .json file.")
@click.option("--seed", type=int, default=None, help="Shuffle where small objects start.")
@click.option("--json", "as_json", is_flag=True, help="One JSON object per action.")
def play(scene: str, seed: int | None, as_json: bool) -> None:
    """Drive the robot by hand: one action per line on standard input."""
    env = KitchenSim()
    try:
        obs = env.reset(scene, seed)
    except SceneError as e:
        raise click.ClickException(str(e)) from None
    interactive = sys.stdin.isatty()
    if not as_json:
        click.echo(describe(obs))
    while True:
        if interactive and not as_json:
            click.echo("legal: " + "; ".join(env.legal_actions()))
            click.echo("> ", nl=False)
        line = read_line(sys.stdin, "standard input")
        if not line:
            break
        action = line.strip()
        if not action:
            continue
        res = env.step(action)
        if as_json:
            click.echo(json.dumps({"action": action, "success": res.success, "error": res.error,
                                   "observation": res.observation.to_dict()}))
        else:
            click.echo(safe(f"{action}: " + ("ok" if res.success else f"failed: {res.error}")))
            click.echo(describe(res.observation))
