"""How options and things are named in the prompts: an option's template and slot values
(`move to <receptacle>`, Cabinet_49f2f3c4), and the short ids the compact prompts use."""

from __future__ import annotations

import re
from typing import Any

from ..engine.agent import DecisionRequest
from ..productions.base import MOTOR_PREFIX, SUBTASK_PREFIX
from ..sim.families import family_match


def option_kind(option: str, request: DecisionRequest) -> tuple[str, list[str]]:
    """(template, slot values) of a legal option: ids become <receptacle>/<object> in a
    motor action, a filled subtask becomes its family; done and quit are their own."""
    if option.startswith(SUBTASK_PREFIX):
        task = option[len(SUBTASK_PREFIX):]
        found = family_match(task, [o[len(SUBTASK_PREFIX):] for o in request.options
                                    if o.startswith(SUBTASK_PREFIX)])
        if found is None:
            return option, []
        return SUBTASK_PREFIX + found[0], [v.strip() for v in found[1].groups()]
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



def split_template(template: str) -> list[str]:
    """The text between a template's slots (one more piece than slots)."""
    return SLOT.split(template)



__all__ = ["HASHED_ID", "SLOT", "ShortIds", "option_kind", "split_template"]
