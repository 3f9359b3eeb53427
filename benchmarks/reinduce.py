"""The same decisions, another rule writer: re-induce a bootstrap's rules from its recorded
decisions (decisions.jsonl) with the inducer as it is now, learn their utilities with no
model (learn.practice), and evaluate the set, with no model call anywhere.

A change to induction (learn.induce, learn.facts) is judged here in minutes instead of a
bootstrap (20-60 min of model time): the model's decisions are held fixed. It is a proxy,
not the closed loop: in a bootstrap other rules lead to other states and so to other
decisions. Choose on the dev kitchen (home_kitchen); report the testing kitchen.

    python benchmarks/reinduce.py RUN OUT [--scenes home_kitchen,test_kitchen]

RUN is a bootstrap folder (cogagent bootstrap --out RUN, rule writer `induce`). Its rules
that induction did not write (goal and ending rules) are kept as they are. The order of
learning is the run's: each decision is taken in the order it was recorded; the
decisions of an episode that missed its goal (every one marked by `failed_key` lines as
it ended) are forgotten where the run forgot them, and so are the detours of one that
reached it (marked as it ended); a decision marked failed mid-episode (its action
failed) is only marked. Not replayed: a decision made again in a state on
record is on file once, and the run learned from it again where the harness does not
(5deeeea's run: clearing's first decision, forgotten after each failed attempt and
learned again in the next; 27 of its 29 rules come out byte for byte, that one missing).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from cogagent import api
from cogagent.evaluation.protocol import KITCHEN_SHUFFLE
from cogagent.learn.config import LearnerConfig
from cogagent.learn.history import DecisionRecord
from cogagent.learn.induce import DETOURS, NOT_REACHED, Inducer
from cogagent.learn.practice import practice
from cogagent.productions.memory import ProceduralMemory
from cogagent.productions.rule_lang import compile_rules
from cogagent.userfile import UserFileError, read_json, read_text

DEFAULTS = LearnerConfig()
"""The bootstrap's learner switches: re-induction induces as the bootstrap does."""


def _lines(run: Path) -> list[dict]:
    """decisions.jsonl's lines in order, the failure marks among them (DecisionHistory
    folds them into the records); a last line cut by a kill is left out, as there."""
    lines = read_text(run / "decisions.jsonl", "decisions file").splitlines()
    out = []
    for n, line in enumerate(lines, 1):
        if line.strip():
            try:
                out.append(json.loads(line))
            except ValueError:
                if n == len(lines):
                    break
                raise UserFileError(f"{run}/decisions.jsonl:{n}: not JSON") from None
    return out


