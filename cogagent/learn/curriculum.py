"""Curricula: task families in order, and filling a family's variables from a scene.

The fill reads the scene's ground truth: choosing which task to pose is the
experimenter's job, not the agent's (the agent never sees this).
"""

from __future__ import annotations

import random
import re
from importlib import resources
from pathlib import Path

from ..sim import catalog
from ..sim.families import family_regex, slot_of, task_family, task_match
from ..sim.world_state import WorldState
from ..userfile import read_text

SLOT_RE = re.compile(r"<([a-z_][a-z0-9_]*)>")
KNOWN_SLOTS = ("object", "receptacle")
"""The slots fill_family can fill from a scene."""


def _known_slots() -> str:
    return ", ".join(f"<{k}>" for k in KNOWN_SLOTS)


DESCRIPTION_SEP = " -- "
"""Between a family and its optional one-line description on a curriculum line."""


def _entries(text: str, source: str) -> list[tuple[str, str]]:
    """(family, description) per line; blank lines and # comments ignored."""
    out: list[tuple[str, str]] = []
    for n, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        family, _, description = (x.strip() for x in line.partition(DESCRIPTION_SEP))
        if family in (f for f, _ in out):
            raise ValueError(f"{source}:{n}: family {family!r} appears twice")
        try:
            family_regex(family)
        except ValueError as e:
            raise ValueError(f"{source}:{n}: {e}") from None
        unknown = [x for x in SLOT_RE.findall(family) if x not in KNOWN_SLOTS]
        if unknown:
            raise ValueError(f"{source}:{n}: family {family!r} has the slot <{unknown[0]}>; "
                             f"a curriculum fills only {_known_slots()}")
        out.append((family, description))
    if not out:
        raise ValueError(f"{source}: the curriculum has no task family")
    return out


def parse_curriculum(text: str, source: str = "curriculum") -> list[str]:
    """One task family per line, optionally followed by ` -- ` and what it means."""
    return [f for f, _ in _entries(text, source)]


def _read(path: str | Path | None) -> tuple[str, str]:
    if path is None:
        return (resources.files("cogagent.prompts").joinpath("curriculum.txt").read_text(
            encoding="utf-8"), "default curriculum")
    return read_text(path, "curriculum file"), str(path)


def load_curriculum(path: str | Path | None = None) -> list[str]:
    """A curriculum file's families, or the paper's default (prompts/curriculum.txt)."""
    return parse_curriculum(*_read(path))


def load_descriptions(path: str | Path | None = None) -> dict[str, str]:
    """Family -> what its tasks mean, from a curriculum file (default: the paper's)."""
    return {f: d for f, d in _entries(*_read(path)) if d}


def describe_task(task: str, descriptions: dict[str, str]) -> str:
    """The description of the family `task` belongs to, its <slots> filled from the
    task; "" when no family with a description matches."""
    for family, text in descriptions.items():
        slots = task_match(task, family_regex(family))
        if slots is not None:
            for slot, value in slots.items():
                text = text.replace(f"<{slot}>", value)
            return text
    return ""


def _props(type_name: str) -> catalog.ObjectType:
    return catalog.OBJECT_TYPES.get(type_name, catalog.ObjectType())


def named_by_id(family: str, slot: str) -> bool:
    """How the curriculum fills a slot: the receptacle of an explore family is one place,
    an id; every other slot is a lower-case type, as the paper's tasks name things."""
    return slot_of(family, slot).by_id


def start_options(family: str) -> tuple[tuple[str, int], ...]:
    """The reset options the curriculum poses a family's tasks with (TaskFamily
    .start_options: clearing puts things on the countertops); () for other families."""
    f = task_family(family)
    return f.start_options if f is not None else ()


def absent_types(world: WorldState) -> list[str]:
    """Pickupable catalog types of which the scene has nothing: targets of a find task
    whose right ending is `quit` (as the evaluation's absent target)."""
    here = {catalog.normalize_type(t) for t, _p, _s in world.objects.values()}
    return sorted(t for t, props in catalog.OBJECT_TYPES.items()
                  if props.pickupable and catalog.normalize_type(t) not in here)


def fill_family(family: str, world: WorldState, rng: random.Random, *,
                absent: bool = False) -> str:
    """A task instance of `family` that can be achieved in `world`.

    `<receptacle>` of an explore family is a receptacle id (one place is explored);
    elsewhere a receptacle is named by its type, as the paper's tasks do. `<object>` is a
    type present in the scene: sliceable for slice families, pickupable otherwise; a
    pick-and-place destination accepts the object and is not where it lies already.
    `absent`: the object is a type the scene lacks (a find task that cannot be achieved,
    whose right ending is `quit`).
    """
    slots = SLOT_RE.findall(family)
    if not slots:
        return family
    types = sorted({t for t, _p, sliced in world.objects.values() if not sliced})
    values: dict[str, str] = {}
    if "object" in slots:
        want = [t for t in types if getattr(_props(t), slot_of(family, "object").want)]
        if absent:
            want = absent_types(world)
        if not want:
            raise ValueError(f"the scene has no object to pose {family!r} on")
        values["object"] = rng.choice(want)
    if "receptacle" in slots:
        if named_by_id(family, "receptacle"):
            values["receptacle"] = rng.choice(sorted(world.receptacles))
        else:
            obj = values.get("object")
            here = {world.receptacles.get(world.top(o)) for o, (t, _p, _s) in
                    world.objects.items() if t == obj}
            kinds = sorted({t for t in world.receptacles.values()
                            if t not in here and (obj is None or catalog.accepts(t, obj))})
            if not kinds:
                raise ValueError(f"no receptacle to pose {family!r} on")
            values["receptacle"] = rng.choice(kinds)
    task = family
    for slot in slots:
        if slot not in values:
            raise ValueError(f"cannot fill <{slot}> of {family!r}: the known slots are "
                             f"{_known_slots()}")
        v = values[slot] if named_by_id(family, slot) else values[slot].lower()
        task = task.replace(f"<{slot}>", v, 1)
    return task
