"""The learner's settings, resolved and checked once: the CLI, the API and the tests all
build a LearnerConfig, and Bootstrap resolves its defaults (`resolved`) and refuses a
combination that cannot work or would be ignored (`check`), each with one line.

The seams it chooses (docs/ARCHITECTURE.md): who decides (`teacher`, `decider`: the
model, a rules teacher, the look-ahead teacher), who writes the rule (`rule_writer`),
where each family's done and quit come from (`goal_rules`), and what counts as an
episode's reward in training (`reward`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

from .curriculum import load_descriptions
from .ending import GOAL_WAYS
from .rulegen import DEFAULT_MAX_REVISIONS
from .selection import DEFAULT_SCALE
from .writers import RULE_WRITERS

DECIDERS = ("", "lookahead")
"""Who decides the steps besides a rules teacher: the model (""), or the look-ahead."""
REWARDS = ("agent", "env")
"""What tells training an episode reached its goal: `agent`, the agent's own ending (it
chose done, or quit on a task it judged impossible; the paper's reward), or `env`, the
training environment's goal checker (environment reward: said in every output)."""
TEACHERS = ("lookahead",)
"""Teachers that are not rules folders: `--teacher lookahead` is the look-ahead decider."""


class BootstrapError(RuntimeError):
    """The output folder holds a different run, or the settings cannot work."""


