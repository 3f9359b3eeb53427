"""Ways of asking the model for one option, chosen by config (`[decide]` in the model TOML,
`--decide` on the command line), all answering the same DecisionRequest:

* `sections`: the paper's sectioned reply (selection.select_action), for capable models.
* `option`: the reply constrained to one legal option, nothing else (no chain of thought).
* `score`: no generation. The options are grouped by kind (their template: `motor action:
  move to <receptacle>`, a subtask family, done, quit) and the model's log-probability of
  each kind as the reply picks one, then of each value of its slots in turn (a choice
  among few, not among 300 filled-in subtasks); the backend evaluates the prompt once and
  reuses its KV prefix for every candidate. Normalisations: `sum` (total log-probability),
  `mean` (per token), `pmi` (minus its log-probability after a content-free prompt,
  cached per candidate).

Every way returns a legal option or None, and every call goes to the token ledger (a
scoring call's evaluated tokens count as prompt tokens). A backend that cannot score (an
OpenAI-compatible server without `score = "echo"`: no prompt log-probabilities) falls back
to `option`, with a note in the run log and on standard error, once.
"""

from __future__ import annotations

import math
import re
import sys
from collections import Counter
from dataclasses import dataclass
from functools import cache
from typing import Any

from ..backends import Choice, Completion, Message
from ..engine.agent import DecisionRequest
from ..productions.base import (
    DONE,
    MOTOR_PREFIX,
    QUIT,
    SUBTASK_PREFIX,
    Situation,
    family_regex,
    task_variables,
)
from ..productions.predicates import PREDICATES
from ..sim.catalog import normalize_type
from ..sim.families import task_family
from ..usage import Usage
from .caller import ModelCaller
from .curriculum import describe_task
from .prompts import bullet, knowledge_fields, render, system_prompt, template
from .selection import ActionChoice, Options, build_options, select_action

WAYS = ("sections", "option", "score")
PROMPTS = ("paper", "compact", "listed", "examples")
NORMALISATIONS = ("sum", "mean", "pmi", "yesno")
"""How `score` compares candidates: the reply's log-probability summed, per token, against
a content-free prompt (PMI), or, for the kind of option, log P(yes) - log P(no) to
"should the robot now <kind>?" (`yesno`; slot values then as `sum`)."""
OPTION_REPLY_TOKENS = 60
"""Enough for the longest filled-in option (about 30 tokens) and the end of the turn."""
CONTENT_FREE = "Choose one option for the robot."
"""The user message of the PMI prior: the same system prompt, no situation."""
THINGS_SHOWN = 4
"""Objects listed in the compact prompt: the task's first, then others in view."""
UNEXPLORED_SHOWN = 2
RECEPTACLES_SHOWN = 5
"""Receptacles listed: the current one, the task's that are unexplored or hold things,
the nearest unexplored, the task's others; the rest are counted."""
CONTENTS_SHOWN = 3
HISTORY_COMPACT = 3
EXAMPLE_SITUATION = "=== situation"
EXAMPLE_ANSWER = "=== answer"
"""The markers of prompts/decide_examples.txt (benchmarks/make_examples.py writes it)."""
SHORT_PROMPTS = ("compact", "listed", "examples")
"""The prompts that name things by ShortIds."""
LISTED_PROMPTS = ("listed", "examples")
"""The prompts that list filled options (and leave out the subtasks achieved already)."""


PAPERS_WAY = {"way": "sections", "prompt": "paper"}
"""The [decide] table of the paper's path (what a config without one asks): the way the
paper-path recordings in tests/data were made, which their replays name."""


