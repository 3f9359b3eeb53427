"""The Python API: what the `cogagent` commands do, as functions with typed results (each
with `to_dict`). The CLI calls these, so a script and the command line behave alike.

    from cogagent import api

    rules = api.load_rules("handwritten")
    episode = api.run_episode("slice a/an apple", scene="test_kitchen", rules=rules)
    print(episode.success, episode.to_dict())
    taught = api.bootstrap("runs/taught", teacher="handwritten", budget="quick",
                           max_steps=40)
    results = api.evaluate("runs/eval", rules=taught.out, tasks=["find"], trials=1)
    print(results.rows[0]["success"], "of", results.rows[0]["trials"])

Errors are the package's own: RuleError, SceneError, BackendError, BootstrapError,
EvalError, UserFileError, each with a message for a person.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .envs import default_scene, env_kind, open_env
from .usage import Usage

if TYPE_CHECKING:
    from .learn.config import LearnerConfig

__all__ = ["BootstrapSummary", "EvalResults", "RuleSet", "bootstrap", "evaluate",
           "load_model", "load_rules", "open_env", "run_episode"]


@dataclass
class RuleSet:
    """A rules folder opened read-only: its rules, facts and end conditions."""

    path: Path
    memory: Any
    """productions.memory.ProceduralMemory: iterate for the rules."""
    world: Any
    end_conditions: dict[str, str]

    def to_dict(self) -> dict[str, Any]:
        return {"path": str(self.path),
                "rules": [{"name": p.name, "family": p.family, "description": p.description,
                           "utility": p.utility, "count": p.count,
                           "source": p.source_text()} for p in self.memory],
                "facts": dict(self.world.facts), "end_conditions": dict(self.end_conditions)}


def load_rules(rules: str | Path | None = None, *, allow_python: bool = False) -> RuleSet:
    """A shipped rule set by name (`handwritten`, `bootstrapped`) or a rules folder; None:
    the default set. Python rules (code) load only with `allow_python`."""
    from .productions.memory import load_ruleset, ruleset_path

    path = ruleset_path(rules)
    memory, world, ends = load_ruleset(path, python="run" if allow_python else "refuse")
    return RuleSet(path, memory, world, ends)


def load_model(model: str | Path, record_to: str | Path | None = None):
    """A backend by model id (`cogagent models`) or TOML path; every call recorded to
    `record_to` (JSONL) if given."""
    from .backends import load_backend

    return load_backend(model, record_to=record_to)


def _rules_path(rules: RuleSet | str | Path | None) -> str | Path | None:
    return rules.path if isinstance(rules, RuleSet) else rules


def run_episode(task: str, *, scene: str | None = None,
                rules: RuleSet | str | Path | None = None, model: Any = None,
                agent: str = "bootstrapped", env: Any = None, seed: int | None = None,
                max_steps: int = 100, on_step: Callable[[Any], None] | None = None,
                allow_python: bool = False, learn: str | Path | None = None):
    """One episode of `task` (`cogagent run`): the bootstrapped agent on `rules` (asking
    `model`, an id or a loaded backend, where no rule applies; learning nothing), or the
    action-only baseline (`agent="action-only"`, needs a model). `env`: an open
    environment, or a kind as `--env` takes it (envs.env_kind: `kitchen`, `textworld`,
    `ai2thor`, a user's adapter; for TextWorld `scene` is the game file). `scene`
    defaults to the testing kitchen, "" for a user's adapter (envs.default_scene).
    `learn`: a folder the bootstrapped agent learns in while it works (learn.working: its
    rules, the model's decisions chunked into them; a new folder starts as a copy of
    `rules`, or empty without them). Returns
    engine.agent.EpisodeResult (`success`, `ended_by`, `steps`, `usage`, `trace`,
    `to_dict()`)."""
    from .learn.runner import run_task
    from .learn.working import WorkLearner

    if learn is not None and model is None:
        raise ValueError("--learn needs --model: the model decides where no rule applies")
    if learn is not None and agent != "bootstrapped":
        raise ValueError("--learn is for the bootstrapped agent (the action-only agent has "
                         "no rules to learn)")
    backend = load_model(model) if isinstance(model, (str, Path)) else model
    learner = WorkLearner(learn, backend, rules=_rules_path(rules)) \
        if learn is not None else None
    own = env is None or isinstance(env, str)
    if scene is None:
        from .sim.kitchen import KitchenSim

        scene = default_scene(env_kind(env) if own else
                              "kitchen" if isinstance(env, KitchenSim) else "")
    environment = open_env(env or "kitchen") if own else env
    try:
        result = run_task(environment, scene, task, agent=agent,
                          rules_dir=_rules_path(rules), backend=backend, seed=seed,
                          max_steps=max_steps, on_step=on_step,
                          python="run" if allow_python else "refuse", learner=learner)
        if learner is not None:
            learner.commit(learner.next_key(), result)
        return result
    finally:
        if own:
            environment.close()


@dataclass
class BootstrapSummary:
    """What a bootstrap left in `out` (a rules folder: `load_rules(out)`)."""

    out: Path
    rules: int
    reward: str
    """`agent` (the agent's own done) or `env` (the training kitchen's goal checker)."""
    decider: str
    """Who decided the steps: a model id, `teacher:FOLDER`, or `lookahead`."""
    families: dict[str, dict[str, Any]]
    """Family -> {"result": "learned" | "budget", ...}."""
    episodes: int
    llm_calls: int
    prompt_tokens: int
    completion_tokens: int
    seconds: float
    """Model time, not wall time."""

    @property
    def usage(self) -> Usage:
        return Usage(self.llm_calls, self.prompt_tokens, self.completion_tokens)

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "out": str(self.out)}


def bootstrap(out: str | Path, *, model: Any = None, teacher: str | None = None,
              rule_writer: str | None = None, budget: str = "default",
              scene: str | None = None, curriculum: str | Path | None = None,
              seed: int = 0, max_attempts: int | None = None, max_steps: int | None = None,
              settle: int | None = None, max_revisions: int | None = None,
              section_scale: float | None = None,
              critic: bool | None = None, record: str | Path | None = None,
              goal_rules: str | None = None, decider: str | None = None,
              decide: str | None = None, reward: str | None = None,
              env: str = "kitchen", games: str | Path | None = None,
              foresight: bool | None = None, typed_arguments: bool | None = None,
              typed_places: bool | None = None,
              progress: Callable[[str], None] = lambda line: None,
              watch: Any = None) -> BootstrapSummary:
    """Learn rules into `out` (`cogagent bootstrap`; an existing folder resumes). `model`:
    an id or a loaded backend (default: the bootstrap model; none with a `teacher`, a
    rules folder that decides instead). `budget` names the limits (learn.budgets.BUDGETS);
    `max_*` override one; `settle`, attempts in a row on the rules alone before a family
    counts as learned (LearnerConfig.settle, default 1). The seams and their defaults are
    learn.config.LearnerConfig's:
    `goal_rules` ("state", "rank", "compare" or "" for none), `decider` ("model" or "lookahead"),
    `rule_writer` ("llm" or "induce"), `critic`, `reward` ("agent": the agent's own
    done, the paper's; "env": the training kitchen's goal checker), `foresight`,
    `typed_arguments`, `typed_places` (LearnerConfig's, for the model's decisions); None
    leaves each to its default (the model config's [learn] table, what was measured for
    that model).
    `teacher="lookahead"` is the look-ahead teacher (a search that sees the training
    kitchen's hidden state; the model ranks the goals it searches for). `decide` replaces
    the model config's [decide] (learn.decide.DecideConfig.parse). The settings are
    checked before any model loads (a BootstrapError). `progress` gets the run's lines;
    `watch` (learn.progress) its events.

    `env`: where it learns (envs.env_entry): `kitchen` (the default; `scene` a kitchen,
    default train_kitchen), `textworld` (`games`, a folder of games, is the task source),
    `ai2thor` (`scene` an AI2THOR scene), or a user's adapter (a registered name, an
    installed package's `cogagent.envs` entry point, or `module:Class`; `scene` is given
    to its reset, default ""). The look-ahead decider needs Environment.copy(): refused
    for an environment that cannot be copied."""
    from .backends import BOOTSTRAP_MODEL
    from .learn.bootstrap import Bootstrap
    from .learn.config import TEACHERS

    kind, scene, tasks = _bootstrap_env(env, scene, games, seed)
    settings = _learner_settings(
        kind, scene, budget=budget, curriculum=curriculum, teacher=teacher, seed=seed,
        max_attempts=max_attempts, max_steps=max_steps, max_revisions=max_revisions,
        section_scale=section_scale, critic=critic, rule_writer=rule_writer,
        goal_rules=goal_rules, decider=decider, reward=reward)
    switches = {"foresight": foresight, "typed_arguments": typed_arguments,
                "typed_places": typed_places}
    settings = replace(settings, **{k: v for k, v in switches.items() if v is not None})
    if settle is not None:
        settings = replace(settings, settle=settle)
    if model is None and (not teacher or teacher in TEACHERS):  # the look-ahead's goals
        model = BOOTSTRAP_MODEL
    config, way = _model_config(model, decide)
    resolved = settings.resolved(config is not None, config.learn if config else {})
    resolved.check(config is not None)  # said before the model loads
    if resolved.decider == "lookahead" and kind != "kitchen":
        _copyable(kind)
    environment = None if kind == "kitchen" else _open_training_env(kind)
    try:
        if environment is not None and tasks is None:
            from .learn.tasks import SceneTasks

            tasks = SceneTasks([scene])
        elif tasks is not None:
            tasks = tasks()  # the games read now: their Frotz processes closed after
        backend = load_model(model, record) if isinstance(model, (str, Path)) else model
        if backend is not None:
            settings.model = backend.config.id
            if way is not None:
                backend.config = replace(backend.config, decide=way.table())
        s = Bootstrap(out, backend, settings, env=environment, tasks=tasks,
                      progress=progress, watch=watch).run()
    finally:
        if environment is not None:
            environment.close()
    kept = {f.name: s[f.name] for f in fields(BootstrapSummary)}
    return BootstrapSummary(**{**kept, "out": Path(s["out"])})


def _learner_settings(kind: str, scene: str, *, budget: str,
                      curriculum: str | Path | None, teacher: str | None, seed: int,
                      max_attempts: int | None, max_steps: int | None,
                      max_revisions: int | None, section_scale: float | None,
                      critic: bool | None, rule_writer: str | None, goal_rules: str | None,
                      decider: str | None, reward: str | None) -> LearnerConfig:
    """The learn.config.LearnerConfig that bootstrap's arguments ask for: the budget's
    limits with the `max_*` overrides, the curriculum read, a teacher folder tried;
    a BootstrapError for what does not fit, said before any model loads."""
    from .learn.bootstrap import BootstrapError
    from .learn.budgets import BUDGETS
    from .learn.config import TEACHERS, LearnerConfig
    from .learn.curriculum import load_curriculum, load_descriptions
    from .learn.selection import DEFAULT_SCALE

    if budget not in BUDGETS:
        raise BootstrapError(f"unknown budget {budget!r}; choose one of {', '.join(BUDGETS)}")
    limits = BUDGETS[budget]
    try:
        families = load_curriculum(curriculum)
        descriptions = load_descriptions(curriculum)
    except (OSError, ValueError) as e:
        raise BootstrapError(str(e)) from None
    if teacher is not None and teacher not in TEACHERS:  # "" is no teacher: an error
        from .learn.teacher import RulesTeacher

        try:
            RulesTeacher(teacher)  # a bad folder is said now, before any model loads
        except (OSError, ValueError) as e:
            raise BootstrapError(f"--teacher: {e}") from None
    return LearnerConfig(
        scene=scene, env=kind, curriculum=families, seed=seed,
        max_attempts=limits.max_attempts if max_attempts is None else max_attempts,
        max_steps=limits.max_steps if max_steps is None else max_steps,
        max_revisions=limits.max_revisions if max_revisions is None else max_revisions,
        scale=DEFAULT_SCALE if section_scale is None else section_scale, critic=critic,
        descriptions=descriptions, rule_writer=rule_writer, teacher=teacher or "",
        goal_rules=goal_rules, decider=decider, reward=reward)


def _model_config(model: Any, decide: str | None) -> tuple[Any, Any]:
    """The model's config (None with no model), read without loading the model, and the
    way of asking `decide` sets in place of its [decide] (None: the config's own); a
    BootstrapError for a `decide` without a model or one that does not parse."""
    from .backends import get_config
    from .learn.bootstrap import BootstrapError
    from .learn.decide import DecideConfig

    config = (get_config(model) if isinstance(model, (str, Path))
              else model.config if model is not None else None)
    if decide and config is None:
        raise BootstrapError("--decide says how a model is asked; give one (--model)")
    try:
        way = DecideConfig.parse(config.decide, decide) if decide else None
    except ValueError as e:
        raise BootstrapError(f"--decide: {e}") from None
    return config, way


def _bootstrap_env(env: str, scene: str | None, games: str | Path | None, seed: int = 0
                   ) -> tuple[str, str, Any]:
    """The environment kind as the checkpoint names it, the training scene, and (TextWorld)
    the maker of its task source, its tasks in the order `seed` shuffles; a
    BootstrapError naming what does not fit."""
    from .envs import UnknownEnvError, default_scene, env_kind
    from .learn.bootstrap import BootstrapError

    try:
        kind = env_kind(env)
    except UnknownEnvError as e:
        raise BootstrapError(f"--env: {e}") from None
    if games is not None and kind != "textworld":
        raise BootstrapError("--games is the task source of --env textworld; for "
                             f"--env {kind} give --scene")
    if kind == "textworld":
        from .evaluation.protocol import find_games
        from .learn.tasks import GameTasks

        if games is None:
            raise BootstrapError("--env textworld learns in TextWorld games: give --games "
                                 "DIR (make games with `python -m cogagent.sim.tw_games`)")
        if scene is not None:
            raise BootstrapError("--env textworld: the games are the task source (--games);"
                                 " leave --scene out")
        try:
            found = find_games(games)
        except FileNotFoundError as e:
            raise BootstrapError(str(e)) from None
        return kind, str(Path(games).resolve()), lambda: GameTasks(found, seed)
    if kind == "ai2thor" and scene is None:
        raise BootstrapError("--env ai2thor: give the training scene (--scene FloorPlan1, "
                             "...)")
    return kind, default_scene(kind, "train_kitchen") if scene is None else scene, None


def _copyable(kind: str) -> None:
    """The look-ahead's refusal, before anything loads: its search needs copies."""
    from .envs import UnknownEnvError, env_class
    from .learn.bootstrap import BootstrapError
    from .sim.types import Environment

    try:
        cls = env_class(kind)
    except (UnknownEnvError, ImportError) as e:
        raise BootstrapError(str(e)) from None
    if cls.copy is Environment.copy:
        why = cls.COPY_UNSUPPORTED or "it declares no copy()"
        raise BootstrapError(f"the look-ahead decider searches in copies of the world, and "
                             f"the {kind} environment cannot be copied ({why}); let the "
                             "model decide (leave out --decider/--teacher lookahead)")


def _open_training_env(kind: str) -> Any:
    from .envs import UnknownEnvError, open_env
    from .learn.bootstrap import BootstrapError

    try:
        return open_env(kind)
    except (UnknownEnvError, ImportError) as e:
        raise BootstrapError(str(e)) from None


@dataclass
class EvalResults:
    """An evaluation's results.json: a row per task and agent, t-tests, settings."""

    rows: list[dict[str, Any]]
    """`task`, `agent`, `model`, `trials`, `success`, `success_without_llm`, `mean_steps`,
    `mean_tokens`, `impossible`, ... (README, Evaluation)."""
    ttest: dict[str, Any]
    episodes: int
    settings: dict[str, Any]
    raw: dict[str, Any] = field(repr=False, default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return dict(self.raw)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EvalResults:
        return cls(rows=list(d.get("results", [])), ttest=dict(d.get("ttest") or {}),
                   episodes=int(d.get("episodes", 0)), settings=dict(d.get("settings") or {}),
                   raw=d)


def evaluate(out: str | Path, *, rules: RuleSet | str | Path | None = None,
             progress: Callable[..., None] | None = None,
             log: Callable[[str], None] | None = None, **options: Any) -> EvalResults:
    """Run (or resume) the paper's protocol into `out` (`cogagent eval`). `options` are
    evaluation.api.EvalRequest's fields: model, replay, record, scene, agents, workers,
    seed, env, games, tasks, trials, max_steps, allow_python, learn (a folder the
    bootstrapped agent learns in, episode after episode: learn.working)."""
    from .evaluation import api as eval_api

    req = eval_api.EvalRequest(out=out, rules=_rules_path(rules), **options)
    kwargs = {"log": log} if log is not None else {}
    return EvalResults.from_dict(eval_api.evaluate(req, progress=progress, **kwargs))