def reinduce(run: Path, out: Path, *, specific: bool = True,
             refit: bool = DEFAULTS.refit_forgotten, typed: bool = DEFAULTS.typed_arguments,
             typed_places: bool = DEFAULTS.typed_places) -> dict:
    """Write OUT/rules (OUT must not exist): the run's non-induced rules and the rules
    induced again from its decisions. Returns counts of what induction did."""
    induced = {r["name"] for r in read_json(run / "induced.json", "induced rules file")["rules"]}
    (out / "rules").mkdir(parents=True)  # FileExistsError on a folder already there
    memory = ProceduralMemory()
    for f in sorted((run / "rules").glob("*.rule")):
        if f.stem not in induced:
            shutil.copy(f, out / "rules" / f.name)
            for p in compile_rules(f.read_text(), source="goal"):
                memory.add(p)
    lines = _lines(run)
    families = list(dict.fromkeys(d["family"] for d in lines if "family" in d))
    ind = Inducer(memory, families, None, specific=specific, typed=typed,
                  typed_places=typed_places)
    hist: list[DecisionRecord] = []
    by_key: dict[str, DecisionRecord] = {}
    episode: list[str] = []  # keys of the decisions of the episode under way
    marks: list[str] = []  # failed_key lines since the last decision
    counts: dict[str, int] = {}

    def settle(next_rec: DecisionRecord | None) -> None:
        """Marks followed by a new episode (or the end) were made as the episode ended:
        with every decision of it marked, it missed its goal, and its decisions are
        forgotten; else the marked ones were its detours, and they are; as
        sources.episode_ended does."""
        nonlocal episode
        last = by_key[episode[-1]] if episode else None
        # steps count the episode's, subtasks' included: a new episode starts again
        new_episode = next_rec is None or last is None or next_rec.step <= last.step
        # an episode that missed its goal has every decision marked (its action failing
        # marks only one); one that reached it, its detours (marked as it ended)
        if marks and new_episode:
            failed = all(by_key[k].failed for k in episode)
            gone = set(episode) if failed else set(marks) & set(episode)
            for ev in ind.forget(gone, NOT_REACHED if failed else DETOURS,
                                hist if refit else None):
                counts[ev.kind] = counts.get(ev.kind, 0) + 1
        marks.clear()
        if new_episode:
            episode = []

    for d in lines:
        if set(d) == {"failed_key"}:
            if (r := by_key.get(d["failed_key"])) is not None:
                r.failed = True
            marks.append(d["failed_key"])
            continue
        rec = DecisionRecord.from_dict(d)
        settle(rec)
        if rec.key in by_key:
            continue
        by_key[rec.key] = rec
        hist.append(rec)
        episode.append(rec.key)
        for ev in ind.learn(rec, hist):
            counts[ev.kind] = counts.get(ev.kind, 0) + 1
    settle(None)
    for name in ind.rules:
        (out / "rules" / f"{name}.rule").write_text(memory.productions[name].source_text())
    return {"decisions": len(hist), "induced": len(ind.rules), **counts}


def successes(folder: Path) -> dict[str, str]:
    res = read_json(folder / "results.json", "results")
    return {r["family"]: f"{r['success']}/{r['trials']}" for r in res["results"]
            if r.get("agent") == "bootstrapped"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--scenes", default="home_kitchen,test_kitchen",
                    help="kitchens to evaluate in (the first is the dev kitchen)")
    ap.add_argument("--teacher", action="store_true",
                    help="the run's decider was a teacher (induction not `specific`)")
    on_off = argparse.BooleanOptionalAction  # each default the bootstrap's
    ap.add_argument("--refit", action=on_off, default=DEFAULTS.refit_forgotten,
                    help="a rule that loses decisions is fitted again to those left "
                    "(LearnerConfig.refit_forgotten)")
    ap.add_argument("--typed", action=on_off, default=DEFAULTS.typed_arguments,
                    help="a rule's things of a slot's kind keep whether they are of the "
                    "slot's type (LearnerConfig.typed_arguments)")
    ap.add_argument("--typed-places", action=on_off, default=DEFAULTS.typed_places,
                    help="with --typed, a rule's receptacles keep whether they hold a thing "
                    "of an object slot's type (LearnerConfig.typed_places)")
    a = ap.parse_args(argv)
    if a.out.exists():  # never a folder of the user's emptied, nor old evaluations resumed
        print(f"reinduce: {a.out} exists: give a new folder", file=sys.stderr)
        return 1
    try:
        t0 = time.time()
        got = reinduce(a.run, a.out / "induced", specific=not a.teacher,
                       refit=a.refit, typed=a.typed,
                       typed_places=a.typed_places)
        t1 = time.time()
        practice(a.out / "induced", a.out / "set", attempts=10, options=KITCHEN_SHUFFLE)
        row = {"run": str(a.run), **got, "induce_s": round(t1 - t0, 1)}
        for scene in a.scenes.split(","):
            api.evaluate(a.out / f"eval_{scene}", rules=a.out / "set", scene=scene)
            row[scene] = successes(a.out / f"eval_{scene}")
    except (UserFileError, OSError, KeyError, ValueError) as e:
        print(f"reinduce: {e}", file=sys.stderr)
        return 1
    print(json.dumps(row))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