@dataclass(frozen=True)
class DecideConfig:
    way: str = "sections"
    prompt: str = "paper"
    normalise: str = "mean"

    @classmethod
    def parse(cls, table: dict[str, Any] | None, override: str | None = None) -> DecideConfig:
        """From a model config's [decide] table; `override` is --decide's value:
        `way`, `way:normalise` or `way:normalise:prompt` (score:pmi:compact), or for the
        ways that do not score `way:prompt` (option:paper)."""
        d = dict(table or {})
        if override:
            parts = override.split(":")
            d["way"] = parts[0]
            if d["way"] != "score" and len(parts) == 2:
                parts = [parts[0], "", parts[1]]  # option:paper, as label() writes it
            if len(parts) > 1 and parts[1]:
                d["normalise"] = parts[1]
            if len(parts) > 2 and parts[2]:
                d["prompt"] = parts[2]
        unknown = sorted(set(d) - {"way", "prompt", "normalise"})
        if unknown:
            raise ValueError(f"unknown [decide] key(s) {unknown}; allowed: way, prompt, "
                             "normalise")
        cfg = cls(str(d.get("way", "sections")), str(d.get("prompt", "paper")),
                  str(d.get("normalise", "mean")))
        for name, value, allowed in (("way", cfg.way, WAYS), ("prompt", cfg.prompt, PROMPTS),
                                     ("normalise", cfg.normalise, NORMALISATIONS)):
            if value not in allowed:
                raise ValueError(f"[decide] {name} {value!r} is not one of {allowed}")
        return cfg

    def label(self) -> str:
        if self.way == "score":
            return f"score:{self.normalise}:{self.prompt}"
        return f"{self.way}:{self.prompt}"


def configured(call: ModelCaller) -> DecideConfig:
    """The way the model's config asks for ([decide]; `--decide` overrides it there)."""
    return DecideConfig.parse(call.backend.config.decide or {})


# ------------------------------------------------------------------ option kinds
def option_kind(option: str, request: DecisionRequest) -> tuple[str, list[str]]:
    """(template, slot values) of a legal option: ids become <receptacle>/<object> in a
    motor action, a filled subtask becomes its family; done and quit are their own."""
    if option.startswith(SUBTASK_PREFIX):
        task = option[len(SUBTASK_PREFIX):]
        for o in request.options:
            if not o.startswith(SUBTASK_PREFIX):
                continue
            family = o[len(SUBTASK_PREFIX):]
            m = family_regex(family).fullmatch(task)
            if m is not None:
                return o, [v.strip() for v in m.groups()]
        return option, []
    if option.startswith(MOTOR_PREFIX):
        env = request.situation.env
        values: list[str] = []

        def slot(m: re.Match[str]) -> str:
            word = m.group(0)
            if word in env.receptacles:
                values.append(word)
                return "<receptacle>"
            if word in env.objects:
                values.append(word)
                return "<object>"
            return word
        template = re.sub(r"[A-Za-z][A-Za-z0-9_|.+\-]*", slot, option)
        return template, values
    return option, []


SLOT = re.compile(r"<[a-z_][a-z0-9_]*>")
HASHED_ID = re.compile(r"\b([A-Z][A-Za-z]*)_[0-9a-f]{8}(?:[0-9a-f]{8})?\b")
"""The ids the kitchen and TextWorld give (`Cabinet_49f2f3c4`: a type and 8 or 16 hex)."""


class ShortIds:
    """Short names for the compact prompt: `Cabinet_49f2f3c4` costs ~10 of Qwen's tokens
    (one per hex digit), `Cabinet_2` three. Each type's things are numbered in the order
    the robot came to know them (so a name stays through an episode); the prompt, the
    options and the candidates a model reads carry the short names, and its reply is
    read back through them. Ids of another form (AI2THOR's) are left as they are."""

    def __init__(self, env: Any):
        count: dict[str, int] = {}
        self.short: dict[str, str] = {}
        for ident in [*env.receptacles, *env.objects]:
            m = HASHED_ID.fullmatch(ident)
            if m is not None:
                n = count[m.group(1)] = count.get(m.group(1), 0) + 1
                self.short[ident] = f"{m.group(1)}_{n}"
        if set(self.short.values()) & (env.receptacles.keys() | env.objects.keys()):
            self.short = {}  # a short name that is some thing's id: keep the ids

    def __call__(self, text: str) -> str:
        return HASHED_ID.sub(lambda m: self.short.get(m.group(0), m.group(0)), text)


def same(text: str) -> str:
    """The paper-sized prompt keeps the ids."""
    return text


