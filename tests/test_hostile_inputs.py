"""Hostile ground (issue 33): a server's words never print a key, big or deep values and
unbounded inputs end a command with one error line in bounded time and memory, and no raw
control byte reaches the terminal. The cases of the issue one by one, then a small
generator of hostile inputs (seed files spoilt by a table of mutations) fed through the
real CLI, each asserted to be refused with one line, no traceback and no control byte,
within a few seconds."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
import tracemalloc
import zlib
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler
from pathlib import Path

import pytest
from click.testing import CliRunner
from loopback import OK, Answer, LoopbackServer

from cogagent.cli import main

KITCHEN = json.loads((Path(__file__).parents[1] / "cogagent" / "sim" / "scenes"
                      / "test_kitchen.json").read_text())
GOOD_RULE = ('RULE find_done\nFAMILY "find a/an <object>"\nIF is_a(<o>, <object:type>)\n'
             "AND visible(<o>)\nTHEN special action: 'done'\n")
KEY = "sk-test-0123456789abcdefSECRET"
ESC = "\x1b]0;PWNED\x07\u202e\x1b[2J"
"""An OSC title, a bell, a right-to-left override and a clear-screen."""


def control_bytes(text: str) -> list[str]:
    return [c for c in text if not (c.isprintable() or c == "\n")]


def refused(args: list[str], input: str | None = None, seconds: float = 5.0) -> str:
    """Run the command in-process; assert it ends with one error line (its last), a
    non-zero exit, no traceback and no control byte, within `seconds`; the line."""
    t0 = time.monotonic()
    r = CliRunner().invoke(main, args, input=input)
    took = time.monotonic() - t0
    assert r.exception is None or isinstance(r.exception, SystemExit), (
        f"{args}: {type(r.exception).__name__}: {r.exception}")
    lines = r.output.strip().splitlines()
    errors = [line for line in lines if line.startswith("Error: ") or ": FAILED: " in line]
    assert r.exit_code != 0, f"{args} exited 0:\n{r.output[-2000:]}"
    assert len(errors) == 1 and lines[-1] == errors[0], f"{args}:\n{r.output[-2000:]}"
    assert not control_bytes(r.output), f"{args}: {control_bytes(r.output)[:5]}"
    assert took < seconds, f"{args} took {took:.1f}s"
    return errors[0]


def shown(args: list[str], input: str | None = None) -> str:
    """The output of a command that may succeed; asserted free of control bytes."""
    r = CliRunner().invoke(main, args, input=input)
    assert r.exception is None or isinstance(r.exception, SystemExit), r.exception
    assert not control_bytes(r.output), control_bytes(r.output)[:5]
    return r.output


def rules_dir(tmp: Path, text: str, utilities: str | None = None) -> Path:
    d = tmp / "rules_dir"
    (d / "rules").mkdir(parents=True, exist_ok=True)
    (d / "rules" / "r.rule").write_text(text)
    if utilities is not None:
        (d / "utilities.json").write_text(utilities)
    return d


def write(tmp: Path, name: str, content: str | bytes) -> Path:
    p = tmp / name
    p.write_bytes(content if isinstance(content, bytes) else content.encode())
    return p


def toml(tmp: Path, text: str) -> Path:
    return write(tmp, "model.toml", text)


def replay_toml(tmp: Path, recording: Path | str, name: str = "replay.toml") -> Path:
    return write(tmp, name, f'id = "rp"\nbackend = "replay"\n[options]\npath = "{recording}"\n'
                            'model = "baseline-first"\n')


# ----------------------------------------------------------------- a hostile server
def _bomb(size: int) -> bytes:
    """`size` bytes of zeros gzipped (about a thousandth of that)."""
    z = zlib.compressobj(9, zlib.DEFLATED, 31)
    block = bytes(1 << 20)
    return b"".join([z.compress(b'{"a": "'), *(z.compress(block) for _ in range(size >> 20)),
                     z.flush()])


class HostileServer(LoopbackServer):
    """An OpenAI-compatible endpoint that answers every request as `mode` says."""

    def __init__(self) -> None:
        super().__init__()
        self.bomb = _bomb(256 << 20)

    def answer(self, handler: BaseHTTPRequestHandler) -> Answer:
        return self.reply(handler.headers.get("Authorization", ""))

    def reply(self, auth: str) -> tuple[int, dict[str, str], bytes]:
        usage = {"many": "many", "nan": float("nan"), "negative": -3}
        if self.mode == "echo-auth":  # a proxy's 400 quoting the request, and long
            return 400, {}, json.dumps({"error": {"message": (
                f"bad request: headers were {{'Authorization': '{auth}'}} " + "x" * 5000)}}
            ).encode()
        if self.mode in usage:
            return 200, {}, json.dumps({**OK, "usage": {
                "prompt_tokens": 3, "completion_tokens": usage[self.mode]}}).encode()
        if self.mode == "bomb":
            return 200, {"content-encoding": "gzip"}, self.bomb
        if self.mode == "deep":
            return 200, {}, b'{"a": ' + b"[" * 200_000 + b"]" * 200_000 + b"}"
        if self.mode == "escapes":
            return 200, {}, json.dumps({**OK, "choices": [{**OK["choices"][0], "message": {
                "role": "assistant", "content": f"[Current Task] {ESC}"}}]}).encode()
        return 200, {}, json.dumps(OK).encode()


@pytest.fixture(scope="module")
def server():
    pytest.importorskip("openai")
    s = HostileServer()
    yield s
    s.close()


def server_toml(tmp: Path, url: str, **options: object) -> Path:
    opts = {"model": "m", "api_key": KEY, "structured": "none", "timeout": 20.0,
            "max_retries": 0, "base_url": url, **options}
    return toml(tmp, 'id = "hostile"\nbackend = "openai"\n[options]\n'
                + "".join(f"{k} = {json.dumps(v)}\n" for k, v in opts.items()))


def ask(server: HostileServer, mode: str):
    from cogagent.backends import Message
    from cogagent.backends.config import parse_config
    from cogagent.backends.openai_backend import OpenAIBackend

    server.mode = mode
    b = OpenAIBackend(parse_config({"id": "hostile", "backend": "openai", "options": {
        "model": "m", "api_key": KEY, "structured": "none", "timeout": 20.0,
        "max_retries": 0, "base_url": server.url}}, "test"))
    return b.complete([Message("user", "hi")])


def test_an_error_body_echoing_the_key_is_redacted_and_cut(server, tmp_path):
    server.mode = "echo-auth"
    last = refused(["models", "check", str(server_toml(tmp_path, server.url))])
    assert "HTTP 400" in last and "Bearer [redacted]" in last
    assert KEY not in last and KEY[:12] not in last and len(last) < 800


@pytest.mark.parametrize("mode", ["many", "nan", "negative"])
def test_usage_that_is_no_token_count_names_the_endpoint_and_the_model(server, mode):
    from cogagent.backends import BackendError

    with pytest.raises(BackendError) as e:
        ask(server, mode)
    msg = str(e.value)
    assert server.url in msg and "model 'm'" in msg and "usage.completion_tokens" in msg


def test_a_gzip_bomb_is_refused_in_bounded_memory(server):
    from cogagent.backends import BackendError

    tracemalloc.start()
    try:
        with pytest.raises(BackendError, match="more than 33,554,432 bytes decompressed"):
            ask(server, "bomb")  # 256 MiB of zeros, 260 kB on the wire
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 100 << 20  # was the whole reply and more: 2 GB for 1 GiB


def test_a_reply_nested_200000_deep_is_a_malformed_reply(server):
    from cogagent.backends import BackendError

    with pytest.raises(BackendError, match="nested too deeply"):
        ask(server, "deep")


def test_a_good_reply_still_comes_through_the_bounded_reader(server):
    assert ask(server, "ok").text == "hello"


def test_escapes_in_a_model_reply_are_shown_escaped(server, tmp_path):
    server.mode = "escapes"
    out = shown(["models", "check", str(server_toml(tmp_path, server.url))])
    assert "NO: " in out and "\\x1b]0;PWNED\\x07" in out


# ------------------------------------------------------ big or deep values: one line
def _kitchen_4000_digits(tmp: Path) -> list[str]:
    k = {**KITCHEN, "robot_start": [int("9" * 4000), 0, 0]}
    return ["scenes", "--check", str(write(tmp, "k.json", json.dumps(k)))]


def _eval_json_a_list(tmp: Path) -> list[str]:
    (tmp / "ev").mkdir()
    write(tmp / "ev", "eval.json", "[1, 2]")
    return ["eval", "--out", str(tmp / "ev"), "--tasks", "find", "--trials", "1"]


BIG_OR_DEEP: dict[str, tuple[Callable[[Path], list[str]], str]] = {
    "a 4,000-digit position": (_kitchen_4000_digits, "robot_start: must be a list of three"),
    "a 400-digit utility": (lambda t: ["rules", "show", str(rules_dir(
        t, GOOD_RULE, '{"find_done": {"utility": ' + "9" * 400 + "}}"))],
        "utility must be a finite number"),
    "NOT nested 5,000 deep": (lambda t: ["rules", "show", str(rules_dir(
        t, 'RULE x\nFAMILY "find a/an <object>"\nIF ' + "NOT (" * 5000 + "visible(<object>)"
        + ")" * 5000 + "\nTHEN special action: 'done'\n"))], "cannot be nested"),
    "TOML nested 100,000 deep": (lambda t: ["models", "check", str(toml(
        t, 'id = "m"\nbackend = "replay"\nx = ' + "[" * 100_000 + "]" * 100_000 + "\n"))],
        "nested too deeply"),
    "timeout = 1e10": (lambda t: ["models", "check", str(toml(
        t, 'id = "m"\nbackend = "openai"\n[options]\nmodel = "x"\ntimeout = 1e10\n'))],
        "timeout must be at most 86400 seconds"),
    'base_url = "http://[::1"': (lambda t: ["models", "check", str(toml(
        t, 'id = "m"\nbackend = "openai"\n[options]\nmodel = "x"\n'
           'base_url = "http://[::1"\n'))], "is not a URL"),
    "a chunk pattern {n.foo}": (lambda t: ["models", "check", str(toml(
        t, 'id = "m"\nbackend = "llama_cpp"\n[weights]\nfilename = "m.gguf"\n'
           '[weights.chunks]\npackage = "p{n.foo}"\nfile = "f"\ncount = 2\n'))],
        "may use only {n} and {k}"),
    "an eval.json that is a list": (lambda t: _eval_json_a_list(t),
                                    "not an evaluation's settings"),
}


@pytest.mark.parametrize("case", BIG_OR_DEEP)
def test_a_big_or_deep_value_is_one_error_line(case, tmp_path):
    make, expected = BIG_OR_DEEP[case]
    assert expected in refused(make(tmp_path))


def recording(tmp: Path) -> Path:
    """A real recording (the no-model baseline's replies), one record a line."""
    rec = tmp / "real.jsonl"
    r = CliRunner().invoke(main, ["run", "find a/an egg", "--model", "baseline-first",
                                  "--agent", "action-only", "--record", str(rec),
                                  "--max-steps", "1"])
    assert r.exception is None or isinstance(r.exception, SystemExit), r.exception
    return rec


@pytest.fixture(scope="module")
def record_line(tmp_path_factory) -> dict:
    return json.loads(recording(tmp_path_factory.mktemp("rec")).read_text().splitlines()[0])


@pytest.mark.parametrize("field,value", [("text", 5), ("prompt_tokens", "x"),
                                         ("seconds", float("nan")), ("cached_tokens", -1),
                                         ("extra", [])])
def test_a_replay_record_with_a_wrong_typed_field_is_one_error_line(record_line, tmp_path,
                                                                    field, value):
    rec = {**record_line, "completion": {**record_line["completion"], field: value}}
    cfg = replay_toml(tmp_path, write(tmp_path, "bad.jsonl", json.dumps(rec) + "\n"))
    last = refused(["run", "find a/an egg", "--model", str(cfg), "--agent", "action-only"])
    assert f"bad.jsonl:1: bad replay record: its completion's '{field}' must be" in last


def test_ray_that_cannot_start_is_one_error_line_and_leaves_no_session(tmp_path,
                                                                        monkeypatch):
    ray = pytest.importorskip("ray")
    folders: list[Path] = []

    def cannot_start(**kw):  # as Ray fails where its GCS cannot start: after the folder
        folders.append(Path(kw["_temp_dir"]) / "session_2026-01-01_00-00-00_1")
        folders[-1].mkdir(parents=True)
        raise RuntimeError("Failed to start the GCS server.\nSee its log.")

    monkeypatch.setattr(ray, "init", cannot_start)
    args = ["eval", "--rules", "handwritten", "--out", str(tmp_path / "ev"), "--tasks", "find",
            "--trials", "1", "--executor", "ray"]
    assert "a local Ray cannot start: RuntimeError: Failed to start" in refused(args)
    assert folders and not folders[0].parent.exists()
    monkeypatch.setitem(sys.modules, "ray", None)  # Ray not installed
    assert "--executor ray needs Ray" in refused(args)


# ------------------------------------------------------------- bounded memory and time
def cogagent(*args: str, stdin=None, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cogagent.cli", *args], stdin=stdin,
                          capture_output=True, text=True, timeout=timeout)


def test_play_reading_a_line_without_end_stops_at_the_line_limit():
    t0 = time.monotonic()
    with open("/dev/zero", "rb") as zero:
        r = cogagent("play", "--scene", "test_kitchen", stdin=zero)
    assert time.monotonic() - t0 < 20  # it read 3.9 GB, then a MemoryError
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines() == [
        "Error: standard input: a line longer than 1,048,576 characters"]


@pytest.mark.parametrize("what", ["kitchen", "replay"])
def test_a_3_gb_file_is_refused_unread(tmp_path, what):
    big = tmp_path / "big.json"
    with open(big, "wb") as f:
        f.truncate(3 << 30)  # sparse: no disk, and nothing to read but its size
    args = (["scenes", "--check", str(big)] if what == "kitchen" else
            ["run", "find a/an egg", "--model", str(replay_toml(tmp_path, big))])
    assert "bytes is too big (at most 67,108,864)" in refused(args)


def test_ten_million_chunks_are_refused_at_once(tmp_path):
    cfg = toml(tmp_path, 'id = "m"\nbackend = "llama_cpp"\n[weights]\nfilename = "m.gguf"\n'
                         '[weights.chunks]\npackage = "p{n}"\nfile = "f"\ncount = 10000000\n')
    assert "count must be at most 1000" in refused(["models", "check", str(cfg)], seconds=3)


def test_a_condition_of_10000_variables_is_refused(tmp_path):
    conds = "\n".join(("IF " if i == 0 else "AND ") + f"visible(<v{i}>)" for i in range(10_000))
    d = rules_dir(tmp_path, 'RULE x\nFAMILY "find a/an <object>"\n' + conds
                  + "\nTHEN special action: 'done'\n")
    assert "10000 conditions; a rule has at most 32" in refused(["rules", "show", str(d)])
    d = rules_dir(tmp_path, 'RULE x\nFAMILY "find a/an <object>"\nIF NOT ('
                  + " AND ".join(f"visible(<v{i}>)" for i in range(20))
                  + ")\nTHEN special action: 'done'\n")
    assert "variables; a rule names at most 16" in refused(["rules", "show", str(d)])


def test_a_search_over_every_receptacle_gives_up_in_bounded_time(tmp_path):
    """Six variables each over every receptacle, then a pair that never holds: 30 s for
    one step; the search gives up after MAX_SEARCH steps and the rule does not apply."""
    conds = [f"receptacle(<v{i}>)" for i in range(6)] + ["NOT same(<v4>, <v5>)",
                                                         "same(<v4>, <v5>)"]
    d = rules_dir(tmp_path, 'RULE x\nFAMILY "find a/an <object>"\n' + "\n".join(
        ("IF " if i == 0 else "AND ") + c for i, c in enumerate(conds))
        + "\nTHEN special action: 'done'\n")
    t0 = time.monotonic()
    out = shown(["run", "find a/an egg", "--rules", str(d), "--max-steps", "1"])
    assert time.monotonic() - t0 < 10 and "ended by no_rule" in out


def test_a_family_of_60_slots_is_refused(tmp_path):
    fam = " ".join(f"<s{i}>" for i in range(60))
    d = rules_dir(tmp_path, f'RULE x\nFAMILY "{fam}"\nTHEN special action: \'done\'\n')
    assert "names 60 slots; at most 8" in refused(["rules", "show", str(d)])


def _lazy_regex(family: str) -> re.Pattern[str]:
    """How families were matched (and how FamilyPattern must still match)."""
    parts = re.split(r"(<[a-z_][a-z0-9_]*>)", family.strip())
    return re.compile("".join(f"(?P<{p[1:-1]}>.+?)" if p.startswith("<") else re.escape(p)
                              for p in parts), re.IGNORECASE)


FAMILIES = ["find a/an <object>", "pick and place a/an <object> in/on a/an <receptacle>",
            "<a> <b>", "<a><b>", "x <a> y <b> z", "<a> in <b> in <c>", "K<a>k", "<a> ",
            "clear the countertops"]
TASKS = ["find a/an apple", "FIND A/AN Butter Knife", "pick and place a/an apple in/on a/an "
         "fridge in/on a/an sink", "a b c", "ab", "x 1 y 2 z y 3 z", "p in q in r in s",
         "\u212a apple k", "a b \n", "find a/an \napple", "clear the countertops", ""]


def test_the_family_matcher_is_linear_and_matches_as_the_regex_did():
    from cogagent.productions.base import family_regex

    for fam in FAMILIES:
        for task in TASKS:
            old, new = _lazy_regex(fam).fullmatch(task), family_regex(fam).fullmatch(task)
            assert (old is None) == (new is None), (fam, task)
            assert old is None or old.groupdict() == new.groupdict(), (fam, task)
    fam = " ".join(f"<s{i}>" for i in range(8)) + " end"
    times = {}
    for n in (20_000, 80_000):
        t0 = time.monotonic()
        assert family_regex(fam).fullmatch(" ".join("w" * n)) is None
        times[n] = time.monotonic() - t0
    assert times[80_000] < 1.0  # the regex: 18 s for 30 slots on a task of 60 words


# ------------------------------------------------------------------ escaped, always
def test_control_bytes_from_rules_tasks_and_input_are_shown_escaped(tmp_path):
    d = rules_dir(tmp_path, GOOD_RULE.replace("find a/an <object>", f"find a/an <object>{ESC}"))
    assert "\\x1b]0;PWNED\\x07\\u202e\\x1b[2J" in shown(["rules", "show", str(d)])
    assert "\\x1b]0;PWNED" in shown(["rules", "tree", str(d)])
    assert "\\x1b]0;PWNED" in shown(["run", f"find a/an egg{ESC}", "--max-steps", "2"])
    out = shown(["play", "--scene", "test_kitchen"], input=f"open {ESC}\n")
    assert f"open {ESC}".encode("unicode_escape").decode() in out


# ------------------------------------------------------------------- what a path is
@pytest.mark.parametrize("what", ["a FIFO (named pipe)", "a device", "a folder"])
def test_a_recording_that_is_no_file_says_what_it_is(tmp_path, what):
    path = {"a device": Path("/dev/zero"), "a folder": tmp_path}.get(what, tmp_path / "fifo")
    if what.startswith("a FIFO"):
        os.mkfifo(path)
    last = refused(["run", "find a/an egg", "--model", str(replay_toml(tmp_path, path))])
    assert last == f"Error: {path}: a replay recording must be a plain file, not {what}"
    if what != "a folder":  # eval --replay takes a folder of recordings
        last = refused(["eval", "--model", "baseline-first", "--replay", str(path), "--out",
                        str(tmp_path / "ev"), "--tasks", "find", "--trials", "1"])
        assert last.endswith(f"{path}: a replay recording must be a plain file, not {what}")


def test_a_recording_that_cannot_be_written_names_its_file():
    last = refused(["run", "find a/an egg", "--model", "baseline-first", "--agent",
                    "action-only", "--record", "/dev/full", "--max-steps", "1"])
    assert last == "Error: cannot write the recording /dev/full: No space left on device"


# ------------------------------------------------------- the generator: seeds x spoilers
def _spoil_text(text: str, number: str) -> dict[str, str | bytes]:
    """Ways to spoil a text file, `number` a number in it to overflow."""
    return {"cut in half": text[: len(text) // 2], "cut a third in": text[: len(text) // 3],
            "empty": "", "binary": b"\xff\xfe\x00" + text.encode()[:40] + b"\x9c\x80",
            "a 4,000-digit number": text.replace(number, "9" * 4000, 1),
            "a line of a million characters": text + "x" * 1_000_000}


def _rule_cases() -> dict[str, str | bytes]:
    return {**_spoil_text(GOOD_RULE, "IF"),  # no number: "IF" becomes a bad keyword
            "escapes in the name": GOOD_RULE.replace("find_done", f"find{ESC}"),
            "escapes in a condition": GOOD_RULE.replace("visible(<o>)", f"visible(<o>{ESC})"),
            "escapes in the action": GOOD_RULE.replace("'done'", f"'done{ESC}'"),
            "a family of 9 slots": GOOD_RULE.replace(
                "find a/an <object>", " ".join(f"<s{i}>" for i in range(9))),
            "33 conditions": GOOD_RULE.replace("AND visible(<o>)\n", "AND visible(<o>)\n" * 32),
            "NOT nested twice": GOOD_RULE.replace("visible(<o>)", "NOT (NOT (visible(<o>)))"),
            "a python call": GOOD_RULE.replace("visible(<o>)", "visible(__import__('os'))")}


def _kitchen_cases() -> dict[str, str | bytes]:
    text = json.dumps(KITCHEN)
    deep = "[" * 100_000 + "]" * 100_000
    return {**_spoil_text(text, "3.0"),
            "1e400": text.replace("3.0", "1e400", 1),
            "a coordinate of 1e7 m": text.replace("3.0", "1e7", 1),
            "nested 100,000 deep": text.replace('"name": "test_kitchen"', f'"name": {deep}'),
            "an escaped id": text.replace("CounterTop_1e730913", f"CounterTop{ESC}", 1),
            "an escaped field": text.replace('"description"', f'"desc{ESC}"'),
            "a list": "[" + text + "]", "receptacles an object": text.replace(
                '"receptacles": [', '"receptacles": {"a": [').replace('"objects"', '"o": 1}, '
                                                                       '"objects"', 1)}


def _toml_cases(tmp: Path) -> dict[str, str | bytes]:
    text = (f'id = "m"\nbackend = "replay"\n[options]\npath = "{tmp / "none.jsonl"}"\n'
            'timeout = 5.0\nmax_retries = 1\n')
    return {**_spoil_text(text, "5.0"),
            "timeout = nan": text.replace("5.0", "nan"), "timeout = inf": text.replace(
                "5.0", "inf"), "max_retries = 2**40": text.replace("= 1\n", f"= {2**40}\n"),
            "an escaped key": text + f'"k{ESC}" = 1\n'.replace("\x1b", "\\u001b").replace(
                "\x07", "\\u0007").replace("\u202e", "\\u202E"),
            "an array 100,000 deep": text + "x = " + "[" * 100_000 + "]" * 100_000 + "\n",
            "options a string": text.replace("[options]\n", 'options = "x"\n[o]\n')}


def _record_cases(line: dict) -> dict[str, str | bytes]:
    text = json.dumps(line)
    c = line["completion"]
    return {**_spoil_text(text, str(c["prompt_tokens"])),
            "nested 100,000 deep": text.replace('"extra": {', '"extra": {"x": ' + "[" * 100_000
                                                + "]" * 100_000 + ", "),
            "a list": json.dumps([line]), "seconds NaN": text.replace(
                f'"seconds": {json.dumps(c["seconds"])}', '"seconds": NaN'),
            "a 400-digit count": text.replace(f'"prompt_tokens": {c["prompt_tokens"]}',
                                              '"prompt_tokens": ' + "9" * 400 + ".0"),
            "no completion": json.dumps({"key": line["key"]})}


def _generated(tmp: Path, line: dict) -> dict[str, list[str]]:
    """Every generated case: its name and the command that must refuse it."""
    cases: dict[str, list[str]] = {}
    for name, content in _rule_cases().items():
        d = tmp / f"rules-{len(cases)}"
        (d / "rules").mkdir(parents=True)
        write(d / "rules", "r.rule", content)
        cases[f"rule file: {name}"] = ["rules", "show", str(d)]
    for name, content in _kitchen_cases().items():
        k = write(tmp, f"kitchen-{len(cases)}.json", content)
        cases[f"kitchen: {name}"] = ["scenes", "--check", str(k)]
    for name, content in _toml_cases(tmp).items():
        cases[f"model config: {name}"] = ["models", "check", str(write(
            tmp, f"model-{len(cases)}.toml", content))]
    for name, content in _record_cases(line).items():
        rec = write(tmp, f"rec-{len(cases)}.jsonl", content)
        cfg = replay_toml(tmp, rec, f"replay-{len(cases)}.toml")
        cases[f"replay record: {name}"] = ["run", "find a/an egg", "--model", str(cfg),
                                           "--agent", "action-only"]
    fifo = tmp / "fifo.json"
    os.mkfifo(fifo)
    cases.update({
        "run: a task naming an unknown id": ["run", f"find a/an Egg_1234abcd{ESC}"],
        "run: --scene a FIFO": ["run", "find a/an egg", "--scene", str(fifo)],
        "run: --scene /dev/zero": ["run", "find a/an egg", "--scene", "/dev/zero"],
        "run: --scene a folder": ["run", "find a/an egg", "--scene", str(tmp) + "/"],
        "run: --rules escaped": ["run", "find a/an egg", "--rules", f"r{ESC}"],
        "run: --max-steps 1e400": ["run", "find a/an egg", "--max-steps", "1e400"],
        "run: --model /dev/zero": ["run", "find a/an egg", "--model", "/dev/zero"],
        "play: --scene escaped": ["play", "--scene", f"k{ESC}"],
        "models check: an escaped id": ["models", "check", f"m{ESC}"],
        "eval: --replay /dev/zero": ["eval", "--model", "baseline-first", "--replay",
                                     "/dev/zero", "--out", str(tmp / "ev")],
        "eval: --trials 100000000": ["eval", "--out", str(tmp / "ev"), "--trials",
                                     "100000000"],
        f"an escaped command {ESC!r}": [f"x{ESC}"],
    })
    return cases


def test_the_generated_hostile_inputs_are_each_refused_with_one_line(record_line, tmp_path):
    cases = _generated(tmp_path, record_line)
    assert len(cases) >= 60
    t0 = time.monotonic()
    for name, args in cases.items():
        try:
            refused(args)
        except AssertionError as e:
            raise AssertionError(f"{name}: {e}") from None
    assert time.monotonic() - t0 < 30
