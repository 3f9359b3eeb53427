"""Ask a model a recorded action-selection request again, with its user prompt reworded.

    python benchmarks/probe_wording.py --recording tests/data/bootstrap/qwen2.5-coder-1.5b.jsonl \
        --call 3 --model qwen2.5-coder-1.5b --replace 'OLD=>NEW' [--replace ...]

A prompt wording is tried here, on the very request a real run made (same system
prompt, same constraint and options, same sampling), before it is worth a whole
bootstrap and the re-recording of every fixture it would change. `--call N` is the N-th
action-selection request of the recording (1-based, in order); each `--replace` is a
literal `OLD=>NEW` substitution in its user message (OLD must occur; `\\n` in either is a
newline). Without one the request is asked unchanged, which checks that the model
reproduces the recorded reply.
Prints the option the model chose and its reply. One model process at a time.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

from cogagent.backends import GenerationParams, Message, SectionReply, load_backend


def recorded_requests(path: Path) -> list[dict]:
    """The distinct action-selection requests of a recording, in order."""
    out, seen = [], set()
    for line in path.read_text(encoding="utf-8").splitlines():
        rec = json.loads(line)
        req = rec["request"]
        c = req.get("constraint") or {}
        if c.get("kind") == "section_reply" and c.get("option_section") and \
                rec["key"] not in seen:
            seen.add(rec["key"])
            out.append(req)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recording", type=Path, required=True)
    ap.add_argument("--call", type=int, required=True, help="1-based action-selection call")
    ap.add_argument("--model", required=True)
    ap.add_argument("--replace", action="append", default=[], metavar="OLD=>NEW")
    args = ap.parse_args()
    reqs = recorded_requests(args.recording)
    if not 1 <= args.call <= len(reqs):
        sys.exit(f"--call must be 1..{len(reqs)}: the recording has {len(reqs)} "
                 "action-selection requests")
    req = reqs[args.call - 1]
    messages = [Message(m["role"], m["content"]) for m in req["messages"]]
    user = messages[-1].content
    for sub in args.replace:
        old, sep, new = (x.replace("\\n", "\n") for x in sub.partition("=>"))
        if not sep or old not in user:
            sys.exit(f"--replace {sub!r}: expected OLD=>NEW with OLD in the user prompt")
        user = user.replace(old, new)
    messages[-1] = Message("user", user)
    c = req["constraint"]
    constraint = SectionReply([tuple(s) for s in c["sections"]], c["option_section"],
                              c["options"])
    params = GenerationParams(**req["params"])
    backend = load_backend(args.model)
    t0 = time.perf_counter()
    reply = backend.complete(messages, constraint, params)
    chosen = re.search(rf'\[{re.escape(c["option_section"])}\]\n"(.*)"', reply.text)
    print(f"call {args.call}, {len(args.replace)} replacement(s), "
          f"{time.perf_counter() - t0:.0f} s: {chosen.group(1) if chosen else '?'}")
    print(reply.text)


if __name__ == "__main__":
    main()