def namer(request: DecisionRequest, prompt: str) -> Any:
    """How the options and ids read in `prompt` (SHORT_PROMPTS: ShortIds)."""
    return ShortIds(request.situation.env) if prompt in SHORT_PROMPTS else same


def split_template(template: str) -> list[str]:
    """The text between a template's slots (one more piece than slots)."""
    return SLOT.split(template)


# --------------------------------------------------------------------- prompts
def compact_user(request: DecisionRequest, history: list[tuple[str, str]], legal: list[str],
                 descriptions: dict[str, str], listed: bool = False) -> str:
    """The compact, relevance-ordered view (prompts/decide_user.txt): the task's things
    and where they are, the current place and the gripper, a count of the rest with the
    nearest unexplored receptacles, the last few actions, the option kinds (`listed`:
    the legal options filled with what the view shows instead, listed_options)."""
    sit = request.situation
    env = sit.env
    stack = [f.task for f in request.agent.stack.frames] or [sit.task]
    families = [o[len(SUBTASK_PREFIX):] for o in request.options
                if o.startswith(SUBTASK_PREFIX)] + [k for k in descriptions]

    def named_by(task: str) -> set[str]:
        return {normalize_type(v) for f in families for v in task_variables(task, f).values()}
    named_types = set().union(*map(named_by, stack))
    wanted = named_types | {tool for t in stack if (f := task_family(t)) is not None
                            for tool in f.tools}

    def named(ident: str, type_: str) -> bool:
        return normalize_type(type_) in wanted or normalize_type(ident) in wanted

    def task_thing(o) -> bool:
        """Named by the stack, or, where it names no type (clearing), lying on what
        the task uses: the things the task is about."""
        if named(o.id, o.type):
            return True
        r = env.receptacles.get(o.location) if not named_types else None
        return r is not None and named(r.id, r.type)

    def where(o) -> str:
        if o.location == "RobotGripper":
            return "in the gripper"
        return f"in/on {o.location}" if o.location else "place unknown"

    here = env.location
    place = (f"in front of {here}" if here else "at the starting position")
    if here and here in env.receptacles:
        r = env.receptacles[here]
        if r.openable and r.is_open is not None:
            place += " (open)" if r.is_open else " (closed)"
    held = env.gripper
    gripper = held or "nothing"  # an id begins with its type
    task_things, in_view = [], []
    for o in sorted(env.objects.values(), key=lambda o: (env.distance_to(o.id), o.id)):
        text = (f" * {o.id} {where(o)}" + (", in view" if o.visible else "")
                + (", sliced" if o.is_sliced else ""))
        if task_thing(o):
            task_things.append((o.id, text))
        elif o.visible:
            in_view.append((o.id, text))
    things = task_things[:THINGS_SHOWN] + in_view[:max(0, THINGS_SHOWN - len(task_things))]
    lines = [text for _, text in things]
    hidden = len(task_things) + len(in_view) - len(lines)
    if hidden > 0:
        lines.append(f" * and {hidden} more in view or named by the task")
    by_distance = sorted(env.receptacles.values(),
                         key=lambda r: (round(env.distance_to(r.id), 2), r.id))
    unexplored = [r.id for r in by_distance if not r.explored][:UNEXPLORED_SHOWN]

    def rank(r) -> int:
        if r.id == here:
            return 0
        if named(r.id, r.type) and (not r.explored or r.contents):
            return 1
        return 2 if r.id in unexplored else 3 if named(r.id, r.type) else 9
    picked = sorted((r for r in by_distance if rank(r) < 9), key=rank)[:RECEPTACLES_SHOWN]
    recs = []
    for r in by_distance:
        if r not in picked:
            continue
        state = "explored" if r.explored else "not explored"
        if r.openable and r.is_open is not None:
            state += ", open" if r.is_open else ", closed"
        if r.explored:
            held_here = sorted(r.contents)
            state += (": holds " + ", ".join(held_here[:CONTENTS_SHOWN])
                      + (f" and {len(held_here) - CONTENTS_SHOWN} more"
                         if len(held_here) > CONTENTS_SHOWN else "")) if held_here \
                else ": empty"
        recs.append(f" * {r.id} {env.distance_to(r.id):.1f} m, {state}")
    n_explored = sum(1 for r in env.receptacles.values() if r.explored)
    rest = (f"{len(env.receptacles)} receptacles known: {n_explored} explored, "
            f"{len(env.receptacles) - n_explored} not explored.")
    hist = []
    for rec in request.agent.history[-HISTORY_COMPACT:]:
        ok = "ok" if rec.success else f"failed: {rec.error[:50]}"
        hist.append(f" * {rec.action} ({ok})")
    if not hist and history:
        hist = [f" * {a}" for a, _ in history[-HISTORY_COMPACT:]]
    prev = [f" * {t}: {'done' if ok else 'quit'}" for t, ok in sit.previous_tasks[-1:]]
    desc = describe_task(sit.task, descriptions)
    ids = {here, held, *(r.id for r in picked)}
    for i, _ in things:  # a thing shown, and where it lies
        ids |= {i, env.objects[i].location}
    names, used = named_by(stack[-1]), tools(stack[-1], env)
    about = ([to_get(env, used or names), focus(env, names | used) | to_get(env, names),
              focus(env, wanted)] if named_types else
             [focus(env, set(), [i for i, _ in task_things]), focus(env, wanted)])
    shown = (listed_options(request, legal, ids, wanted, bool(named_types), about)
             if listed else kinds_shown(request, legal))
    return render("decide_user", task=sit.task + (f" ({desc})" if desc else ""),
                  stack=" > ".join(stack), place=place, gripper=gripper,
                  things=bullet(lines), receptacles=bullet(recs), rest=rest,
                  previous=bullet(prev), history=bullet(hist), options=bullet(shown),
                  blacklisted=("\nBlacklisted options (they lead in a circle):\n"
                               + bullet([f" * {b}" for b in request.blacklisted])
                               if request.blacklisted else ""))


