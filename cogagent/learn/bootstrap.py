"""The bootstrapping loop over a curriculum, checkpointed after every episode.

For each family: pose an instance from the environment's task source (learn.tasks:
filled at random from the training scene, or a TextWorld game's valid task), run the
agent with the learning source (it asks the model where no rule applies or a cycle is
found, and learns rules), learn utilities, and repeat until an instance ends `done`
with no LLM call, or the attempt budget runs out (reported); a family the environment
has nothing to pose on is reported as not posed. Then the critic summarises the
family's end condition and keeps, modifies or removes its rules.

Output folder (also a rules folder `cogagent run --rules DIR` reads):
    rules/*.rule, utilities.json   procedural memory (written as it is learned)
    world_knowledge.json           the oracle's answers
    end_conditions.json            the critic's end condition per family
    ledger.jsonl                   every LLM call: purpose, task, tokens, seconds, cost
    logs/llm.jsonl                 every exchange: messages, reply, tokens
    logs/events.jsonl              rules learned / discarded / removed / modified
    logs/steps.jsonl               every step of every episode
    state.json                     the checkpoint: settings, finished episodes, and
                                   what the learner had written by then
    made_by.txt                    `bootstrap` (outdir: no other command writes here)
Re-running on the same folder resumes; a killed run loses at most the episode in
progress: what it learned is rolled back to the last checkpoint, its lines in the logs
and ledger are cut off, and the episode runs again, so no utility update counts twice
and no log line appears twice.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from ..atomic import remove_stale_temps, write_json
from ..backends import Backend, TokenLedger
from ..engine.agent import EpisodeResult
from ..engine.episode import run_episode
from ..knowledge.environment import EnvironmentKnowledge
from ..knowledge.world import WorldKnowledge
from ..outdir import claim
from ..productions.memory import ProceduralMemory
from ..sim.kitchen import KitchenSim
from ..sim.types import Environment
from ..usage import Usage
from ..userfile import read_json
from .caller import ModelCaller
from .checkpoint import NOTHING_LEARNED, is_learned, learned, roll_back
from .config import DECIDERS, BootstrapError, LearnerConfig, Settings
from .critic import critique_family
from .deciders import Decider, ModelDecider
from .edits import MemoryEdits
from .ending import GoalLearner, load_goals
from .history import DecisionHistory
from .log import RunLog
from .lookahead import LookAhead
from .oracle import llm_oracle
from .progress import Watch
from .sources import LearningSource
from .tasks import ABSENT_EVERY, NotPosable, SceneTasks, TaskSource, absent_attempt
from .teacher import RulesTeacher
from .writers import ModelWriter, RuleWriter, induction_writer

STATE_VERSION = 1


@dataclass
class EpisodeRecord:
    """One bootstrap episode as the checkpoint (state.json) keeps it. On disk the keys
    are flat, the usage spelt out as Usage.to_record writes it (`llm_calls`, ...), so
    checkpoints written before stay resumable."""

    family: str
    attempt: int
    task: str
    ended_by: str
    steps: int
    usage: Usage
    seconds: float
    success: bool | None
    rules_learned: int
    rules_total: int
    decisions: int = 0
    """Steps decided by the model or the teacher (0: the rules alone finished it)."""
    achieved_at_start: bool = False
    """The family's goal held at the task's start (GoalLearner.before_episode: a task
    posed achieved already, which the goal rule ends at once)."""

    def to_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "usage"}
        if not self.achieved_at_start:  # as checkpoints written before have it
            del d["achieved_at_start"]
        return {**d, **self.usage.to_record()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EpisodeRecord:
        """A checkpoint's record; one written before `decisions` was kept counts its
        model calls as its decisions."""
        usage = Usage.from_record(d)
        names = {f.name for f in fields(cls)} - {"usage"}
        given = {k: v for k, v in d.items() if k in names}
        given.setdefault("decisions", usage.calls)
        return cls(usage=usage, **given)


def _is_record(x: Any) -> bool:
    """Whether a checkpoint's episode reads as an EpisodeRecord."""
    try:
        EpisodeRecord.from_dict(x)
    except (AttributeError, TypeError, ValueError):
        return False
    return True


def episode_seed(seed: int, family_index: int, attempt: int) -> int:
    return seed * 10_000 + family_index * 100 + attempt


def settled_run(episodes: Iterable[EpisodeRecord]) -> int:
    """How many of a family's last attempts in a row ended done or quit with no model
    decision (LearnerConfig.settle). An attempt whose task was posed achieved already
    (`achieved_at_start`) taught nothing and is passed over."""
    n = 0
    for e in episodes:
        if not e.achieved_at_start:
            n = n + 1 if e.decisions == 0 and e.ended_by in ("done", "quit") else 0
    return n


