"""The paper's motor actions as strings, parsed once for every environment adapter."""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache

MOTOR_PREFIX = "motor action: "


@dataclass(frozen=True)
class Verb:
    """One motor verb: every table of actions (parsing, the rule language, its grammar,
    the failure messages) is read from VERBS, so a new verb is one entry here."""

    name: str
    """MotorAction.verb: `pickup`."""
    words: str
    """How actions spell it: `pick up`."""
    args: tuple[str, ...]
    """What each argument names: "R" a receptacle, "O" an object, "E" either; a second
    argument follows the preposition in/on."""
    past: str = ""
    """For "a receptacle cannot be ...": what a receptacle cannot be."""

    @property
    def form(self) -> str:
        """The action as the parse error shows it: `put <object> in/on <receptacle>`."""
        slots = ["<object>" if k == "O" else "<receptacle>" for k in self.args]
        return f"{self.words} " + " in/on ".join(slots)


VERBS = (
    Verb("move", "move to", ("R",)),
    Verb("open", "open", ("E",)),
    Verb("close", "close", ("E",)),
    Verb("pickup", "pick up", ("O",), "picked up"),
    Verb("put", "put", ("O", "E"), "put anywhere"),
    Verb("slice", "slice", ("O",), "sliced"),
    Verb("toggle_on", "toggle on", ("O",), "toggled"),
    Verb("toggle_off", "toggle off", ("O",), "toggled"),
)
VERB = {v.name: v for v in VERBS}
ACTION_FORMS = tuple(v.form for v in VERBS)


def spoken_verbs(thing: str = "X", place: str = "Y") -> str:
    """The verbs as error messages list them, read from VERBS, verbs sharing a first word
    folded: `move to X, ..., put X in/on Y, slice X, toggle on/off X`."""
    groups: list[tuple[str, list[str], int]] = []
    for v in VERBS:
        head, _, tail = v.words.partition(" ")
        if tail and groups and groups[-1][0] == head and groups[-1][1] \
                and groups[-1][2] == len(v.args):
            groups[-1][1].append(tail)
        else:
            groups.append((head, [tail] if tail else [], len(v.args)))
    return ", ".join(" ".join([head, *(["/".join(tails)] if tails else []), thing]
                              + (["in/on", place] if n > 1 else []))
                     for head, tails, n in groups)

_ID = r"([A-Za-z][A-Za-z0-9_|.+\-]*)"
_PATTERNS = tuple((v.name, re.compile(f"{v.words} " + " (?:in|on|in/on) ".join(
    [_ID] * len(v.args)))) for v in VERBS)


@dataclass(frozen=True)
class MotorAction:
    verb: str
    target: str
    receptacle: str | None = None
    """Only for `put`: where the held object goes."""


class ActionParseError(ValueError):
    """The action string is not one of the paper's motor actions."""


def strip_prefix(action: str) -> str:
    action = action.strip()
    if action.startswith(MOTOR_PREFIX):
        action = action[len(MOTOR_PREFIX) :]
    return action.strip()


PARSE_CACHE_SIZE = 1 << 16
"""Distinct action strings parse_action remembers: a step parses every legal action (some
5,000 in a kitchen with 10,000 objects), mostly the same strings as the step before."""


@lru_cache(maxsize=PARSE_CACHE_SIZE)
def parse_action(action: str) -> MotorAction:
    """Parse `open Fridge_683c888d` (with or without `motor action: `). A pure function of
    the string, so remembered (MotorAction is immutable); a failure is not remembered."""
    text = strip_prefix(action)
    for verb, pattern in _PATTERNS:
        m = pattern.fullmatch(text)
        if m:
            if verb == "put":
                return MotorAction(verb, m.group(1), m.group(2))
            return MotorAction(verb, m.group(1))
    raise ActionParseError(
        f"cannot parse action {action!r}; expected one of: " + ", ".join(ACTION_FORMS)
    )


def same_motor_action(a: str, b: str) -> bool:
    """Whether two motor action strings are one action as the environment takes it
    (`put X on Y` is `put X in Y`); False where either does not parse."""
    try:
        return parse_action(a) == parse_action(b)
    except ActionParseError:
        return False


def format_action(a: MotorAction, preposition: str = "in") -> str:
    words = VERB[a.verb].words
    if a.receptacle is None:
        return f"{words} {a.target}"
    return f"{words} {a.target} {preposition} {a.receptacle}"