def kinds_shown(request: DecisionRequest, legal: list[str]) -> list[str]:
    """One line per kind of legal option, in the order of the agent's options."""
    return [f" * {k}" for k in dict.fromkeys(option_kind(o, request)[0] for o in legal)]


def focus(env: Any, types: set[str], things: list[str] = ()) -> set[str]:
    """The ids and types a task is about: its named types (and object tools) and the
    things and receptacles of those types, with `things` (the clearing's) and theirs."""
    out = set(types) | set(things) | {normalize_type(env.objects[i].type) for i in things}
    for x in (*env.objects.values(), *env.receptacles.values()):
        if normalize_type(x.type) in types or normalize_type(x.id) in types:
            out.add(x.id)
    return out


def to_get(env: Any, types: set[str]) -> set[str]:
    """What a task must get hold of first, and where: the things of `types` (its tools
    where it uses some, the knife before the bread; else the things it carries) that the
    gripper does not hold, and where those out of view lie."""
    out = set()
    for o in env.objects.values():
        if normalize_type(o.type) in types and o.location != "RobotGripper":
            out.add(o.id)
            if not o.visible and o.location:
                out.add(o.location)
    return out


def tools(task: str, env: Any) -> set[str]:
    """The object types a task's family uses (the knife of slicing; not the countertop
    of clearing, a receptacle)."""
    f = task_family(task)
    kinds = {normalize_type(r.type) for r in env.receptacles.values()}
    return set(f.tools) - kinds if f is not None else set()


