"""What a learning folder's checkpoint keeps, and the roll-back to it: the bootstrap and
learning while working (`--learn`, learn.working) both resume a killed run this way, so
it is written once here.

A checkpoint (`state.json`'s `learned`) holds the rule files and LEARNED_FILES by
content and APPENDED_FILES by length. Rolling back restores the former and cuts the
latter back, so that what a killed episode learned is undone and, run again, counted
once.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ..atomic import write_text

LEARNED_FILES = ("utilities.json", "world_knowledge.json", "induced.json")
"""Rewritten as the learner learns, inside an episode; rolled back with the rule files."""
APPENDED_FILES = ("decisions.jsonl", "ledger.jsonl", "logs/llm.jsonl", "logs/events.jsonl",
                  "logs/steps.jsonl")
"""Appended to inside an episode; cut back to the checkpoint's length, so that a killed
and resumed run's logs hold each line once, as an uninterrupted run's do (a checkpoint
written before the logs were listed cuts back decisions.jsonl alone)."""

NOTHING_LEARNED: dict[str, dict] = {"rules": {}, "files": {}, "appended": {}}


def is_learned(x: Any) -> bool:
    """Whether a checkpoint's `learned` is what `learned` writes: file names the roll-back
    may write are rule files of rules/ and the named files, nothing else (a downloaded
    folder's state.json must not write anywhere)."""
    return (isinstance(x, dict) and set(x) == set(NOTHING_LEARNED)
            and all(isinstance(x[k], dict) for k in x)
            and all(isinstance(n, str) and n.endswith(".rule") and Path(n).name == n
                    and isinstance(t, str) for n, t in x["rules"].items())
            and all(n in LEARNED_FILES and (t is None or isinstance(t, str))
                    for n, t in x["files"].items())
            and all(n in APPENDED_FILES and isinstance(t, int) and not isinstance(t, bool)
                    for n, t in x["appended"].items()))


def learned(out: Path) -> dict[str, Any]:
    """What the learner has written in `out` by now: the rule files and LEARNED_FILES by
    content, APPENDED_FILES by length."""
    rules = out / "rules"
    return {"rules": {f.name: f.read_text(encoding="utf-8")
                      for f in sorted(rules.glob("*.rule"))} if rules.is_dir() else {},
            "files": {n: (out / n).read_text(encoding="utf-8")
                      if (out / n).is_file() else None for n in LEARNED_FILES},
            "appended": {n: (out / n).stat().st_size if (out / n).is_file()
                         else 0 for n in APPENDED_FILES}}


def roll_back(out: Path, learned: dict[str, Any] | None) -> None:
    """Put what the learner wrote in `out` back as the checkpoint `learned` left it (None:
    no checkpoint yet, nothing to undo)."""
    if learned is None:
        return
    rules = out / "rules"
    for f in rules.glob("*.rule") if rules.is_dir() else []:
        if f.name not in learned["rules"]:
            f.unlink()
    for name, text in learned["rules"].items():
        write_text(rules / name, text)
    for name, text in learned["files"].items():
        if text is None:
            (out / name).unlink(missing_ok=True)
        else:
            write_text(out / name, text)
    for name, size in learned["appended"].items():
        f = out / name
        if f.is_file() and f.stat().st_size > size:
            os.truncate(f, size)


__all__ = ["APPENDED_FILES", "LEARNED_FILES", "NOTHING_LEARNED", "is_learned", "learned",
           "roll_back"]
