"""World knowledge: natural-language statements mapped to true or false.

An absent statement is *unknown*, not false (paper, World Knowledge Base). A rule that
depends on an unknown statement asks the oracle once; the answer is remembered.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

from ..atomic import write_json
from ..userfile import UserFileError, read_json

Oracle = Callable[[str], bool | None]
"""Answers a statement: True, False, or None for 'cannot tell'."""

_ARTICLES = re.compile(r"\b(the|a|an)\b")


def normalize_statement(statement: str) -> str:
    """'Egg is commonly stored in Fridge.' and 'egg is commonly stored in the fridge' are
    one entry: lower case, no articles, no trailing period, single spaces, and no
    underscores or spaces inside CamelCase type names (SinkBasin == sink basin)."""
    s = statement.strip().rstrip(".").lower().replace("_", " ")
    s = _ARTICLES.sub(" ", s)
    return " ".join(s.split())


class WorldKnowledge:
    def __init__(self, facts: dict[str, bool] | None = None, oracle: Oracle | None = None):
        self.facts: dict[str, bool] = {}
        for k, v in (facts or {}).items():
            self.facts[normalize_statement(k)] = bool(v)
        self.oracle = oracle
        self.unanswered: set[str] = set()
        """Statements the oracle could not decide; asked once per run, not again."""
        self.asked: list[str] = []
        self.path: Path | None = None

    def get(self, statement: str) -> bool | None:
        return self.facts.get(normalize_statement(statement))

    def set(self, statement: str, value: bool) -> None:
        self.facts[normalize_statement(statement)] = bool(value)
        self.save()

    def ask(self, statement: str) -> bool | None:
        """The known value, else the oracle's answer (remembered), else None."""
        key = normalize_statement(statement)
        if key in self.facts:
            return self.facts[key]
        if self.oracle is None or key in self.unanswered:
            return None
        self.asked.append(key)
        answer = self.oracle(statement)
        if answer is None:
            self.unanswered.add(key)
            return None
        self.set(key, answer)
        return bool(answer)

    # persistence
    def save(self) -> None:
        if self.path is not None:
            write_json(self.path, self.facts)

    @classmethod
    def load(cls, path: str | Path, oracle: Oracle | None = None) -> WorldKnowledge:
        p = Path(path)
        facts = read_json(p, "world knowledge file") if p.exists() else {}
        if not isinstance(facts, dict) or not all(isinstance(v, bool) for v in facts.values()):
            raise UserFileError(f"{p}: world knowledge must be a JSON object of statement "
                                "-> true/false")
        wk = cls(facts, oracle)
        wk.path = p
        return wk