def listed_options(request: DecisionRequest, legal: list[str], shown: set[str | None],
                   wanted: set[str], names_types: bool = True,
                   about: tuple[set[str], ...] | list[set[str]] = ()) -> list[str]:
    """The legal options to copy rather than fill in (a small model picks among filled
    lines more often than it fills a template right): each whose ids the view shows and
    whose object types the task stack names or uses (`wanted`; where the stack names no
    type, `names_types` false, as in clearing, also the types of the things shown on
    what it uses, of the receptacles shown and the type most receptacles it is not about
    are of: its pick-and-place subtasks), with done and quit, but not a subtask achieved
    already or beside the point (achieved_already, beside_the_point); those acting on what the
    current task is about first, then on what the stack's others are about (`about`, in
    that order: Qwen moved to the first receptacle listed on half the explore steps it
    got wrong). The reply may be any option `offered`."""
    env = request.situation.env
    places = places_of(request)
    types = set(wanted)
    if not names_types:  # the things on what the task uses, and the receptacles shown
        types |= {normalize_type(env.objects[i].type) for i in shown if i in env.objects
                  and (r := env.receptacles.get(env.objects[i].location)) is not None
                  and normalize_type(r.type) in wanted}
        types |= {normalize_type(env.receptacles[i].type) for i in shown
                  if i in env.receptacles}
        kinds = Counter(normalize_type(r.type) for r in env.receptacles.values()
                        if r.id not in places)
        types |= {k for k, _ in kinds.most_common(1)}  # where most things are kept
    keep = []
    for o in legal:
        values = option_kind(o, request)[1]  # none: done, quit, a task without slots
        if all(v in shown if v in env.receptacles or v in env.objects
               else normalize_type(v) in types for v in values) \
                and not achieved_already(o, request.situation) \
                and not beside_the_point(o, request.situation, places):
            rank = next((k for k, ids in enumerate(about) if any(
                v in ids or normalize_type(v) in ids for v in values)), len(about))
            keep.append((rank, f" * {o}"))
    return [line for _, line in sorted(keep, key=lambda k: k[0])]


def places_of(request: DecisionRequest) -> set[str]:
    """The receptacles the current task is about: those it names or uses, by id or type
    (exploring's own, a placing's destinations, the clearing's countertops)."""
    stack = [f.task for f in request.agent.stack.frames] or [request.situation.task]
    f = task_family(stack[-1])
    if f is None:
        return set()
    uses = {normalize_type(v) for v in task_variables(stack[-1], f.pattern).values()}
    uses |= set(f.tools)
    return {r.id for r in request.situation.env.receptacles.values()
            if normalize_type(r.type) in uses or normalize_type(r.id) in uses}


def beside_the_point(option: str, situation: Situation, places: set[str]) -> bool:
    """A subtask that does not bring the current task nearer: exploring a receptacle the
    task is not about where it is about receptacles (`places`, places_of; finding explores
    any), finding a type a thing of which is known already (where it lies is in the view:
    go there), or picking and placing onto a type of what the task is about (the
    clearing's countertops, which it empties). Listed, Qwen took them on 5 of the 7
    clearing steps it got wrong."""
    if not option.startswith(SUBTASK_PREFIX):
        return False
    task = option[len(SUBTASK_PREFIX):]
    f = task_family(task)
    if f is None or f.name not in ("explore", "find", "place"):
        return False
    values = list(task_variables(task, f.pattern).values())
    if f.name == "explore":
        return bool(places) and values[0] not in places
    env = situation.env
    if f.name == "place":
        return normalize_type(values[-1]) in {normalize_type(env.receptacles[p].type)
                                              for p in places}
    return any(PREDICATES["is_a"].test(situation, (o, values[0])) for o in env.objects)


def achieved_already(option: str, situation: Situation) -> bool:
    """A subtask whose task the knowledge shows achieved, as the task descriptions define
    it and the rule language's predicates read it: exploring a receptacle `explored`,
    finding a type one of which `is_a` it and is `in_gripper_or_view`. Taking it would
    end at once; listed, a small model takes it (Qwen chose to explore an explored
    cabinet on most of the find items it got wrong)."""
    if not option.startswith(SUBTASK_PREFIX):
        return False
    task = option[len(SUBTASK_PREFIX):]
    f = task_family(task)
    if f is None or f.name not in ("explore", "find"):
        return False
    values = list(task_variables(task, f.pattern).values())
    if len(values) != 1:
        return False
    if f.name == "explore":
        return PREDICATES["explored"].test(situation, (values[0],))
    seen = PREDICATES["in_gripper_or_view"].holds_of(situation)
    return any(PREDICATES["is_a"].test(situation, (o, values[0])) for o in seen)