class Bootstrap:
    def __init__(self, out: str | Path, backend: Backend | None, settings: LearnerConfig, *,
                 env: Environment | None = None, tasks: TaskSource | None = None,
                 progress: Callable[[str], None] = lambda s: None,
                 watch: Watch | None = None):
        settings = settings.resolved(backend is not None,
                                     backend.config.learn if backend is not None else {})
        settings.check(backend is not None)
        self.out = Path(out)
        self.settings = settings
        self.progress = progress
        self.watch = watch or Watch()
        """Told of each attempt, step, model call and learning event (learn.progress)."""
        self.env = env or KitchenSim()
        self.tasks = tasks or SceneTasks([settings.scene])
        """Where the attempts come from (learn.tasks): the scene's world, or the games'."""
        claim(self.out, "bootstrap")  # none of another command's, no link out of it
        remove_stale_temps(self.out)
        self.state_path = self.out / "state.json"
        self.state = self._load_state()
        self._roll_back()
        self.log = RunLog(self.out / "logs")
        self.ledger = TokenLedger(self.out / "ledger.jsonl", run=str(self.out.name))
        (self.out / "logs").mkdir(exist_ok=True)
        for f in ("ledger.jsonl", "logs/llm.jsonl"):  # there, if empty, with no model call
            (self.out / f).touch()
        self.call = ModelCaller(backend, self.ledger, self.log) if backend is not None \
            else None
        self.log.listeners.append(self.watch.event)
        if self.call is not None:
            self.call.watch = self.watch
        self.memory = (ProceduralMemory.load(self.out) if (self.out / "rules").is_dir()
                       else ProceduralMemory())
        self.memory.path = self.out
        self.edits = MemoryEdits(self.memory)
        """Every change the learner makes to the rules goes through here (learn.edits)."""
        self._task = ""
        self.world = WorldKnowledge.load(
            self.out / "world_knowledge.json",
            oracle=llm_oracle(self.call, lambda: self._task) if self.call else None)
        self.history = DecisionHistory(self.out / "decisions.jsonl")
        self.end_conditions: dict[str, str] = dict(self.state.get("end_conditions", {}))
        self.goals = (GoalLearner(self.call, self.memory, self.world, settings.descriptions,
                                  load_goals(self.state.get("goals")),
                                  way=settings.goal_rules, edits=self.edits)
                      if settings.goal_rules and self.call is not None else None)
        self.decider = self._decider()
        self.writer = self._writer()

    def _decider(self) -> Decider:
        """Who decides the steps (learn.deciders), as the settings say."""
        s = self.settings
        if s.teacher:
            return RulesTeacher(s.teacher)
        if s.decider == "lookahead":
            assert self.goals is not None
            return LookAhead(self.env, self.goals.goal, s.curriculum,
                             subtask_steps=s.max_steps)
        assert self.call is not None
        return ModelDecider(self.call, s.curriculum, end_conditions=self.end_conditions,
                            descriptions=s.descriptions, scale=s.scale,
                            ending_families=self.goals.ending_families
                            if self.goals is not None else set,
                            achieved=self.goals.achieved if self.goals is not None else None,
                            # the llm writer writes a rule from the model's exchange
                            foresight=s.foresight and s.rule_writer == "induce")

    def _writer(self) -> RuleWriter:
        """Who writes the rules (learn.writers), as the settings say."""
        s = self.settings
        if s.rule_writer == "induce":
            return induction_writer(self.decider, self.memory, s.curriculum, self.out,
                                    self.history, self.log, self.edits,
                                    typed=s.typed_arguments, typed_places=s.typed_places)
        assert self.call is not None
        return ModelWriter(self.call, s.curriculum, self.history, self.log, scale=s.scale,
                           max_revisions=s.max_revisions)

    # ------------------------------------------------------------ checkpoint
    def _load_state(self) -> dict[str, Any]:
        switches = self.settings.switches()
        fresh = {"version": STATE_VERSION, "settings": self.settings.identity(),
                 "episodes": [], "families": {}, "end_conditions": {}}
        if switches:
            fresh["switches"] = switches
        if not self.state_path.exists():
            return fresh
        state = read_json(self.state_path, "bootstrap checkpoint")
        if not isinstance(state, dict) or not isinstance(state.get("episodes"), list) \
                or not isinstance(state.get("families"), dict):
            raise BootstrapError(f"{self.state_path}: not a checkpoint cogagent wrote; use "
                                 "another --out folder")
        if not is_learned(state.get("learned", NOTHING_LEARNED)) \
                or not all(_is_record(e) for e in state["episodes"]):
            raise BootstrapError(f"{self.state_path}: not a checkpoint cogagent wrote; use "
                                 "another --out folder")
        if state.get("settings") != self.settings.identity():
            raise BootstrapError(
                f"{self.out} holds a bootstrap with other settings "
                f"({state.get('settings')}); use another --out folder, or the same "
                f"--scene/--model/--curriculum/--seed to resume it")
        if state.get("switches", {}) != switches:
            raise BootstrapError(
                f"{self.out} was learned with the learner's switches "
                f"{state.get('switches', {}) or 'at their defaults'}, not "
                f"{switches or 'at their defaults'}; use another --out "
                f"folder, or the same switches to resume it")
        return state

    def _roll_back(self) -> None:
        """Put what the learner wrote back as the last checkpoint left it: an episode
        killed since then wrote what it learned (rules, utility updates, facts, decisions),
        and it runs again from its start, so keeping that would count it twice."""
        roll_back(self.out, self.state.get("learned"))  # None: a fresh folder

    def _save_state(self) -> None:
        self.state["end_conditions"] = self.end_conditions
        if self.goals is not None:
            self.state["goals"] = {f: g.to_dict() for f, g in self.goals.goals.items()}
        self.memory.save_utilities()
        self.world.save()  # written even when no fact was asked (the folder's layout)
        self.state["learned"] = learned(self.out)
        write_json(self.state_path, self.state)
        write_json(self.out / "end_conditions.json", self.end_conditions)

    # ------------------------------------------------------------------ run
    def run(self) -> dict[str, Any]:
        s = self.settings
        families = s.curriculum
        source = LearningSource(self.decider, self.writer, call=self.call, families=families,
                                history=self.history, log=self.log,
                                drop_detours=s.drop_detours,
                                refit=s.refit_forgotten)
        self._save_state()  # the folder says what run it holds from the first moment
        if self.state["episodes"]:
            self.progress(f"resuming {self.out}: {len(self.state['episodes'])} episodes "
                          f"done, {len(self.memory)} rules")
        self.watch.begin(self._attempts_left(), s.max_steps)
        for fi, family in enumerate(families):
            status = self.state["families"].get(family, {})
            if status.get("critic_done") or (status.get("result") and not s.critic):
                continue
            if not status.get("result"):
                self._train_family(fi, family, source)
            if self.state["families"].get(family, {}).get("result") == "not_posed":
                continue  # no episode of it: nothing for the critic
            if s.critic and self.call is not None:
                self._critic(family, families)
        return self.summary()

    def _attempts_left(self) -> dict[str, int]:
        """The attempts each family may still run (the estimate of the time left)."""
        s, state = self.settings, self.state
        return {f: 0 if state["families"].get(f, {}).get("result") else
                max(s.max_attempts - sum(e["family"] == f for e in state["episodes"]), 0)
                for f in s.curriculum}

    def _train_family(self, fi: int, family: str, source: LearningSource) -> None:
        s = self.settings
        done = [e for e in self.state["episodes"] if e["family"] == family]
        # A run killed between an episode's checkpoint and the family's result resumes
        # here: an attempt already on record may have met the criterion.
        settled = settled_run(map(EpisodeRecord.from_dict, done))
        result = "learned" if settled >= s.settle else "budget"
        free = self.decider.free  # a decider that costs no tokens
        first = (s.max_attempts + 1 if result == "learned" and not free
                 else len(done) + 1)
        for attempt in range(first, s.max_attempts + 1):
            seed = episode_seed(s.seed, fi, attempt)
            try:
                posed = self.tasks.pose(self.env, family, fi, attempt, seed)
            except NotPosable as e:  # nothing of the family in this environment
                self.state["families"][family] = {"result": "not_posed", "why": str(e)}
                self.watch.family_done(family)
                self._save_state()
                self.progress(f"[{fi + 1}/{len(s.curriculum)} {family}] not posed: {e}")
                return
            obs, task, absent = posed.observation, posed.task, posed.absent
            self._task = task
            trivial = False
            if self.goals is not None:
                start = EnvironmentKnowledge()
                start.update(obs)
                trivial = self.goals.before_episode(family, task, start)
            if self.call is not None:
                self.call.take_usage()  # an episode's token counts start from zero
            before = len(self.memory)
            self.progress(f"[{fi + 1}/{len(s.curriculum)} {family}] attempt {attempt}/"
                          f"{s.max_attempts}: {task}")
            self.watch.episode(family, attempt, task)
            ep = run_episode(self.env, posed.scene, task, self.memory, world=self.world,
                             source=source, seed=seed, agent_seed=seed,
                             supervisor=source.supervisor(),
                             max_steps=s.max_steps, learn_utilities=True,
                             score=s.reward == "env",
                             end_conditions=self.end_conditions,
                             avoid_revisits=s.avoid_revisits,
                             on_step=lambda r, a=attempt, t=task: self._on_step(family, a, t, r))
            source.episode_ended(ep.success if s.reward == "env"
                                 else ep.ended_by in ("done", "quit"))
            if self.goals is not None:
                self.goals.after_episode(family, task, ep.ended_by,
                                         ep.trace[-1].production if ep.trace else None,
                                         ep.success, ep.knowledge)
            rec = EpisodeRecord(family=family, attempt=attempt, task=task,
                                ended_by=ep.ended_by, steps=ep.steps, usage=ep.usage,
                                seconds=round(ep.seconds, 2), success=ep.success,
                                rules_learned=len(self.memory) - before,
                                rules_total=len(self.memory), decisions=ep.decisions,
                                achieved_at_start=trivial)
            self.state["episodes"].append(rec.to_dict())
            self._save_state()
            self.progress(self._episode_line(ep, rec))
            self.watch.episode_done(family, attempt)
            if not trivial:  # posed achieved already: nothing learned (settled_run)
                settled = settled + 1 if ep.decisions == 0 \
                    and ep.ended_by == ("quit" if absent else "done") else 0
            if settled >= s.settle:
                result = "learned"
                if not free:  # a teacher costs nothing: every attempt is run
                    break
        eps = [e for e in self.state["episodes"] if e["family"] == family]
        if eps and all(e["ended_by"] == "no_reply" for e in eps):
            raise BootstrapError(
                f"every attempt at {family!r} ended because the model's replies broke the "
                f"format each time it was asked; nothing can be learned from this model "
                f"(try it with `cogagent models check {s.model}`)")
        self.state["families"][family] = {"result": result}
        self.watch.family_done(family)
        self._save_state()
        if result == "budget":
            which = "no attempt" if s.settle == 1 else f"no {s.settle} attempts in a row"
            self.progress(f"    {family}: {which} finished on the rules alone within "
                          f"{s.max_attempts} attempts")

    def _episode_line(self, ep: EpisodeResult, rec: EpisodeRecord) -> str:
        """The progress line under an attempt: how it ended, who decided how many steps,
        its model calls and tokens, the rules it left, and whose reward judged it."""
        s = self.settings
        decider = ("the teacher" if s.teacher else "the look-ahead" if s.decider
                   else "the model")
        return (f"    {ep.ended_by} in {ep.steps} steps, {ep.decisions} decided by "
                f"{decider}, "
                f"{ep.usage.calls} LLM calls, {ep.usage.tokens} tokens, "
                + (f"{rec.rules_learned} rules learned" if rec.rules_learned >= 0
                   else f"{-rec.rules_learned} fewer rules")
                + f" ({rec.rules_total} in all), "
                + ("the agent's reward: no goal checker asked"
                   if ep.success is None else
                   f"goal {'reached' if ep.success else 'not reached'} "
                   "(environment reward)"))

    def _on_step(self, family: str, attempt: int, task: str, r) -> None:
        self.watch.step(r.llm)
        self.log.step({"family": family, "attempt": attempt, "task": task, **r.to_dict()})
        if r.llm:
            self.progress(f"    step {r.step} (LLM): {r.action}"
                          + ("" if r.success else f" -> failed: {r.error}"))

    def _critic(self, family: str, families: list[str]) -> None:
        self._task = family
        crit = critique_family(self.call, family, families, self.memory, self.log,
                               scale=self.settings.scale)
        self.call.take_usage()  # the critic's calls belong to no episode
        if crit is not None:
            self.end_conditions[family] = crit.end_condition
            removed = [n for n, (k, _) in crit.verdicts.items() if k == "remove"]
            self.progress(f"    critic: end condition {crit.end_condition!r}; removed "
                          f"{len(removed)}, modified "
                          f"{sum(k == 'modify' for k, _ in crit.verdicts.values())}")
        self.state["families"].setdefault(family, {})["critic_done"] = True
        self._save_state()

    def summary(self) -> dict[str, Any]:
        """The whole run's totals, earlier sessions of a resumed run included."""
        totals = TokenLedger.load(self.ledger.path).totals() if self.ledger.path and \
            self.ledger.path.exists() else self.ledger.totals()
        return {"out": str(self.out), "rules": len(self.memory),
                "reward": self.settings.reward, "decider": self.decider.name,
                "families": self.state["families"], "episodes": len(self.state["episodes"]),
                **totals.to_record(), "seconds": round(totals.seconds, 1)}


__all__ = ["ABSENT_EVERY", "DECIDERS", "Bootstrap", "BootstrapError", "EpisodeRecord",
           "LearnerConfig", "Settings", "absent_attempt"]
