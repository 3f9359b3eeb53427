"""Run the protocol's episodes, in parallel processes, resumably.

Each episode writes, under `OUT/episodes/<agent>/<family>/<name>`:
`.trace.jsonl` (every step), `.ledger.jsonl` (every LLM call, from the TokenLedger) and,
last and atomically, `.json` (the scored record); with --record, its completions go to
`OUT/recordings/<agent>__<family>__<name>.jsonl`. A record that exists, was made with the
same settings and did not end in an error is not run again: an interrupted evaluation
resumes where it stopped, and an episode run again first deletes the files its
interrupted attempt left, so that no line is written twice. Each worker process opens
its own environment and loads its own backend; an episode's outcome depends only on its
EpisodeSpec and the settings, so the number of workers changes nothing but the
wall-clock time.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import shutil
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from ..atomic import read_jsonl, write_json, write_text
from ..children import safe_path_for_children
from ..sim.types import Environment
from ..usage import Usage
from ..userfile import UserFileError, read_json
from .outcome import EpisodeOutcome
from .protocol import EpisodeSpec
from .stats import score

RECORD_VERSION = 2


@dataclass(frozen=True)
class EvalSettings:
    """What every episode of one evaluation shares."""

    out: str
    rules: str | None
    """A rules folder (resolved path), or None for an agent without rules."""
    rules_hash: str = ""
    world_hash: str = ""
    """A hash of what the episodes run in (the kitchen file's content, the games' files)."""
    model: str | None = None
    """Model id or config path; None: no backend (the bootstrapped agent on rules alone)."""
    replay: str | None = None
    """A JSONL recording to serve instead of running the model."""
    record: bool = False
    """Record every completion under OUT/recordings/ (replayable with --replay)."""
    env: str = "kitchen"
    env_entry: str | None = None
    """The `module:Class` a worker opens for a user's adapter (a name registered in this
    process means nothing in a spawned one); None: `env` itself."""
    max_steps: int = 150
    python: str = "refuse"
    """What to do with the rules folder's Python rules (ProceduralMemory.load)."""
    learn: str | None = None
    """The folder the bootstrapped agent learns in (learn.working), `rules` then; its
    episodes run in order and count as done only once committed there."""
    extra: dict[str, Any] = field(default_factory=dict)

    def identity(self) -> dict[str, Any]:
        """The settings an episode's outcome depends on; resuming requires them equal."""
        ident = {"rules_hash": self.rules_hash, "world_hash": self.world_hash,
                 "model": self.model,
                 "replay": bool(self.replay), "env": self.env, "max_steps": self.max_steps,
                 "version": RECORD_VERSION}
        return {**ident, "learn": self.learn} if self.learn is not None else ident

    @property
    def fingerprint(self) -> str:
        blob = json.dumps(self.identity(), sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def rules_fingerprint(rules_dir: str | Path | None) -> str:
    """A hash of every file in a rules folder (rules, utilities, knowledge, end
    conditions): an evaluation resumes only on the very same rule set."""
    if rules_dir is None:
        return "none"
    root = Path(rules_dir)
    h = hashlib.sha256()
    for f in sorted(p for p in root.rglob("*") if p.is_file()):
        if f.suffix not in (".rule", ".json", ".py") or "__pycache__" in f.parts:
            continue
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def world_fingerprint(env: str, scene: str | None, games: Sequence[str] = ()) -> str:
    """A hash of the kitchen file's content (or the AI2THOR scene's name, or every game
    file's content, or a user's adapter's scene and source file): a rerun with another or
    an edited scene or adapter never reuses an episode."""
    from ..envs import ENV_KINDS

    h = hashlib.sha256(env.encode())
    if env == "kitchen" and scene is not None:
        from ..sim.scene_file import load_scene

        h.update(Path(load_scene(scene).path).read_bytes())
    elif scene is not None:
        h.update(scene.encode())
    if env not in ENV_KINDS:
        import inspect

        from ..envs import env_class

        source = inspect.getsourcefile(env_class(env))
        if source is not None:
            h.update(Path(source).read_bytes())
    for g in games:
        h.update(str(g).encode())
        h.update(Path(g).read_bytes())
    return h.hexdigest()[:16]


# ------------------------------------------------------------------- file layout
def episode_paths(out: str | Path, spec: EpisodeSpec) -> dict[str, Path]:
    base = Path(out) / "episodes" / spec.key
    return {"record": base.with_name(base.name + ".json"),
            "trace": base.with_name(base.name + ".trace.jsonl"),
            "ledger": base.with_name(base.name + ".ledger.jsonl"),
            "recording": Path(out) / "recordings" / (spec.key.replace("/", "__") + ".jsonl")}


def learns(spec: EpisodeSpec, settings: EvalSettings) -> bool:
    """Whether the episode learns in settings.learn (the bootstrapped agent's do)."""
    return settings.learn is not None and spec.agent == "bootstrapped"


def learn_key(spec: EpisodeSpec, settings: EvalSettings) -> str:
    """The episode's key in the --learn folder's checkpoint (one folder may serve several
    evaluations)."""
    return f"eval:{settings.out}:{spec.key}"


def load_record(out: str | Path, spec: EpisodeSpec, settings: EvalSettings,
                committed: set[str] | None = None) -> dict | None:
    """The finished record of this episode, if one exists for these settings (and, for an
    episode that learns, once the --learn folder has committed it: `committed`)."""
    path = episode_paths(out, spec)["record"]
    if not path.exists():
        return None
    if learns(spec, settings) and learn_key(spec, settings) not in (committed or set()):
        return None  # killed before its commit: what it learned was rolled back
    try:
        rec = read_json(path, "episode record")
    except UserFileError:
        return None
    if (not isinstance(rec, dict) or rec.get("config") != settings.fingerprint
            or rec.get("ended_by") == "error"):
        return None
    return rec


# ------------------------------------------------------------------ one episode
def run_one(spec: EpisodeSpec, settings: EvalSettings, env: Environment, backend: Any
            ) -> dict:
    """Run, score and write one episode; return its record. An exception inside the
    episode becomes a record with ended_by 'error' (run again on resume)."""
    from ..backends import TokenLedger
    from ..backends.replay import RecordingBackend
    from ..learn.runner import run_task

    paths = episode_paths(settings.out, spec)
    for p in ("trace", "ledger"):
        paths[p].unlink(missing_ok=True)  # left by an interrupted attempt
    if isinstance(backend, RecordingBackend):  # --record: a file an episode, so that an
        paths["recording"].unlink(missing_ok=True)  # episode run again is recorded once
        backend.path = paths["recording"]
    paths["record"].parent.mkdir(parents=True, exist_ok=True)
    ledger = TokenLedger(paths["ledger"], run=spec.key)
    where = {"model": settings.model or "none", "config": settings.fingerprint,
             "trace": str(paths["trace"].relative_to(settings.out)),
             "ledger": str(paths["ledger"].relative_to(settings.out))}
    learner = None
    try:
        if learns(spec, settings):
            from ..learn.working import WorkLearner

            learner = WorkLearner(settings.learn, backend, ledger=ledger)
        result = run_task(env, spec.scene, spec.task, agent=spec.agent,
                          rules_dir=Path(settings.rules) if settings.rules else None,
                          backend=backend, ledger=ledger, seed=spec.seed,
                          agent_seed=spec.agent_seed, max_steps=settings.max_steps,
                          trace_path=paths["trace"], options=spec.reset,
                          python=settings.python, learner=learner)
    except Exception as e:  # an episode that crashed is scored, logged, and retried later
        failed = EpisodeOutcome(spec, "error", usage=Usage.total(ledger.entries),
                                cost=sum(x.cost for x in ledger.entries),
                                detail=f"{type(e).__name__}: {e}",
                                traceback=traceback.format_exc(limit=8), **where)
        if not paths["ledger"].exists():
            paths["ledger"].touch()
        write_json(paths["record"], failed.to_dict())
        return failed.to_dict()
    if not paths["ledger"].exists():
        paths["ledger"].touch()  # no LLM call: an empty ledger, so every episode has one
    if not paths["trace"].exists() or not read_jsonl(paths["trace"]):
        lines = [json.dumps(s.to_dict(), sort_keys=True) for s in result.trace]
        write_text(paths["trace"], "".join(x + "\n" for x in lines))
    start, end = env.start_state, env.world_state()
    scored = score(spec.task, result.ended_by, start, end, spec.possible)
    # the ledger sees every call, oracle questions included
    run, seen = result.usage, Usage.total(ledger.entries)
    usage = run.larger(seen)
    outcome = EpisodeOutcome(
        replace(spec, possible=scored["possible"]), result.ended_by, int(result.steps),
        usage, round(float(result.seconds), 4), round(sum(x.cost for x in ledger.entries), 8),
        scored["success"], scored["achieved"], scored["units"], scored["scored_by"],
        result.success, result.detail, **where)
    write_json(paths["record"], outcome.to_dict())
    if learner is not None:  # after the record: a kill between the two reruns the episode
        learner.commit(learn_key(spec, settings), result)
    return outcome.to_dict()


# ---------------------------------------------------------------- worker process
_WORKER: dict[str, Any] = {}


def make_backend(settings: EvalSettings, tag: str = "main") -> Any:
    """The backend an episode uses: None (rules alone), a replay, or the model."""
    if settings.model is None:
        return None
    from ..backends import load_backend, replay_backend

    if settings.replay:
        return replay_backend(settings.replay, settings.model)
    record_to = (Path(settings.out) / "recordings" / f"{tag}.jsonl") if settings.record \
        else None
    return load_backend(settings.model, record_to=record_to)


def _worker_state(settings: EvalSettings, tag: str) -> dict[str, Any]:
    if _WORKER.get("fingerprint") != (settings.fingerprint, settings.out):
        from ..envs import open_env

        release_worker()
        _WORKER["env"] = open_env(settings.env_entry or settings.env)
        _WORKER["backend"] = make_backend(settings, tag)
        _WORKER["fingerprint"] = (settings.fingerprint, settings.out)
    return _WORKER


def release_worker() -> None:
    """Close this process's environment (a TextWorld or AI2THOR process) and backend."""
    if "env" in _WORKER:
        _WORKER["env"].close()
    if _WORKER.get("backend") is not None:
        _WORKER["backend"].close()
    _WORKER.clear()


def _work(spec_d: dict[str, Any], settings_d: dict[str, Any]) -> dict:
    settings = EvalSettings(**settings_d)
    spec_d = {k: v for k, v in spec_d.items() if k != "key"}
    state = _worker_state(settings, f"worker-{os.getpid()}")
    return run_one(EpisodeSpec(**spec_d), settings, state["env"], state["backend"])


ProgressFn = Callable[[int, int, dict, bool], None]


def _die_with_parent(parent: int) -> None:
    """A worker's initializer: exit once the evaluation that started it is gone (killed
    with -9 it cannot say so), instead of finishing an episode, a model loaded, for no one."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def worker_pool(workers: int) -> ProcessPoolExecutor:
    """Spawned worker processes that end with this one, importing nothing from the
    working folder (children.safe_path_for_children)."""
    safe_path_for_children()
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context(
        "spawn"), initializer=_die_with_parent, initargs=(os.getpid(),))


EXECUTORS = ("process", "ray")


class ExecutorError(RuntimeError):
    """The executor cannot run episodes here (Ray missing, or unable to start)."""


def run_episodes(specs: Sequence[EpisodeSpec], settings: EvalSettings, *, workers: int = 1,
                 progress: ProgressFn | None = None, executor: str = "process",
                 address: str | None = None) -> list[dict]:
    """Every spec's record, in the order of `specs`; finished ones are read back, the
    rest run (in `workers` spawned processes when more than one, or as Ray tasks with
    `executor="ray"`: a local Ray of `workers` CPUs, or the cluster at `address`)."""
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; choose one of {', '.join(EXECUTORS)}")
    keys = [s.key for s in specs]
    if len(set(keys)) != len(keys):
        raise ValueError("the protocol names one episode twice")
    done: dict[str, dict] = {}
    todo: list[EpisodeSpec] = []
    if settings.learn is not None:
        from ..learn.working import committed

        learned = committed(settings.learn)
    else:
        learned = set()
    for s in specs:
        rec = load_record(settings.out, s, settings, learned)
        if rec is None:
            todo.append(s)
        else:
            done[s.key] = rec
    n, i = len(specs), 0
    for s in specs:
        if s.key in done:
            i += 1
            if progress:
                progress(i, n, done[s.key], True)
    if not todo:
        return [done[k] for k in keys]
    if executor == "ray":
        for rec in _ray_records(todo, settings, workers, address):
            done[rec["key"]] = rec
            i += 1
            if progress:
                progress(i, n, rec, False)
        return [done[k] for k in keys]
    if workers <= 1 or len(todo) == 1:
        state = _worker_state(settings, "main")
        try:
            for s in todo:
                rec = run_one(s, settings, state["env"], state["backend"])
                done[s.key] = rec
                i += 1
                if progress:
                    progress(i, n, rec, False)
        finally:
            release_worker()
        return [done[k] for k in keys]
    sd = asdict(settings)
    with worker_pool(min(workers, len(todo))) as pool:
        pending: set[Future] = {pool.submit(_work, s.to_dict(), sd) for s in todo}
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in finished:
                    rec = f.result()
                    done[rec["key"]] = rec
                    i += 1
                    if progress:
                        progress(i, n, rec, False)
        except BaseException:
            for f in pending:
                f.cancel()
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    return [done[k] for k in keys]


def _ray_task() -> Callable[[dict[str, Any], dict[str, Any]], dict]:
    """The function a Ray worker runs: `_work`, imported where this process imports it.

    Ray puts the driver's working directory first on its workers' sys.path. From a source
    checkout that directory holds `cogagent/` without `cogagent.backends` (which exists only
    installed, through setuptools' package-dir), so the workers failed with "No module named
    'cogagent.backends'". The closure below is pickled by value (cloudpickle pickles a
    nested function so), drops that directory unless this process imports from it too, and
    only then imports cogagent."""
    ours = {os.path.abspath(p or os.curdir) for p in sys.path}
    added = [d for d in (os.path.abspath(os.curdir),) if d not in ours]

    def work(spec_d: dict[str, Any], settings_d: dict[str, Any]) -> dict:
        import os as _os
        import sys as _sys

        _sys.path[:] = [p for p in _sys.path if _os.path.abspath(p or _os.curdir) not in added]
        from cogagent.evaluation.execute import _work as run

        return run(spec_d, settings_d)

    return work


def _ray_records(todo: Sequence[EpisodeSpec], settings: EvalSettings, workers: int,
                 address: str | None) -> Iterator[dict]:
    """Each episode as a Ray task (one CPU each), its record as it finishes. The tasks
    write their files under settings.out, so on a cluster that folder must be one every
    node sees (a shared filesystem); every node needs cogagent installed."""
    try:
        import ray
    except ImportError:
        raise ExecutorError("--executor ray needs Ray: pip install \".[ray]\"") from None
    started = not ray.is_initialized()
    # a local Ray's session folder (logs, sockets) in a folder of its own, removed after
    temp = None if address or not started else tempfile.mkdtemp(prefix="cogagent-ray-")
    if started:
        safe_path_for_children()  # Ray's local processes and workers inherit it
        try:
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(num_cpus=max(workers, 1), include_dashboard=False,
                         log_to_driver=False, _temp_dir=temp)
        except Exception as e:  # Ray's own kinds (RuntimeError, ConnectionError, ...)
            _shutdown_ray(ray, temp)
            where = f"the Ray cluster at {address}" if address else "a local Ray"
            raise ExecutorError(f"--executor ray: {where} cannot start: {type(e).__name__}: "
                                f"{str(e).strip()[:300]}") from None
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(_ray_task())
        sd = asdict(settings)
        pending = [task.remote(s.to_dict(), sd) for s in todo]
        try:
            while pending:
                finished, pending = ray.wait(pending, num_returns=1)
                yield ray.get(finished[0])
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
    finally:
        if started:
            _shutdown_ray(ray, temp)


def _shutdown_ray(ray: Any, temp: str | None) -> None:
    """Stop the Ray this process started, and remove its session folder `temp`."""
    try:
        ray.shutdown()
    finally:
        if temp is not None:
            shutil.rmtree(temp, ignore_errors=True)