def messages_for(request: DecisionRequest, history: list[tuple[str, str]], options: Options,
                 descriptions: dict[str, str], prompt: str, name: Any = None
                 ) -> list[Message]:
    """System prompt (shared by every call) and the user message of a one-option reply
    (`name`: the compact prompt's ShortIds, when the caller has them already); the
    `examples` prompt puts the worked examples of the current task's family between them
    as earlier turns, the same for every decision of that family, so they stay in the
    cached prefix while the agent works at one task."""
    if prompt in SHORT_PROMPTS:
        name = name or ShortIds(request.situation.env)
        user = name(compact_user(request, history, options.legal, descriptions,
                                 listed=prompt in LISTED_PROMPTS))
        if prompt == "examples":
            return [Message("system", system_prompt()),
                    *example_turns(request.situation.task, options.legal),
                    Message("user", user)]
    else:
        fields = knowledge_fields(request.situation, history,
                                  describe_task(request.situation.task, descriptions))
        user = render("action_user", **fields, options=bullet(options.shown),
                      blacklisted=bullet([f" * {b}" for b in request.blacklisted]),
                      format="the chosen option alone, copied exactly from [Possible "
                      "Options] with every <variable> filled")
    return [Message("system", system_prompt()), Message("user", user)]


@cache
def examples() -> dict[str, tuple[tuple[str, str], ...]]:
    """The worked examples of prompts/decide_examples.txt, per task family: (situation,
    answer) pairs under each `=== situation (family)` header."""
    text = template("decide_examples").template
    body = "\n".join(line for line in text.splitlines() if not line.startswith("#"))
    out: dict[str, list[tuple[str, str]]] = {}
    for block in body.split(EXAMPLE_SITUATION)[1:]:
        head, _, rest = block.partition("\n")
        situation, _, answer = rest.partition(EXAMPLE_ANSWER)
        family = head.strip().strip("()")
        out.setdefault(family, []).append((situation.strip() + "\n", answer.strip()))
    return {f: tuple(v) for f, v in out.items()}


def example_turns(task: str, legal: list[str]) -> list[Message]:
    """The examples of the current task's family as chat turns (none for a family without
    examples). Those answering done or quit, and the done and quit lines of the others'
    options, only where done and quit are legal (the learner's steps, once goal rules end
    the tasks, are asked without them: an example would teach an answer the grammar
    refuses)."""
    f = task_family(task)
    ending = {e for e in (DONE, QUIT) if e not in legal}
    hidden = {f" * {e}" for e in ending}
    out = []
    for situation, answer in examples().get(f.name if f is not None else "", ()):
        if answer in ending:
            continue
        shown = "".join(line for line in situation.splitlines(keepends=True)
                        if line.rstrip("\n") not in hidden)
        out += [Message("user", shown), Message("assistant", answer)]
    return out


# ----------------------------------------------------------------------- scoring
_NOTED: set[str] = set()


def fallback_note(call: ModelCaller) -> str:
    """Say once per model that `score` became `option`, and why."""
    model = call.backend.config.id
    note = (f"model {model!r} ({call.backend.config.backend}) cannot score options "
            "(no prompt log-probabilities here): asking with `option` instead")
    if model not in _NOTED:
        _NOTED.add(model)
        print(f"note: {note}", file=sys.stderr)
        call.log.event("decide_fallback", model=model, note=note)
    return note


