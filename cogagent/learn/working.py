"""Learning while working: `cogagent run` and `cogagent eval` with `--model M --learn DIR`.

Where no rule applies the model decides, as at run time with `--model`, and the decision
is chunked into DIR's rules as the bootstrap chunks it: the same LearningSource with a
ModelDecider and the bootstrap's induction writer (learn.writers.induction_writer), the
decisions in DIR/decisions.jsonl and induced.json beside them, every rule checked against
that history. The next episode runs on the rule with no model call. Utilities are learned
as the bootstrap learns them, and an episode's reward is the agent's own ending (done or
quit, the bootstrap's default): a rule only a missed episode supports is removed.

DIR (made_by.txt `learn`; outdir: no other command writes there):
    rules/*.rule, utilities.json       the rules (a rules folder `--rules DIR` reads)
    world_knowledge.json, end_conditions.json
    decisions.jsonl, induced.json      every decision, and what induction made of them
    logs/llm.jsonl, logs/events.jsonl  every exchange; rules learned, removed, ...
    state.json                         the model, the set DIR started from, each finished
                                       episode (key, ending, usage, rules), the checkpoint
`--rules SRC --learn DIR`: a new DIR starts as a copy of SRC's rules, knowledge, end
conditions, decisions and induced.json (SRC is only read); a DIR started once goes on
from itself. Each episode opens DIR, rolling back what an episode killed since the last
checkpoint wrote (learn.checkpoint), and is committed by a checkpoint naming it: an
episode killed before its commit runs again, its decisions counted once.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..atomic import remove_stale_temps, write_json, write_text
from ..backends import Backend, TokenLedger
from ..engine.agent import EpisodeResult
from ..knowledge.world import WorldKnowledge
from ..outdir import claim
from ..productions.memory import (
    ProceduralMemory,
    load_end_conditions,
    load_ruleset,
    ruleset_path,
)
from ..sim import families as task_families
from ..userfile import UserFileError, read_json, read_text
from .caller import ModelCaller
from .checkpoint import is_learned, learned, roll_back
from .curriculum import load_curriculum, load_descriptions
from .deciders import ModelDecider
from .edits import MemoryEdits
from .history import DecisionHistory
from .log import RunLog
from .selection import DEFAULT_SCALE
from .sources import LearningSource
from .writers import induction_writer

STATE_FILE = "state.json"
STATE_VERSION = 1
COPIED_FILES = ("world_knowledge.json", "end_conditions.json", "induced.json",
                "decisions.jsonl")
"""What a new DIR takes from `--rules SRC` besides its rules and utilities."""


class LearnDirError(UserFileError):
    """A --learn folder that cannot be used as asked; the message says why, in one line."""


def _read_state(path: Path) -> dict[str, Any]:
    state = read_json(path, "learning checkpoint")
    ok = (isinstance(state, dict) and isinstance(state.get("model"), str)
          and isinstance(state.get("seeded_from"), (str, type(None)))
          and isinstance(state.get("episodes"), list)
          and all(isinstance(e, dict) and isinstance(e.get("key"), str)
                  for e in state["episodes"])
          and is_learned(state.get("learned")))
    if not ok:
        raise LearnDirError(f"{path}: not a checkpoint cogagent wrote; use another --learn "
                            "folder")
    return state


def _seed(out: Path, src: Path | None) -> None:
    """DIR's first content: nothing, or a copy of SRC's rules (written in the rule language:
    Python rules are code, not copied into a folder that would then run them)."""
    rules = out / "rules"
    for f in rules.glob("*.rule") if rules.is_dir() else []:
        f.unlink()  # a copy killed before its checkpoint is made again
    for name in ("utilities.json", *COPIED_FILES):
        (out / name).unlink(missing_ok=True)
    if src is None:
        return
    if (src / "python").is_dir() and any((src / "python").glob("*.py")):
        raise LearnDirError(f"{src}: holds Python rules (python/*.py); --learn copies only "
                            "rules written in the rule language")
    memory = load_ruleset(src, python="refuse")[0]
    memory.save(out)
    for name in COPIED_FILES:
        if (src / name).is_file():
            write_text(out / name, read_text(src / name, "rules folder file"))


def open_folder(out: str | Path, rules: str | Path | None, model: str) -> dict[str, Any]:
    """Claim DIR, start it (a copy of `rules`, once) or roll it back to its checkpoint,
    and return its state. LearnDirError (or OutputFolderError) where it cannot be used."""
    out = claim(out, "learn")  # none of another command's, no link out of it
    remove_stale_temps(out)
    src = ruleset_path(rules).resolve() if rules is not None else None
    if src is not None and src == out.resolve():
        src = None  # --rules DIR --learn DIR: DIR goes on from itself
    path = out / STATE_FILE
    if path.exists():
        state = _read_state(path)
        if state["model"] != model:
            raise LearnDirError(f"{out} learns from the model {state['model']!r}; give "
                                f"--model {state['model']}, or another --learn folder")
        if src is not None and state["seeded_from"] != str(src):
            raise LearnDirError(f"{out} was started from {state['seeded_from'] or 'no rules'}"
                                f", not {src}; leave --rules out to go on with it, or use "
                                "another --learn folder")
        roll_back(out, state["learned"])
        return state
    _seed(out, src)
    state = {"version": STATE_VERSION, "model": model,
             "seeded_from": str(src) if src is not None else None, "episodes": [],
             "learned": learned(out)}
    write_json(path, state)  # the copy is committed: from now on DIR goes on from itself
    return state


def episodes(out: str | Path) -> list[dict[str, Any]]:
    """The episodes DIR has committed, in order (none for a DIR not started)."""
    path = Path(out) / STATE_FILE
    return list(_read_state(path)["episodes"]) if path.exists() else []


def committed(out: str | Path) -> set[str]:
    """The keys of the episodes DIR has committed."""
    return {e["key"] for e in episodes(out)}


def task_families_known(memory: ProceduralMemory) -> list[str]:
    """The families a decision may be of: the curriculum's, every registered family's,
    and the rules' own."""
    return list(dict.fromkeys([*load_curriculum(),
                               *(f.pattern for f in task_families.TASK_FAMILIES),
                               *memory.families()]))


