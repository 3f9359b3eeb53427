"""Generate TextWorld cooking games, cached on disk, and the task instances valid in each.

`make_game(options, seed, cache_dir)` does what `tw-make tw-cooking OPTIONS --seed S
--output PATH` does, in-process through TextWorld's challenge API (the same generator and
argument parser; a second or two per game instead of tw-make's start-up). A game already
in the cache (same options, same seed) is reused.

The slicing rule: a tw-cooking game is lost when a recipe ingredient is cut otherwise than
its recipe says (`slice tomato with knife` when the recipe says dice). Distractor foods can
be cut freely. So `game_tasks` poses `slice a/an X` only where every item of type X is safe
to slice (`TextWorldEnv.safe_to_slice`): not in the recipe, or in it with `slice`. An agent
that cuts anything else loses the game, and that episode is scored as a failure.
"""

from __future__ import annotations

import argparse
import hashlib
import re
import shlex
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from .types import GRIPPER

CHALLENGE = "tw-cooking"
DEFAULT_OPTIONS = "--recipe 2 --take 2 --open --cut --go 1"
"""One room; two recipe ingredients to fetch, some in the closed fridge; cutting needed."""

_RESERVED = {"--seed", "--output", "-f", "--force", "--format", "--silent", "-v", "--verbose"}


def _split(options: str | Sequence[str]) -> tuple[str, list[str]]:
    """`[tw-cooking] --recipe 2 ...` -> (challenge, options)."""
    args = shlex.split(options) if isinstance(options, str) else list(options)
    challenge = CHALLENGE
    if args and not args[0].startswith("-"):
        challenge, args = args[0], args[1:]
    bad = [a for a in args if a.split("=", 1)[0] in _RESERVED]
    if bad:
        raise ValueError(f"options {bad} are set by the game cache; pass seeds separately")
    return challenge, args


def game_file(options: str | Sequence[str], seed: int, cache_dir: str | Path) -> Path:
    """Where the game for these options and seed lives in the cache."""
    challenge, args = _split(options)
    digest = hashlib.sha256(" ".join([challenge, *args]).encode()).hexdigest()[:8]
    return Path(cache_dir) / f"{challenge}-{digest}-s{seed}.z8"


def make_game(
    options: str | Sequence[str], seed: int, cache_dir: str | Path, *, force: bool = False
) -> Path:
    """Generate (or reuse) one game; returns the .z8 path (its .json lies beside it)."""
    path = game_file(options, seed, cache_dir)
    if not force and path.exists() and path.with_suffix(".json").exists():
        return path
    import textworld  # optional extra, imported only when games are made
    import textworld.challenges

    challenge, args = _split(options)
    if challenge not in textworld.challenges.CHALLENGES:
        raise ValueError(f"unknown TextWorld challenge {challenge!r}")
    _, make, add_arguments = textworld.challenges.CHALLENGES[challenge]
    parser = argparse.ArgumentParser(prog=f"tw-make {challenge}")
    add_arguments(parser)
    settings = vars(parser.parse_args(args))
    path.parent.mkdir(parents=True, exist_ok=True)
    game_options = textworld.GameOptions()
    game_options.seeds = seed
    game_options.path = str(path.resolve())
    game_options.file_ext = ".z8"
    game_options.force_recompile = True
    game = make(settings=settings, options=game_options)
    return Path(textworld.generator.compile_game(game, game_options))


def generate_games(
    option_sets: Iterable[str | Sequence[str]],
    seeds: Iterable[int],
    cache_dir: str | Path,
    *,
    force: bool = False,
) -> list[Path]:
    """One game per (options, seed) pair, in that order."""
    seeds = list(seeds)
    return [make_game(opts, s, cache_dir, force=force) for opts in option_sets for s in seeds]


def words(type_name: str) -> str:
    """`GreenHotPepper` -> `green hot pepper`: a type as a task names it."""
    return " ".join(re.findall(r"[A-Z]?[a-z0-9]+|[A-Z]+(?![a-z])", type_name)).lower()


@dataclass(frozen=True)
class GameTasks:
    """The task instances that are valid (posable and achievable) in one game."""

    game: Path
    find: tuple[str, ...]
    slice: tuple[str, ...]
    place: tuple[str, ...]
    clear: tuple[str, ...]
    impossible: tuple[str, ...] = ()
    """Posed too, but not achievable here (slicing in a game with no knife): the right
    ending is `quit`, and they are counted apart."""

    def all(self) -> list[str]:
        return [*self.find, *self.slice, *self.place, *self.clear, *self.impossible]


def game_tasks(game_path: str | Path) -> GameTasks:
    """Valid tasks for a game, from its initial facts:
    find: every item type; slice: cuttable types whose every item is safe to slice,
    impossible where the game has no knife (`sim.goals.possible` decides);
    pick and place: every item type and receptacle type it does not already start in/on;
    clear the countertops: when something starts on the counter."""
    from .goals import possible
    from .textworld_env import TextWorldEnv

    env = TextWorldEnv()
    env.reset(str(game_path))
    state = env.start_state
    safe = set(env.safe_to_slice())
    env.close()
    assert state is not None
    by_type: dict[str, list[str]] = {}
    for oid, (otype, _, _) in state.objects.items():
        by_type.setdefault(otype, []).append(oid)
    find = [f"find a/an {words(t)}" for t in sorted(by_type)]
    cuttable = [f"slice a/an {words(t)}" for t in sorted(by_type)
                if all(oid in safe for oid in by_type[t])]
    slice_ = [t for t in cuttable if possible(t, state)]
    impossible = [t for t in cuttable if t not in slice_]
    place = []
    for otype in sorted(by_type):
        if otype == "Cookbook":
            continue
        starts = {state.receptacles.get(state.objects[oid][1]) for oid in by_type[otype]}
        for rtype in sorted(set(state.receptacles.values()) - starts):
            place.append(f"pick and place a/an {words(otype)} in/on a/an {words(rtype)}")
    on_counter = any(state.receptacles.get(p) == "CounterTop" and p != GRIPPER
                     for _, p, _ in state.objects.values())
    clear = ["clear the countertops"] if on_counter else []
    return GameTasks(Path(game_path), tuple(find), tuple(slice_), tuple(place), tuple(clear),
                     tuple(impossible))


def main(argv: Sequence[str] | None = None) -> None:
    """`python -m cogagent.sim.tw_games --out DIR --seeds 1 2 3 [--options "..."]`"""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, help="cache directory for the games")
    p.add_argument("--seeds", type=int, nargs="+", required=True)
    p.add_argument("--options", action="append",
                   help=f"tw-make options, repeatable (default: {DEFAULT_OPTIONS!r})")
    p.add_argument("--tasks", action="store_true", help="also list each game's valid tasks")
    args = p.parse_args(argv)
    for path in generate_games(args.options or [DEFAULT_OPTIONS], args.seeds, args.out):
        print(path)
        if args.tasks:
            for task in game_tasks(path).all():
                print("   ", task)


if __name__ == "__main__":
    main()
