"""One call that runs an evaluation end to end: what `cogagent eval` and the token
benchmark share.

    from cogagent.evaluation.api import EvalRequest, evaluate
    results = evaluate(EvalRequest(out="runs/eval", rules="handwritten"))
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..atomic import remove_stale_temps, write_json, write_text
from ..usage import Usage
from ..userfile import UserFileError, check_plain_file, read_json, read_text
from . import protocol as proto
from .execute import (
    EvalSettings,
    ExecutorError,
    ProgressFn,
    rules_fingerprint,
    run_episodes,
    world_fingerprint,
)
from .report import write_results

DEFAULT_AGENTS = ("bootstrapped", "action-only")


class EvalError(Exception):
    """The evaluation cannot run as asked; the message says why, for a person."""


class EvalUsageError(EvalError):
    """The options contradict each other or name nothing."""


@dataclass
class EvalRequest:
    out: str | Path
    rules: str | None = None
    """Rules folder or shipped rule-set name (None: the shipped default set)."""
    model: str | None = None
    replay: str | None = None
    record: bool = False
    scene: str | None = None
    """A kitchen name or file, an AI2THOR scene, what a user's adapter's reset takes (None:
    the testing kitchen; "" for a user's adapter: envs.default_scene)."""
    agents: list[str] | None = None
    """None: both agents with a model, the bootstrapped agent alone without."""
    workers: int = 1
    executor: str = "process"
    """Where episodes run: `process` (a pool of `workers`) or `ray` (Ray tasks: a local
    Ray of `workers` CPUs, or the cluster at `address`). Results do not depend on it."""
    address: str | None = None
    seed: int = 0
    env: str = "kitchen"
    """Where the episodes run, as `--env` names it (envs.env_kind): kitchen, textworld,
    ai2thor, or a user's adapter (its targets are filled from its world, as AI2THOR's)."""
    games: str | None = None
    tasks: list[str] | None = None
    """Families to run (None: the whole protocol)."""
    trials: int = proto.TRIALS
    max_steps: int = 150
    allow_python: bool = False
    """Run the rules folder's Python rules (code: only when the user asked)."""
    learn: str | None = None
    """A folder the bootstrapped agent learns in while it works (learn.working): the
    episodes run in order, each on the rules the ones before it left there; a new folder
    starts as a copy of `rules` (empty without them). Needs `model`, one worker."""
    extra: dict[str, Any] = field(default_factory=dict)


def known_agents() -> tuple[str, ...]:
    from ..learn.runner import AGENTS

    return tuple(AGENTS)


def _check_model(model: str, replay: str | None) -> None:
    from ..backends import ConfigError, availability, get_config

    try:
        cfg = get_config(model)
    except (ConfigError, FileNotFoundError) as e:
        raise EvalError(str(e)) from None
    if replay is None:
        ok, why = availability(cfg)
        if not ok:
            raise EvalError(f"model {model!r} cannot run here: {why}")


def _replay_file(replay: str, out: Path) -> str:
    """A recording file, or a folder of them (what --record writes) merged into one."""
    p = Path(replay)
    try:
        if p.is_dir():
            files = sorted(p.glob("*.jsonl"))
            if not files:
                raise EvalError(f"{p}: no *.jsonl recordings in this folder")
            merged = out / "replay.jsonl"
            write_text(merged, "".join(read_text(f, "replay recording") for f in files))
            return str(merged.resolve())
        check_plain_file(p, "replay recording")  # a FIFO, /dev/zero: said what it is
    except UserFileError as e:
        raise EvalError(str(e)) from None
    return str(p.resolve())


def _world_types(kind: str, scene: str) -> list[str]:
    """The object types of the world `kind`'s reset(scene) makes, sorted by id: what the
    protocol's targets are chosen from where there is no kitchen file (an AI2THOR scene,
    a user's adapter). A user's adapter that cannot open or reset is an EvalError."""
    from ..envs import ENV_KINDS, UnknownEnvError, open_env

    try:
        env = open_env(kind)
    except (ImportError, UnknownEnvError) as e:
        raise EvalError(f"--env {kind}: {e}") from None
    with env:
        try:
            env.reset(scene, None)
            state = env.world_state()
        except Exception as e:  # a user's adapter's own error, said in one line
            if kind in ENV_KINDS:
                raise
            raise EvalError(f"--env {kind}: reset({scene!r}) and world_state() failed: "
                            f"{type(e).__name__}: {e}") from None
    out: list[str] = []
    for oid in sorted(state.objects):
        t = state.objects[oid][0]
        if t not in out:
            out.append(t)
    return out


def _check_resume(out: Path, settings: EvalSettings, meta: dict[str, Any]) -> None:
    """An out folder holds one evaluation: refuse to mix settings in it, or to rewrite a
    finished one's results.json with other tasks, trials, seed or agents (its report.html
    would go stale)."""
    f = out / "eval.json"
    ident = settings.identity()
    if f.exists():
        try:
            old = read_json(f, "evaluation's settings file")
        except UserFileError as e:
            raise EvalError(f"{e}; use another --out, or delete it to start over") from None
        if not isinstance(old, dict):
            raise EvalError(f"{f}: not an evaluation's settings (a JSON object); use another "
                            "--out, or delete it to start over")
        if old != ident:
            diff = ", ".join(sorted(k for k in ident if old.get(k) != ident[k]))
            raise EvalError(f"{out} holds an evaluation made with other settings ({diff}); "
                            "use another --out, or delete it to start over")
    done = out / "results.json"
    if done.is_file():
        try:
            old_meta = read_json(done, "results file").get("settings")
        except (UserFileError, AttributeError):
            old_meta = None
        new_meta = json.loads(json.dumps(meta["settings"]))  # as results.json holds it
        if isinstance(old_meta, dict) and old_meta != new_meta:
            diff = ", ".join(sorted(k for k in new_meta if old_meta.get(k) != new_meta[k]))
            raise EvalError(f"{out} holds a finished evaluation made with other settings "
                            f"({diff}); use another --out, or delete it to start over")
    write_json(f, ident)


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _checked_agents(req: EvalRequest, log: Callable[[str], None]) -> list[str]:
    """The agents to evaluate, once the request's choices are checked (an EvalUsageError
    names the first that does not hold)."""
    known = known_agents()
    if req.agents is not None and not req.agents:
        raise EvalUsageError("--agents names no agent; choose from " + ", ".join(known))
    if req.tasks is not None and not req.tasks:
        raise EvalUsageError("--tasks names no task family")
    if req.learn is not None:
        if not req.model:
            raise EvalUsageError("--learn needs --model: the model decides where no rule "
                                 "applies")
        if req.workers > 1 or req.executor == "ray":
            raise EvalUsageError("--learn runs its episodes in order, each on what the ones "
                                 "before it learned: no --workers above 1, no --executor ray")
    agents = list(req.agents) if req.agents else (
        ["bootstrapped"] if req.learn is not None else
        list(DEFAULT_AGENTS) if req.model else ["bootstrapped"])
    if not req.agents and not req.model:
        log("no --model: evaluating the bootstrapped agent on its rules alone")
    bad = [a for a in agents if a not in known]
    if bad:
        raise EvalUsageError(f"unknown agent {bad[0]!r}; choose from {', '.join(known)}")
    if "action-only" in agents and not req.model:
        raise EvalUsageError("the action-only agent needs --model (or --agents bootstrapped "
                             "to run the rules alone)")
    if req.replay and not req.model:
        raise EvalUsageError("--replay needs --model: the id the recording was made with")
    if req.workers < 1:
        raise EvalUsageError("--workers must be at least 1")
    if req.executor not in ("process", "ray"):
        raise EvalUsageError(f"unknown executor {req.executor!r}; choose process or ray")
    if req.address and req.executor != "ray":
        raise EvalUsageError("--address is for --executor ray")
    if req.model and not req.replay:  # a replayed model is only its recording's id
        _check_model(req.model, req.replay)
    return agents


def plan(req: EvalRequest, log: Callable[[str], None] = _say
         ) -> tuple[list[proto.EpisodeSpec], EvalSettings, dict[str, Any]]:
    """Check the request and list its episodes: (specs, settings, results metadata)."""
    from ..envs import ENV_KINDS, UnknownEnvError, default_scene, env_entry, env_kind
    from ..productions.memory import ruleset_path

    out = Path(req.out)
    try:
        kind = env_kind(req.env)
    except UnknownEnvError as e:
        raise EvalError(f"--env: {e}") from None
    scene = default_scene(kind) if req.scene is None else req.scene
    python = "run" if req.allow_python else "refuse"
    agents = _checked_agents(req, log)
    rules_path = None
    if req.rules is not None or ("bootstrapped" in agents and req.learn is None):
        try:
            rules_path = ruleset_path(req.rules).resolve()
        except FileNotFoundError as e:
            raise EvalError(str(e)) from None
        python = _check_rules(rules_path, python)
    rules_hash = rules_fingerprint(rules_path)
    learn = str(Path(req.learn).resolve()) if req.learn is not None else None
    if learn is not None:  # the episodes run on the folder's rules, which change as they
        rules_path = Path(learn)  # go: what they start from is the evaluation's identity
    fams = {"families": list(req.tasks)} if req.tasks else {}
    scene_used: str | None
    if kind == "textworld":
        if not req.games:
            raise EvalUsageError("--env textworld needs --games DIR (make games with "
                                 "`python -m cogagent.sim.tw_games --help`)")
        try:
            games = [str(g.resolve()) for g in proto.find_games(req.games)]
            specs = proto.textworld_protocol(games, agents, seed=req.seed, **fams)
        except (FileNotFoundError, ValueError, ImportError) as e:
            raise EvalError(str(e)) from None
        targets: dict[str, Any] = {"games": games}
        scene_used = None
        world_hash = world_fingerprint(kind, None, games)
    else:
        try:
            # no kitchen file: the targets from the world the scene's reset makes
            types = None if kind == "kitchen" else _world_types(kind, scene)
            specs = proto.kitchen_protocol(
                scene, agents, seed=req.seed, trials=req.trials, types=types, env=kind,
                clear_objects=proto.CLEAR_OBJECTS if kind == "kitchen" else None, **fams)
            tg = proto.kitchen_targets(scene, types)
        except (FileNotFoundError, ValueError, RuntimeError) as e:
            raise EvalError(str(e)) from None
        if kind not in ENV_KINDS:
            _adapter_targets(kind, scene, tg, req.tasks, log)
        targets = {"find": list(tg.find_present), "find_absent": list(tg.find_absent),
                   "slice": list(tg.slice)}
        scene_used = scene
        world_hash = world_fingerprint(kind, scene)
    if not specs:
        raise EvalError("the protocol is empty: no task to run")
    settings = EvalSettings(out=str(out.resolve()),
                            rules=str(rules_path) if rules_path else None,
                            rules_hash=rules_hash, world_hash=world_hash,
                            model=req.model,
                            replay=None, record=req.record, env=kind,
                            env_entry=None if kind in ENV_KINDS else env_entry(kind).entry_point,
                            max_steps=req.max_steps, python=python, learn=learn)
    meta = {"settings": {"rules": settings.rules, "rules_hash": settings.rules_hash,
                         "model": req.model, "replay": bool(req.replay), "env": kind,
                         "scene": scene_used, "seed": req.seed, "max_steps": req.max_steps,
                         "agents": agents, "tasks": req.tasks, "trials": req.trials,
                         **({"learn": learn, "learn_from": req.rules}
                            if learn is not None else {})},
            "protocol": targets}
    return specs, settings, meta


def _adapter_targets(kind: str, scene: str, tg: proto.Targets, tasks: list[str] | None,
                     log: Callable[[str], None]) -> None:
    """A user's adapter's targets, said: a family its world has no target for is left out
    with a line (as a kitchen with fewer candidates gets fewer targets), and a world with no
    object of a type the catalog knows, where find or slice is asked, is an EvalError
    naming what the adapter must provide."""
    fams = set(tasks or proto.FAMILIES)
    if (fams & {"find", "slice"}) and not tg.find_present and not tg.slice:
        raise EvalError(
            f"--env {kind}: no find or slice target in scene {scene!r}: the protocol's tasks "
            "are filled from the objects the adapter's world_state() holds after "
            "reset(scene), of the types cogagent.sim.catalog knows (pickupable ones for "
            "find, sliceable ones for slice); give it such objects, or --tasks clear")
    if "slice" in fams and not tg.slice:
        log(f"--env {kind}: no sliceable object in scene {scene!r}: slice is not posed")


def _check_rules(rules_path: Path, python: str) -> str:
    """Load the rules once before any episode: a folder that cannot be loaded stops the
    evaluation with its error, instead of scoring every episode as a failure. Returns
    what the episodes do with its Python rules: "run" where the user trusts the folder
    (its allow-python file, read here, on the machine the user started), so that workers
    elsewhere need no copy of that file."""
    from ..productions.memory import load_ruleset, python_trusted
    from ..productions.rule_lang import RuleError

    try:
        if python == "refuse" and python_trusted(rules_path):
            python = "run"
        load_ruleset(rules_path, python=python)
    except (UserFileError, RuleError, FileNotFoundError) as e:
        raise EvalError(str(e)) from None
    return python


def _open_learn(settings: EvalSettings, rules: str | None) -> None:
    """Start the --learn folder (a copy of --rules, once) before the first episode, so that
    a folder that cannot be used stops the evaluation with one line."""
    from ..backends import get_config
    from ..learn.working import open_folder

    try:  # the folder knows the model by its config's id, as the episodes' backend says it
        open_folder(settings.learn, rules, get_config(settings.model).id)
    except (UserFileError, FileNotFoundError) as e:
        raise EvalError(str(e)) from None


def learning_curve(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per episode, in the order they ran (learned): model calls and tokens, success."""
    return [{"episode": i, "key": r.get("key"), "task": r.get("task"),
             "success": r.get("success"), "ended_by": r.get("ended_by"),
             **Usage.from_record(r).to_record(), "tokens": Usage.from_record(r).tokens}
            for i, r in enumerate(records, 1)]


def evaluate(req: EvalRequest, progress: ProgressFn | None = None,
             log: Callable[[str], None] = _say) -> dict[str, Any]:
    """Run (or resume) the evaluation; write and return results.json's content.
    Raises EvalError for a request that cannot run, BackendError for a model that
    cannot be loaded, KeyboardInterrupt as it comes (finished episodes are kept)."""
    from ..outdir import claim

    specs, settings, meta = plan(req, log)
    out = claim(req.out, "eval")  # none of another command's, no link out of it
    remove_stale_temps(out)
    if req.replay:
        settings = EvalSettings(**{**settings.__dict__,
                                   "replay": _replay_file(req.replay, out)})
    _check_resume(out, settings, meta)
    if settings.learn is not None:
        _open_learn(settings, req.rules)
    log(f"{len(specs)} episodes ({', '.join(meta['settings']['agents'])}) -> {out}"
        + (f", learning in {settings.learn}, in order" if settings.learn else ""))
    try:
        records = run_episodes(specs, settings, workers=req.workers, progress=progress,
                               executor=req.executor, address=req.address)
    except BrokenProcessPool as e:
        raise EvalError(f"a worker process ended abruptly ({e or 'no reason given'}); the "
                        f"finished episodes are kept in {out / 'episodes'}") from None
    except ExecutorError as e:
        raise EvalError(str(e)) from None
    if settings.learn is not None:
        meta = {**meta, "learning": learning_curve(records)}
    results = write_results(out, records, meta)
    errors = sum(1 for r in records if r.get("ended_by") == "error")
    if errors:
        log(f"{errors} episode(s) ended in an error (see their records); they run again "
            "when the evaluation is repeated")
    return results
