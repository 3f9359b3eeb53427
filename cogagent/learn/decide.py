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

import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..backends import Choice, Completion, Message
from ..engine.agent import DecisionRequest
from ..usage import Usage
from .caller import ModelCaller
from .conversation import MARGIN, Conversation
from .ids import option_kind, split_template
from .selection import ActionChoice, Options, build_options, select_action
from .views import LISTED_PROMPTS, PROMPTS, Achieved, namer, prompt_view, same

WAYS = ("sections", "option", "score")
"""The ways of asking: `sections` (the paper's), and those of ASKERS."""
NORMALISATIONS = ("sum", "mean", "pmi", "yesno")
"""How `score` compares candidates: the reply's log-probability summed, per token, against
a content-free prompt (PMI), or, for the kind of option, log P(yes) - log P(no) to
"should the robot now <kind>?" (`yesno`; slot values then as `sum`)."""
OPTION_REPLY_TOKENS = 60
"""Enough for the longest filled-in option (about 30 tokens) and the end of the turn."""
CONTENT_FREE = "Choose one option for the robot."
"""The user message of the PMI prior: the same system prompt, no situation."""


PAPERS_WAY = {"way": "sections", "prompt": "paper"}
"""The [decide] table of the paper's path (what a config without one asks): the way the
paper-path recordings in tests/data were made, which their replays name."""


CONVERSATION = "conversation"
"""The last part of a --decide value that asks for the episode as one conversation
(option:examples:conversation; `conversation = true` in [decide]; learn.conversation)."""


@dataclass(frozen=True)
class DecideConfig:
    way: str = "sections"
    prompt: str = "paper"
    normalise: str = "mean"
    conversation: bool = False
    """Each decision of an episode after its first appends what changed to the last one's
    exchange (learn.conversation); the listed prompts, `option` and `score`, only."""

    @classmethod
    def parse(cls, table: dict[str, Any] | None, override: str | None = None) -> DecideConfig:
        """From a model config's [decide] table; `override` is --decide's value:
        `way`, `way:normalise` or `way:normalise:prompt` (score:pmi:compact), or for the
        ways that do not score `way:prompt` (option:paper); any of them followed by
        `:conversation` for the conversation, which a --decide without it turns off."""
        d = dict(table or {})
        if override:
            parts = override.split(":")
            d["conversation"] = len(parts) > 1 and parts[-1] == CONVERSATION
            if d["conversation"]:
                parts = parts[:-1]
            d["way"] = parts[0]
            if len(parts) > 3 or (d["way"] != "score" and len(parts) > 2) or (
                    len(parts) > 1 and not parts[-1]):  # `option:` says no prompt
                raise ValueError(f"--decide {override!r}: write WAY, WAY:PROMPT or, for "
                                 "score only, score:NORMALISATION:PROMPT")
            if d["way"] != "score" and len(parts) == 2:
                parts = [parts[0], "", parts[1]]  # option:paper, as label() writes it
            if len(parts) > 1 and parts[1]:
                d["normalise"] = parts[1]
            if len(parts) > 2 and parts[2]:
                d["prompt"] = parts[2]
            elif d["way"] == "sections":
                d["prompt"] = "paper"  # the table's prompt is another way's
        unknown = sorted(set(d) - {"way", "prompt", "normalise", CONVERSATION})
        if unknown:
            raise ValueError(f"unknown [decide] key(s) {unknown}; allowed: way, prompt, "
                             "normalise, conversation")
        if not isinstance(d.get(CONVERSATION, False), bool):
            raise ValueError(f"[decide] conversation must be true or false, got "
                             f"{d[CONVERSATION]!r}")
        cfg = cls(str(d.get("way", "sections")), str(d.get("prompt", "paper")),
                  str(d.get("normalise", "mean")), d.get(CONVERSATION, False))
        for name, value, allowed in (("way", cfg.way, WAYS), ("prompt", cfg.prompt, PROMPTS),
                                     ("normalise", cfg.normalise, NORMALISATIONS)):
            if value not in allowed:
                raise ValueError(f"[decide] {name} {value!r} is not one of {allowed}")
        if cfg.way == "sections" and cfg.prompt != "paper":
            raise ValueError(f"[decide] the sections way asks the paper's prompt only, not "
                             f"{cfg.prompt!r} (ask option:{cfg.prompt} or "
                             f"score:{cfg.normalise}:{cfg.prompt})")
        if cfg.conversation and (cfg.way == "sections" or cfg.prompt not in LISTED_PROMPTS
                                 or (cfg.way == "score" and cfg.normalise == "yesno")):
            raise ValueError(f"[decide] the conversation is for the listed prompts "
                             f"{LISTED_PROMPTS} asked by option or score (not yesno, whose "
                             f"questions re-ask the situation), not {cfg.label()}")
        return cfg

    def label(self) -> str:
        way = (f"score:{self.normalise}:{self.prompt}" if self.way == "score"
               else f"{self.way}:{self.prompt}")
        return way + (f":{CONVERSATION}" if self.conversation else "")

    def table(self) -> dict[str, Any]:
        """As a [decide] table (conversation only where on: the tables of the configs
        without it stay as they were)."""
        return {"way": self.way, "prompt": self.prompt, "normalise": self.normalise,
                **({CONVERSATION: True} if self.conversation else {})}