class WorkLearner:
    """DIR opened for one episode: its memory, knowledge and end conditions for the agent,
    the learning source to consult, and `commit` once the episode's results are written."""

    def __init__(self, out: str | Path, backend: Backend, *,
                 ledger: TokenLedger | None = None, rules: str | Path | None = None,
                 scale: float = DEFAULT_SCALE):
        self.out = Path(out)
        self.state = open_folder(self.out, rules, backend.config.id)
        self.log = RunLog(self.out / "logs")
        self.call = ModelCaller(backend, ledger, self.log)
        self.memory = ProceduralMemory.load(self.out)
        self.memory.path = self.out
        self.world = WorldKnowledge.load(self.out / "world_knowledge.json")
        self.end_conditions = load_end_conditions(self.out)
        history = DecisionHistory(self.out / "decisions.jsonl")
        families = task_families_known(self.memory)
        decider = ModelDecider(self.call, families, end_conditions=self.end_conditions,
                               descriptions=load_descriptions(), scale=scale)
        writer = induction_writer(decider, self.memory, families, self.out, history,
                                  self.log, MemoryEdits(self.memory))
        self.source = LearningSource(decider, writer, call=self.call, families=families,
                                     history=history, log=self.log)

    def next_key(self) -> str:
        """The key of `cogagent run`'s next episode in DIR."""
        return f"run:{len(self.state['episodes']) + 1}"

    def episode_ended(self, result: EpisodeResult) -> None:
        """The agent's own ending is the reward, as the bootstrap's default."""
        self.source.episode_ended(result.ended_by in ("done", "quit"))

    def commit(self, key: str, result: EpisodeResult) -> None:
        """The checkpoint naming the episode `key`: what it learned is kept from now on."""
        self.memory.save_utilities()
        self.world.save()
        self.state["episodes"].append({"key": key, "task": result.task,
                                       "ended_by": result.ended_by, "steps": result.steps,
                                       "decisions": result.decisions,
                                       **result.usage.to_record(),
                                       "rules": len(self.memory)})
        self.state["learned"] = learned(self.out)
        write_json(self.out / STATE_FILE, self.state)


__all__ = ["LearnDirError", "WorkLearner", "committed", "episodes", "open_folder"]