@dataclass
class LearnerConfig:
    """A bootstrap's settings. None means "the default", filled in by `resolved` from
    whether a model is given and its config's [learn] table."""

    scene: str = "train_kitchen"
    """The training scene: a kitchen, an AI2THOR scene, an adapter's scene, or the
    folder of TextWorld games."""
    env: str = "kitchen"
    """The environment kind (envs.env_entry: a shipped kind, a registered name, an
    entry point, module:Class)."""
    model: str = ""
    curriculum: list[str] = field(default_factory=list)
    seed: int = 0
    max_attempts: int = 6
    max_steps: int = 60
    settle: int = 1
    """Attempts in a row that must end as they should on the rules alone (no model
    decision) before a family counts as learned and its remaining attempts are skipped:
    with 1, one lucky instance (a pick and place onto an open table) ends the practice
    that another (into a closed fridge) needed."""
    scale: float = DEFAULT_SCALE
    max_revisions: int = DEFAULT_MAX_REVISIONS
    critic: bool | None = None
    """Run the critic after each family (needs a model) [default: the model config's
    [learn] critic, else on with a model]."""
    descriptions: dict[str, str] = field(default_factory=load_descriptions)
    """Family -> what its tasks mean (the curriculum file's ` -- ` part)."""
    rule_writer: str | None = None
    """`llm` (the paper's two steps) or `induce` (rules built from the decisions)
    [default: induce where a teacher decides, else llm]."""
    teacher: str = ""
    """A rules folder or shipped set that decides instead of the model ("" = none)."""
    goal_rules: str | None = None
    """"state", "rank" or "compare" (learn.ending.GOAL_WAYS): each family's done and quit
    rules from a goal condition the model gives, after which it is not offered done or
    quit for the family; "" for none [default: compare with the induce writer and a
    model, else none]."""
    decider: str | None = None
    """Who decides the steps: "" the model (or `teacher`), or "lookahead" (learn.lookahead:
    a search in copies of the training kitchen for the family's goal rule; no tokens)
    [default: the model config's [learn] decider]."""
    reward: str | None = None
    """What tells training an episode reached its goal (REWARDS) [default: agent]."""
    avoid_revisits: bool = True
    """Leave out of every step's options the moves back into a state the task has been
    in (engine.agent.Agent.revisits); off only to replay runs recorded before it."""
    drop_detours: bool = True
    """Take no evidence from the decisions an episode that reached its goal showed were
    detours (LearningSource.episode_ended); off only to replay runs recorded before it."""
    foresight: bool = True
    """Where a move would end the task by what the robot knows and its goal rules, the
    agent takes it without asking the model (learn.foresight), where induction writes
    the rules (the llm writer needs the model's exchange). On by default: alone, on three
    seeds of the default bootstrap, better sets for about as many model calls; with
    refit_forgotten, no better sets for more (benchmarks/RESULTS.md, 2026-12-25)."""
    refit_forgotten: bool = False
    """A rule that loses decisions so (or with a failed episode's) is fitted again to
    those left (Inducer.forget). Off by default: see `foresight`."""
    typed_arguments: bool = True
    """For the model's decisions, a rule's thing of a slot's kind is of the slot's type,
    or is not, as in every decision it was built from; a decision on a thing of the other
    kind starts its own rule (Inducer.typed). On by default: with foresight, on three
    seeds, more training episodes reached their goal (50 / 57 against 50 / 61) for fewer
    model calls (353 against 393), the testing kitchen 34.7 against 33.3 (RESULTS)."""
    typed_places: bool = False
    """With typed_arguments, a rule's receptacle also holds a thing of an object slot's
    type, as far as the robot knows, or does not, as in every decision it was built from
    (Inducer.typed_places)."""

    def resolved(self, has_model: bool, learn: dict[str, Any] | None = None
                 ) -> LearnerConfig:
        """The settings with every default filled in: `has_model`, whether a model is
        given; `learn`, its config's [learn] table."""
        if self.teacher == "lookahead":  # a teacher by name: the look-ahead decider
            if self.decider not in (None, "lookahead"):
                raise BootstrapError("--teacher lookahead is the look-ahead deciding; "
                                     f"--decider {self.decider or 'model'} says the "
                                     "model decides: give one of them")
            return replace(self, teacher="", decider="lookahead").resolved(has_model, learn)
        learn = (learn or {}) if has_model and not self.teacher else {}
        decider = learn.get("decider", "") if self.decider is None else self.decider
        decider = "" if decider == "model" else decider
        critic = (learn.get("critic", True) and has_model) if self.critic is None \
            else self.critic
        writer = self.rule_writer or learn.get("rule_writer") or (
            "induce" if self.teacher or decider else "llm")
        goals = (("compare" if writer == "induce" and has_model and not self.teacher else "")
                 if self.goal_rules is None else self.goal_rules)
        return replace(self, decider=decider, critic=critic, rule_writer=writer,
                       goal_rules=goals, reward=self.reward or "agent")

    def check(self, has_model: bool) -> None:
        """A BootstrapError naming what cannot work. Budgets: zero attempts would mark
        every family finished, so a later valid run on the folder would do nothing."""
        for name in ("max_attempts", "max_steps", "settle"):
            if getattr(self, name) < 1:
                raise BootstrapError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.max_revisions < 0:
            raise BootstrapError(f"max_revisions must be at least 0, got {self.max_revisions}")
        if not (math.isfinite(self.scale) and self.scale > 0):
            raise BootstrapError(f"the section scale must be a number > 0, got {self.scale}")
        for name, value, allowed, empty in (
                ("rule writer", self.rule_writer, RULE_WRITERS, ""),
                ("goal rules way", self.goal_rules, ("", *GOAL_WAYS), "none"),
                ("decider", self.decider, DECIDERS, "model"),
                ("reward", self.reward, REWARDS, "")):
            if value not in allowed:
                raise BootstrapError(f"unknown {name} {value!r}; choose one of "
                                     f"{', '.join(a or empty for a in allowed)}")
        if not has_model and not self.teacher:
            raise BootstrapError("a bootstrap needs a model or a rules teacher (--teacher)")
        if not has_model and self.goal_rules:
            raise BootstrapError("goal rules are stated by a model; give one (--model)")
        if self.decider == "lookahead" and (self.teacher or not self.goal_rules
                                            or self.rule_writer != "induce"):
            raise BootstrapError("the look-ahead decider searches for each family's goal "
                                 "rule: it needs goal rules (--goal-rules) from a model, "
                                 "the induce rule writer, and no teacher")
        if self.rule_writer == "llm" and not has_model:
            raise BootstrapError("the llm rule writer needs a model; with a teacher and no "
                                 "model use --rule-writer induce")
        if self.rule_writer == "llm" and (self.teacher or self.decider):
            raise BootstrapError("the llm rule writer continues the model's own decision; "
                                 "where a teacher decides use --rule-writer induce")
        if self.critic and not has_model:
            raise BootstrapError("the critic is a model; give one (--model) or --no-critic")

    def identity(self) -> dict[str, Any]:
        """What must match for a folder to be resumed (budgets may change)."""
        ident = {"scene": self.scene, "model": self.model, "curriculum": self.curriculum,
                 "seed": self.seed}
        if self.env != "kitchen":  # kitchen folders made before keep resuming
            ident["env"] = self.env
        if self.teacher or self.rule_writer != "llm":  # folders made before keep resuming
            ident.update(teacher=self.teacher, rule_writer=self.rule_writer)
        if self.goal_rules:
            ident["goal_rules"] = self.goal_rules
        if self.decider:
            ident["decider"] = self.decider
        if self.reward not in (None, "env"):  # folders made before were env-rewarded
            ident["reward"] = self.reward
        return ident

    def switches(self) -> dict[str, bool]:
        """The learner's ways (SWITCHES) set other than their defaults: a folder is learned
        one way (the checkpoint keeps them apart from `identity`, which folders made
        before them match)."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if f.name in SWITCHES and getattr(self, f.name) != f.default}


SWITCHES = ("avoid_revisits", "drop_detours", "foresight", "refit_forgotten",
            "typed_arguments", "typed_places")
"""The learner's on/off ways (LearnerConfig), each measured on the closed loop; one set
other than its default is kept with a run's checkpoint (LearnerConfig.switches)."""


Settings = LearnerConfig
"""The name the checkpoint code and older scripts know it by."""

__all__ = ["DECIDERS", "REWARDS", "TEACHERS", "BootstrapError", "LearnerConfig",
           "Settings"]