def configured(call: ModelCaller) -> DecideConfig:
    """The way the model's config asks for ([decide]; `--decide` overrides it there)."""
    return DecideConfig.parse(call.backend.config.decide or {})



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
@dataclass
class Asking:
    """One decision as every way gets it: the request, its legal options (`options`),
    the prompt's messages and the options a reply may name (`choices`), as `name` reads
    them."""

    call: ModelCaller
    request: DecisionRequest
    decide: DecideConfig
    purpose: str
    options: Options
    messages: list[Message]
    choices: list[str]
    name: Any
    scorer: Scorer | None = None


def by_option(a: Asking, note: str = "") -> ActionChoice | None:
    """`option`: the reply constrained to one of the choices (None: it broke format)."""
    read = {a.name(o): o for o in a.choices}
    c = a.call(a.purpose, a.request.situation.task, a.messages, Choice(list(read)),
               OPTION_REPLY_TOKENS)
    if c is None:
        return None
    return ActionChoice(read[c.parsed], note, [*a.messages, Message("assistant", c.text)])


def by_score(a: Asking) -> ActionChoice | None:
    """`score`: no generation (score_option); `option` where the backend cannot score."""
    if not a.call.backend.can_score:
        return by_option(a, fallback_note(a.call))
    scorer = a.scorer if a.scorer is not None else Scorer(a.call, a.decide.normalise)
    option = score_option(scorer, a.request, a.choices, a.messages, a.purpose, a.name)
    return ActionChoice(option, "", [*a.messages, Message("assistant", a.name(option))])


ASKERS: dict[str, Callable[[Asking], ActionChoice | None]] = {
    "option": by_option, "score": by_score}
"""The ways that read one view of the situation (learn.views); `sections` asks the
paper's sectioned reply through selection.select_action instead."""


def choose_action(call: ModelCaller, request: DecisionRequest, history: list[tuple[str, str]],
                  end_conditions: dict[str, str], descriptions: dict[str, str],
                  decide: DecideConfig, *, scale: float = 1.0,
                  purpose: str = "action_selection", scorer: Scorer | None = None,
                  fixed_sections: bool = False, achieved: Achieved | None = None,
                  conversation: Conversation | None = None) -> ActionChoice | None:
    """One legal option by the configured way (None: the reply broke its format).
    `achieved`: the agent's goal rules, to leave the subtasks achieved already out of
    the listed prompts.
    `fixed_sections`: the sections way with the fixed options too (the benchmark; the
    learner keeps the options its recordings were made with, see build_options).
    `conversation`: the decider's (learn.conversation), used where `decide` asks for it."""
    if decide.way == "sections":
        return select_action(call, request, history, end_conditions, descriptions,
                             scale=scale, purpose=purpose, fixed_options=fixed_sections)
    options = build_options(request, end_conditions)
    if not options.legal:
        return None
    name = namer(request, decide.prompt)
    messages, choices = prompt_view(request, history, options, descriptions, decide.prompt,
                                    name, achieved)
    talk = conversation if decide.conversation else None
    if talk is not None:
        messages = talk.messages(request, messages, choices, name, descriptions,
                                 call.backend.config.context_length - OPTION_REPLY_TOKENS
                                 - MARGIN)
    choice = ASKERS[decide.way](Asking(call, request, decide, purpose, options, messages,
                                       choices, name, scorer))
    if talk is not None:
        talk.answered(None if choice is None else choice.messages)
    return choice


__all__ = ["DecideConfig", "NORMALISATIONS", "PAPERS_WAY", "Scorer", "WAYS",
           "choose_action", "configured", "score_option", "yes_no"]