class Scorer:
    """Scores candidates through a ModelCaller's backend: ledger, log and usage kept.
    The PMI prior of each (prefix, candidate) is cached for the scorer's lifetime."""

    def __init__(self, call: ModelCaller, normalise: str = "mean"):
        self.call = call
        self.normalise = normalise
        self.prior: dict[tuple[str, str], float] = {}

    def _score(self, purpose: str, task: str, messages: list[Message], prefix: str,
               candidates: list[str]) -> list[list[float]]:
        c: Completion = self.call.backend.score(messages, prefix, candidates)
        self.call.ledger.record(c, purpose, task, self.call.backend.config)
        self.call.usage += Usage.of(c)
        self.call.log.exchange(purpose, task, messages, c)
        return c.extra["logprobs"]

    def values(self, purpose: str, task: str, messages: list[Message], prefix: str,
               candidates: list[str]) -> list[float]:
        lps = self._score(purpose, task, messages, prefix, candidates)
        if self.normalise == "mean":
            return [sum(lp) / max(1, len(lp)) for lp in lps]
        sums = [sum(lp) for lp in lps]
        if self.normalise in ("sum", "yesno"):
            return sums
        missing = [c for c in candidates if (prefix, c) not in self.prior]
        if missing:
            free = [messages[0], Message("user", CONTENT_FREE)]
            for cand, lp in zip(missing, self._score(purpose, task, free, prefix, missing),
                                strict=True):
                self.prior[(prefix, cand)] = sum(lp)
        return [s - self.prior[(prefix, c)] for s, c in zip(sums, candidates, strict=True)]

    def prefetch(self, purpose: str, task: str, messages: list[Message],
                 asks: list[tuple[str, list[str]]]) -> None:
        """Ask the PMI priors of (prefix, candidates) pairs now, before the situation's
        prompt is evaluated: a content-free call between two calls on that prompt would
        push it out of the backend's KV cache."""
        if self.normalise != "pmi":
            return
        free = [messages[0], Message("user", CONTENT_FREE)]
        for prefix, candidates in asks:
            missing = [c for c in dict.fromkeys(candidates) if (prefix, c) not in self.prior]
            if len(missing) > 1 or (missing and len(candidates) > 1):
                for cand, lp in zip(missing, self._score(purpose, task, free, prefix, missing),
                                    strict=True):
                    self.prior[(prefix, cand)] = sum(lp)

    def choose(self, purpose: str, task: str, messages: list[Message], prefix: str,
               candidates: list[str]) -> int:
        if len(candidates) == 1:
            return 0
        v = self.values(purpose, task, messages, prefix, candidates)
        return max(range(len(v)), key=lambda i: (v[i], -i))


def grouped(request: DecisionRequest, legal: list[str]
            ) -> tuple[dict[str, list[tuple[str, list[str]]]], list[str], list[str]]:
    """Legal options by kind (template -> (option, slot values)), the kinds in order, and
    what stands for each kind as a reply (the option itself for a kind of one)."""
    kinds: dict[str, list[tuple[str, list[str]]]] = {}
    for o in legal:
        t, values = option_kind(o, request)
        kinds.setdefault(t, []).append((o, values))
    names = list(kinds)
    return kinds, names, [kinds[n][0][0] if len(kinds[n]) == 1 else n for n in names]


def first_asks(kinds, names, shown) -> list[tuple[str, list[str]]]:
    """The kind choice and each kind's first slot: the PMI priors known in advance."""
    return [("", shown), *[(split_template(n)[0], [v[0] for _, v in kinds[n]])
                          for n in names if len(kinds[n]) > 1 and kinds[n][0][1]]]


def kind_phrase(kind: str) -> str:
    """An option kind as words ("explore a receptacle", "open Fridge_683c888d")."""
    text = kind.split(": ", 1)[1] if ": " in kind else kind
    text = text.replace("a/an <", "<").strip("'")
    text = re.sub(r"<(receptacle|location)[a-z0-9_]*>", "a receptacle", text)
    return re.sub(r"<[a-z_][a-z0-9_]*>", "an object", text)


def ask_kind(scorer: Scorer, purpose: str, task: str, messages: list[Message],
             shown: list[str]) -> int:
    """The kind whose "should the robot now <kind>?" gets the largest log P(yes) -
    log P(no); the situation's prompt is shared, so each question costs its own words."""
    user = messages[-1].content.rsplit("\nReply with", 1)[0]
    margins = [yes_no(scorer, purpose, task, [messages[0], Message(
        "user", f"{user}\nShould the robot now {kind_phrase(k)}? Answer yes or no.")])
        for k in shown]
    return max(range(len(shown)), key=lambda i: (margins[i], -i))


