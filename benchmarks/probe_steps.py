"""Two more ways of asking a small model for the kind of a step, scored, on the decision
set's step items (neither done nor quit right; asked without them, as `--steps` does).

    python benchmarks/probe_steps.py --model qwen2.5-coder-1.5b --limit 24 --way letters
    python benchmarks/probe_steps.py --model qwen2.5-coder-1.5b --limit 24 --way facts

A step's *kind* (its option template: move to a receptacle, open one, explore one, find
an object, ...) is what bench_decisions.py --steps found the model choosing wrong; the
argument comes after. These ways try to make the kind a question the model can answer:

* `letters`: the compact situation (decide.compact_user, without its option list), then
  the kinds as a lettered list, "Answer with the letter alone"; each letter's
  log-probability as the reply. Scored in the listed order and reversed (the sum removes
  position bias, as in the multiple-choice literature), and against the same lists after
  the task line alone (`cal`: contextual calibration, the situation's shift only); plus
  "Should the robot now <kind>? Answer yes or no." per kind after the situation (`yn`)
  and after the task line alone (`yncal`, its margin minus that).
* `facts`: per kind, its most relevant option (the task's things first, then unexplored
  receptacles, then the nearest) asked as "Should the robot <option> next?" after only
  the task, the gripper and the facts about the task's and the option's things (`ctx`),
  and minus the same question after the task line alone (`cal`).

Prints one line per item and, per scoring, how many items got an acceptable kind (and,
for `facts`, an acceptable option). Research probes, not ways of the learner: none came
near bench_decisions' options (benchmarks/RESULTS.md). One model process at a time.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_decisions import DEFAULT_SET, MEMORY, open_backend  # noqa: E402
from cogagent.backends import Message  # noqa: E402

from cogagent.learn.curriculum import describe_task, load_descriptions  # noqa: E402
from cogagent.learn.decide import grouped, kind_phrase  # noqa: E402
from cogagent.learn.decision_set import item_request, load_items  # noqa: E402
from cogagent.learn.ids import option_kind  # noqa: E402
from cogagent.learn.prompts import system_prompt  # noqa: E402
from cogagent.learn.selection import build_options  # noqa: E402
from cogagent.learn.views import compact_user  # noqa: E402
from cogagent.productions.base import DONE, QUIT  # noqa: E402
from cogagent.sim.catalog import normalize_type  # noqa: E402
from cogagent.sim.families import (
    task_family,  # noqa: E402
    task_variables,  # noqa: E402
)

LETTERS = "ABCDEFGHIJKLMNOP"


def step_items(limit: int) -> list[dict]:
    items = [i for i in load_items(DEFAULT_SET)
             if DONE not in i["acceptable"] and QUIT not in i["acceptable"]]
    if limit and len(items) > limit:
        step = len(items) / limit
        items = [items[int(k * step)] for k in range(limit)]
    return items


def request_of(item: dict):
    req = item_request(item, MEMORY)
    return dataclasses.replace(req, options=[o for o in req.options if o not in (DONE, QUIT)])


def margin(backend, user: str) -> float:
    """log P(yes) - log P(no) as the reply to `user`."""
    msgs = [Message("system", system_prompt()), Message("user", user)]
    lp = backend.score(msgs, "", ["yes", "no"]).extra["logprobs"]
    return lp[0][0] - lp[1][0]


def phrase(kind: str, members: list) -> str:
    """A kind in words; a kind of one option names its thing (`open Cabinet_1`)."""
    text = kind_phrase(kind)
    if len(members) == 1 and members[0][1]:
        v = members[0][1][0]
        text = text.replace("a receptacle", v).replace("an object", v)
    return text


def ask_letters(backend, req, names, phrases, descriptions) -> dict:
    user = compact_user(req, [], [], descriptions).split("\nOptions:")[0]
    task_only = user.split("\n")[0]
    res: dict[str, dict[str, float]] = {}
    for order in ("fwd", "rev", "pfwd", "prev"):
        base = task_only if order.startswith("p") else user
        idx = list(range(len(names)))
        if order.endswith("rev"):
            idx.reverse()
        lines = "\n".join(f"{LETTERS[j]}. {phrases[i]}" for j, i in enumerate(idx))
        msgs = [Message("system", system_prompt()), Message(
            "user", f"{base}\nWhat should the robot do next?\n{lines}\n"
            "Answer with the letter alone.")]
        lp = backend.score(msgs, "", [LETTERS[j] for j in range(len(idx))]).extra["logprobs"]
        res[order] = {names[i]: lp[j][0] for j, i in enumerate(idx)}
    for key, base in (("yn", user), ("pyn", task_only)):
        res[key] = {n: margin(backend, f"{base}\nShould the robot now {phrases[i]}? "
                              "Answer yes or no.") for i, n in enumerate(names)}
    return res


LETTER_SCORES = {
    "fwd": lambda r, n: r["fwd"][n],
    "both": lambda r, n: r["fwd"][n] + r["rev"][n],
    "cal": lambda r, n: r["fwd"][n] + r["rev"][n] - r["pfwd"][n] - r["prev"][n],
    "yn": lambda r, n: r["yn"][n],
    "yncal": lambda r, n: r["yn"][n] - r["pyn"][n],
}


def words(option: str) -> str:
    return option.split(": ", 1)[1].replace("a/an ", "").strip("'")


def thing_facts(env, v: str) -> list[str]:
    """What the agent knows of a receptacle, an object or (a type) one of its kind."""
    if v in env.receptacles:
        r = env.receptacles[v]
        f = [f"{v} is in front of the robot" if env.location == v
             else f"{v} is {env.distance_to(v):.1f} m away"]
        if r.openable and r.is_open is not None:
            f.append(f"{v} is {'open' if r.is_open else 'closed'}")
        if r.explored:
            f.append(f"{v} has been explored" + (
                f" and holds {', '.join(sorted(r.contents)[:3])}" if r.contents
                else " and is empty"))
        else:
            f.append(f"{v} has not been explored")
        return f
    if v in env.objects:
        o = env.objects[v]
        f = ["the robot holds " + v if o.location == "RobotGripper" else
             f"{v} is in/on {o.location}" + (" in view" if o.visible else " out of view")]
        if o.is_sliced:
            f.append(f"{v} is sliced")
        return f
    seen = [o for o in env.objects.values() if normalize_type(o.type) == normalize_type(v)]
    return [f"no {v} has been seen"] if not seen else thing_facts(env, seen[0].id)


def sentence(s: str) -> str:
    return s[0].upper() + s[1:] + "."


def ask_facts(backend, req, kinds, names, descriptions) -> tuple[dict, dict]:
    env, task = req.situation.env, req.situation.task
    fam = task_family(task)
    tvals = list(task_variables(task, fam.pattern).values()) if fam else []
    tnorm = {normalize_type(v) for v in tvals}

    def relevance(member):
        _o, vals = member
        named = sum(1 for v in vals if normalize_type(env.type_of(v) or v) in tnorm
                    or normalize_type(v) in tnorm)
        unexplored = sum(1 for v in vals
                         if v in env.receptacles and not env.receptacles[v].explored)
        near = sum(env.distance_to(v) for v in vals
                   if v in env.receptacles or v in env.objects)
        return (-named, -unexplored, near)

    held = env.gripper
    base = [f'The robot\'s task is "{task}": {describe_task(task, descriptions)}.',
            f"The robot holds {held}." if held else "The robot holds nothing."]
    for v in tvals:
        base += [sentence(s) for s in thing_facts(env, v)]
    res: dict[str, dict[str, float]] = {"ctx": {}, "free": {}}
    reps = {}
    for n in names:
        option, vals = min(kinds[n], key=relevance)
        reps[n] = option
        facts = [sentence(s) for v in vals for s in thing_facts(env, v)
                 if sentence(s) not in base]
        q = f"\nShould the robot {words(option)} next? Answer yes or no."
        res["ctx"][n] = margin(backend, "\n".join(base + facts) + q)
        res["free"][n] = margin(backend, base[0] + q)
    return res, reps


FACT_SCORES = {"ctx": lambda r, n: r["ctx"][n],
               "cal": lambda r, n: r["ctx"][n] - r["free"][n]}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default="qwen2.5-coder-1.5b")
    p.add_argument("--way", choices=("letters", "facts"), default="letters")
    p.add_argument("--limit", type=int, default=24, help="every k-th of the step items")
    p.add_argument("--json", help="write the per-item scores here")
    args = p.parse_args(argv)
    backend = open_backend(args.model, None, None)
    descriptions = load_descriptions()
    scores = LETTER_SCORES if args.way == "letters" else FACT_SCORES
    rows = []
    for it in step_items(args.limit):
        req = request_of(it)
        kinds, names, _shown = grouped(req, build_options(req, {}).legal)
        wanted = {option_kind(a, req)[0] for a in it["acceptable"]}
        t0 = time.perf_counter()
        if args.way == "letters":
            phrases = [phrase(n, kinds[n]) for n in names]
            res, reps = ask_letters(backend, req, names, phrases, descriptions), {}
        else:
            res, reps = ask_facts(backend, req, kinds, names, descriptions)
        row = {"id": it["id"], "family": it["family"], "names": names, "reps": reps,
               "acceptable": it["acceptable"], "wanted": sorted(wanted), "scores": res,
               "seconds": round(time.perf_counter() - t0, 1)}
        rows.append(row)
        picks = {k: max(names, key=lambda n, f=f: f(res, n)) for k, f in scores.items()}
        print(it["family"], row["seconds"], " ".join(
            f"{k}={'ok' if n in wanted else kind_phrase(n)}" for k, n in picks.items()),
            "| want", ", ".join(kind_phrase(k) for k in sorted(wanted)), flush=True)
    for k, f in scores.items():
        kind_ok = sum(max(r["names"], key=lambda n, f=f, r=r: f(r["scores"], n)) in r["wanted"]
                      for r in rows)
        line = f"{k}: kind right on {kind_ok}/{len(rows)}"
        if args.way == "facts":
            opt_ok = sum(r["reps"][max(r["names"], key=lambda n, f=f, r=r: f(r["scores"], n))]
                         in r["acceptable"] for r in rows)
            line += f", option right on {opt_ok}/{len(rows)}"
        print(line)
    print(f"mean seconds per item: {sum(r['seconds'] for r in rows) / max(1, len(rows)):.1f}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