def score_option(scorer: Scorer, request: DecisionRequest, legal: list[str],
                 messages: list[Message], purpose: str, name: Any = same) -> str:
    """The kind first (its template as the reply, or by yes/no with `yesno`), then each
    slot's value in turn; the candidates read as `name` gives them (ShortIds)."""
    task = request.situation.task
    kinds, names, shown = grouped(request, legal)
    shown = list(map(name, shown))
    scorer.prefetch(purpose, task, messages, [(name(p), list(map(name, cs))) for p, cs in
                                              first_asks(kinds, names, shown)])
    pick = (ask_kind(scorer, purpose, task, messages, shown) if scorer.normalise == "yesno"
            else scorer.choose(purpose, task, messages, "", shown))
    members = kinds[names[pick]]
    if len(members) == 1:
        return members[0][0]
    pieces = split_template(option_kind(members[0][0], request)[0])
    chosen: list[str] = []
    for i in range(len(pieces) - 1):
        left = [m for m in members if m[1][:i] == chosen]
        values = list(dict.fromkeys(m[1][i] for m in left))
        prefix = "".join(p + v for p, v in zip(pieces, chosen, strict=False)) + pieces[i]
        chosen.append(values[scorer.choose(purpose, task, messages, name(prefix),
                                           list(map(name, values)))])
    for o, v in members:
        if v == chosen:
            return o
    raise AssertionError(f"no legal option with values {chosen}")  # members are legal


def yes_no(scorer: Scorer, purpose: str, task: str, messages: list[Message]) -> float:
    """log P(yes) - log P(no) as the reply to a yes/no question in `messages`."""
    lp = scorer._score(purpose, task, messages, "", ["yes", "no"])
    return sum(lp[0]) - sum(lp[1])


# ------------------------------------------------------------------------ choose
def choose_action(call: ModelCaller, request: DecisionRequest, history: list[tuple[str, str]],
                  end_conditions: dict[str, str], descriptions: dict[str, str],
                  decide: DecideConfig, *, scale: float = 1.0,
                  purpose: str = "action_selection", scorer: Scorer | None = None,
                  fixed_sections: bool = False) -> ActionChoice | None:
    """One legal option by the configured way (None: the reply broke its format).
    `fixed_sections`: the sections way with the fixed options too (the benchmark; the
    learner keeps the options its recordings were made with, see build_options)."""
    if decide.way == "sections":
        return select_action(call, request, history, end_conditions, descriptions,
                             scale=scale, purpose=purpose, fixed_options=fixed_sections)
    options = build_options(request, end_conditions)
    if not options.legal:
        return None
    name = namer(request, decide.prompt)
    messages = messages_for(request, history, options, descriptions, decide.prompt, name)
    choices = offered(request, options.legal, decide.prompt)
    if decide.way == "score" and call.backend.can_score:
        scorer = scorer if scorer is not None else Scorer(call, decide.normalise)
        option = score_option(scorer, request, choices, messages, purpose, name)
        return ActionChoice(option, "", [*messages, Message("assistant", name(option))])
    note = fallback_note(call) if decide.way == "score" else ""
    read = {name(o): o for o in choices}
    c = call(purpose, request.situation.task, messages, Choice(list(read)),
             OPTION_REPLY_TOKENS)
    if c is None:
        return None
    return ActionChoice(read[c.parsed], note, [*messages, Message("assistant", c.text)])


def offered(request: DecisionRequest, legal: list[str], prompt: str) -> list[str]:
    """The options a reply may name: every legal one, but on the listed prompts not the
    subtasks achieved already or beside the point (achieved_already: Qwen named an
    explored receptacle's explore, which the list leaves out, on 19 of its 21 wrong find
    steps; beside_the_point: a cabinet's explore on 5 of its 12 wrong clearing steps),
    unless nothing else is legal."""
    if prompt not in LISTED_PROMPTS:
        return legal
    places = places_of(request)
    return [o for o in legal if not achieved_already(o, request.situation)
            and not beside_the_point(o, request.situation, places)] or legal


def entropy(values: list[float]) -> float:
    """Entropy of the softmax of scores (how sure a scoring was); for reports."""
    top = max(values)
    p = [math.exp(v - top) for v in values]
    s = sum(p)
    return -sum(q / s * math.log(q / s) for q in p if q > 0)


__all__ = ["DONE", "QUIT", "DecideConfig", "NORMALISATIONS", "PROMPTS", "Scorer", "WAYS",
           "choose_action", "compact_user", "messages_for", "option_kind",
           "score_option", "yes_no"]
