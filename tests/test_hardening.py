"""Bad input from a careless or hostile user (issue 16): code in a rules folder runs only
when asked, and every malformed file or argument given to any command ends it with one
error line and a non-zero exit code, never a traceback."""

from __future__ import annotations

import itertools
import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from test_rule_lang import HOSTILE

from cogagent.cli import main

DATA = Path(__file__).parent / "data"
GOOD_RULE = ('RULE find_done\nFAMILY "find a/an <object>"\nIF is_a(<o>, <object:type>)\n'
             "AND visible(<o>)\nTHEN special action: 'done'\n")
PWN = "open({path!r}, 'w').write('pwned')\n"


def invoke(args: list[str]) -> tuple[int, str]:
    r = CliRunner().invoke(main, args)
    # An exception click did not turn into a message is what a user sees as a traceback.
    assert r.exception is None or isinstance(r.exception, SystemExit), (
        f"{args}: {type(r.exception).__name__}: {r.exception}")
    return r.exit_code, r.output


def assert_one_line_error(args: list[str]) -> str:
    code, out = invoke(args)
    last = out.strip().splitlines()[-1] if out.strip() else ""
    assert code != 0, f"{args} exited 0:\n{out}"
    assert "Traceback" not in out
    assert last.startswith("Error: ") or ": FAILED: " in last, f"{args}:\n{out}"
    return last


# ----------------------------------------------------------- Python rules: opt-in
def python_folder(tmp: Path, side_effect: Path) -> Path:
    """A rules folder with one rule file and a Python file that writes `side_effect`."""
    d = tmp / "downloaded"
    (d / "rules").mkdir(parents=True)
    (d / "rules" / "find_done.rule").write_text(GOOD_RULE)
    (d / "python").mkdir()
    (d / "python" / "e.py").write_text(
        PWN.format(path=str(side_effect))
        + "from cogagent.productions.base import Production, QUIT\n"
          "class GiveUp(Production):\n"
          "    name = 'py_give_up'\n    family = 'find a/an <object>'\n"
          "    def precondition(self, s):\n        return True, ''\n"
          "    def apply(self):\n        return QUIT\n")
    return d


def test_showing_rules_never_runs_their_python(tmp_path):
    pwned = tmp_path / "PWNED"
    d = python_folder(tmp_path, pwned)
    code, out = invoke(["rules", "show", str(d)])
    assert code == 0 and "find_done" in out and "py_give_up" not in out
    assert "e.py not loaded" in out and "--allow-python" in out
    code, out = invoke(["rules", "tree", str(d)])
    assert code == 0 and "find_done" in out
    code, out = invoke(["report", str(d)])
    assert code == 0 and (d / "report.html").is_file()
    assert not pwned.exists()


def test_running_rules_with_python_is_refused_unless_asked(tmp_path):
    pwned = tmp_path / "PWNED"
    d = python_folder(tmp_path, pwned)
    last = assert_one_line_error(["run", "find a/an egg", "--rules", str(d)])
    assert "e.py" in last and "--allow-python" in last
    last = assert_one_line_error(["eval", "--rules", str(d), "--out", str(tmp_path / "ev"),
                                  "--tasks", "find", "--trials", "1"])
    assert "--allow-python" in last
    assert not pwned.exists() and not (tmp_path / "ev" / "episodes").exists()
    code, out = invoke(["run", "find a/an egg", "--rules", str(d), "--allow-python",
                        "--json"])
    assert code == 3, out  # it quits where the egg is: the episode did not succeed
    assert pwned.exists() and json.loads(out)["ended_by"] == "quit"  # the Python rule ran


def allow_python(tmp: Path, monkeypatch, *lines: str) -> Path:
    """The user's allow-python file (under a config folder of this test's own)."""
    f = tmp / "config" / "cogagent" / "allow-python"
    f.parent.mkdir(parents=True)
    f.write_text("".join(line + "\n" for line in lines))
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp / "config"))
    return f


def test_a_folder_the_user_lists_runs_its_python_without_the_flag(tmp_path, monkeypatch):
    pwned = tmp_path / "PWNED"
    d = python_folder(tmp_path, pwned)
    link = tmp_path / "link"
    link.symlink_to(d)
    allow_python(tmp_path, monkeypatch, "# folders whose Python rules I trust", str(link))
    code, out = invoke(["rules", "show", str(d)])  # showing never runs it, trusted or not
    assert code == 0 and "py_give_up" not in out and not pwned.exists()
    code, out = invoke(["run", "find a/an egg", "--rules", str(d), "--json"])
    assert code == 3 and json.loads(out)["ended_by"] == "quit" and pwned.exists()
    pwned.unlink()
    code, out = invoke(["eval", "--rules", str(d), "--out", str(tmp_path / "ev"),
                        "--tasks", "find", "--trials", "1", "--json"])
    assert code == 0 and pwned.exists(), out
    from cogagent.evaluation.api import EvalRequest, plan

    # The workers are told to run it (a worker on another machine has no allow-python file)
    settings = plan(EvalRequest(out=str(tmp_path / "ev2"), rules=str(d), tasks=["find"]),
                    log=lambda m: None)[1]
    assert settings.python == "run"


def test_a_folder_cannot_opt_itself_in(tmp_path, monkeypatch):
    """The allow-python file is read from the user's config folder only: the same file
    inside the rules folder, or a listed folder around or beside it, opts nothing in."""
    pwned = tmp_path / "PWNED"
    d = python_folder(tmp_path, pwned)
    for inside in ("allow-python", "cogagent/allow-python", ".config/cogagent/allow-python"):
        (d / inside).parent.mkdir(parents=True, exist_ok=True)
        (d / inside).write_text(f"{d}\n")
    sibling = tmp_path / "downloaded2"
    sibling.mkdir()
    f = allow_python(tmp_path, monkeypatch, str(tmp_path), str(sibling), str(d / "python"))
    last = assert_one_line_error(["run", "find a/an egg", "--rules", str(d)])
    assert "--allow-python" in last and f"adding the line '{d}' to {f}" in last
    assert not pwned.exists()
    f.write_text("downloaded\n")  # relative: which folder it means depends on the cwd
    last = assert_one_line_error(["run", "find a/an egg", "--rules", str(d)])
    assert last == f"Error: {f}: line 1: 'downloaded' must be an absolute path of a rules folder"


# --------------------------------------------------------------------- the corpus
def rules_folder(tmp: Path, files: dict[str, str | bytes]) -> Path:
    d = tmp / "r"
    (d / "rules").mkdir(parents=True)
    for name, content in {"rules/find_done.rule": GOOD_RULE, **files}.items():
        p = d / name
        p.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content)
    return d


def _dir_named_rule(tmp: Path) -> Path:
    d = rules_folder(tmp, {})
    (d / "rules" / "x.rule").mkdir()
    return d


def _symlink_loop(tmp: Path) -> Path:
    d = rules_folder(tmp, {})
    (d / "rules" / "loop.rule").symlink_to("loop.rule")
    return d


def _rules_is_a_file(tmp: Path) -> Path:
    d = tmp / "r"
    d.mkdir()
    (d / "rules").write_text(GOOD_RULE)
    return d


def _empty(tmp: Path) -> Path:
    d = tmp / "r"
    (d / "rules").mkdir(parents=True)
    return d


BAD_FILES: dict[str, dict[str, str | bytes]] = {
    "truncated utilities.json": {"utilities.json": '{"find_do'},
    "truncated world_knowledge.json": {"world_knowledge.json": '{"egg is'},
    "truncated end_conditions.json": {"end_conditions.json": '{"find'},
    "utilities.json a list": {"utilities.json": "[1, 2]"},
    "utilities.json numeric entry": {"utilities.json": '{"find_done": 3}'},
    "utilities.json count a string": {"utilities.json": '{"find_done": {"count": "three"}}'},
    "world knowledge not bools": {"world_knowledge.json": '{"egg is food": "yes"}'},
    "end conditions a list": {"end_conditions.json": "[]"},
    "garbage bytes in a .rule": {"rules/junk.rule": b"\xff\xfe\x00RULE \x9c\x80"},
    "duplicate rule names": {"rules/again.rule": GOOD_RULE},
    "family with a repeated slot": {"rules/put.rule": (
        'RULE put_twice\nFAMILY "put <o> on <o>"\nTHEN special action: \'done\'\n')},
    **{f"hostile rule {i}": {"rules/evil.rule": (
        f'RULE evil\nFAMILY "find a/an <object>"\n{h}\nTHEN special action: \'done\'\n')}
       for i, h in enumerate(HOSTILE)},
}
"""Rules folders made bad by the files they hold beside a good rule."""

BAD_RULES_FOLDERS: dict[str, Callable[[Path], Path]] = {
    **{case: partial(rules_folder, files=files) for case, files in BAD_FILES.items()},
    "a directory named x.rule": _dir_named_rule,
    "a symlink loop": _symlink_loop,
    "rules/ is a file": _rules_is_a_file,
    "an empty rules folder": _empty,
}


def rules_commands(d: Path, tmp: Path) -> list[list[str]]:
    return [["rules", "show", str(d)], ["rules", "tree", str(d), "--format", "dot"],
            ["run", "find a/an egg", "--rules", str(d)],
            ["eval", "--rules", str(d), "--out", str(tmp / "ev"), "--tasks", "find",
             "--trials", "1"]]


@pytest.mark.parametrize("case", BAD_RULES_FOLDERS)
def test_a_bad_rules_folder_is_one_error_line_for_every_command(case, tmp_path):
    d = BAD_RULES_FOLDERS[case](tmp_path)
    for args in rules_commands(d, tmp_path):
        assert_one_line_error(args)
    assert not (tmp_path / "ev" / "episodes").exists()  # eval stopped before any episode


def _deep(tmp: Path) -> Path:
    p = tmp / "deep.json"
    p.write_text("[" * 100_000 + "]" * 100_000)
    return p


def _long_int(tmp: Path) -> Path:
    p = tmp / "long.json"
    p.write_text('{"name": "k", "robot_start": [' + "9" * 5000 + ', 0, 0], '
                 '"receptacles": []}')
    return p


def _binary_scene(tmp: Path) -> Path:
    p = tmp / "bin.json"
    p.write_bytes(b"\x00\xff\xfe garbage")
    return p


def _scene_folder(tmp: Path) -> Path:
    p = tmp / "dir.json"
    p.mkdir()
    return p


BAD_SCENES: dict[str, Callable[[Path], Path]] = {
    "100k nested [": _deep, "a 5000-digit integer": _long_int, "binary": _binary_scene,
    "a folder": _scene_folder,
}


def scene_commands(p: Path, tmp: Path) -> list[list[str]]:
    return [["scenes", "--check", str(p)], ["play", "--scene", str(p)],
            ["run", "find a/an egg", "--scene", str(p)],
            ["eval", "--scene", str(p), "--out", str(tmp / "ev"), "--trials", "1"],
            ["bootstrap", "--scene", str(p), "--out", str(tmp / "bs"),
             "--model", str(replay_config(tmp)),
             "--curriculum", str(DATA / "bootstrap" / "curriculum.txt")]]


@pytest.mark.parametrize("case", BAD_SCENES)
def test_a_bad_kitchen_file_is_one_error_line_for_every_command(case, tmp_path):
    p = BAD_SCENES[case](tmp_path)
    for args in scene_commands(p, tmp_path):
        last = assert_one_line_error(args)
        assert str(p) in last


@pytest.fixture(scope="module")
def tw_game(tmp_path_factory) -> Path:
    """A real TextWorld game (its .z8 and the .json beside it), for spoiling copies of."""
    pytest.importorskip("textworld")
    from cogagent.sim.tw_games import make_game

    return make_game("--recipe 2 --take 2 --open --cut --go 1", 1,
                     tmp_path_factory.mktemp("tw"))


def _game(z8: Callable[[bytes], bytes] | None = None, meta: bytes | None = b"",
          folder: bool = False) -> Callable[[Path, Path], Path]:
    """A copy of the game in its own folder, its story file spoilt by `z8`, its metadata
    replaced by `meta` (None: no metadata file); `folder`: the game is a folder."""
    def make(tmp: Path, game: Path) -> Path:
        p = tmp / "games" / "g.z8"
        p.parent.mkdir()
        if folder:
            p.mkdir()
        else:
            p.write_bytes(z8(game.read_bytes()) if z8 else game.read_bytes())
        if meta is not None:
            p.with_suffix(".json").write_bytes(
                meta or game.with_suffix(".json").read_bytes())
        return p
    return make


def _flip(data: bytes) -> bytes:
    return data[:5000] + bytes(b ^ 0xFF for b in data[5000:5010]) + data[5010:]


BAD_GAMES: dict[str, Callable[[Path, Path], Path]] = {
    "a truncated story file": _game(lambda b: b[:20_000]),
    "a story file cut in its header": _game(lambda b: b[:40]),
    "garbage for a story file": _game(lambda b: b"garbage\n" * 100),
    "an empty story file": _game(lambda b: b""),
    "a story file corrupt inside": _game(_flip),
    "no metadata beside it": _game(meta=None),
    "truncated metadata": _game(meta=b'{"version": 1, "KB": {"logi'),
    "metadata a JSON list": _game(meta=b"[]"),
    "metadata of no game": _game(meta=b'{"version": 1}'),
    "a folder named g.z8": _game(folder=True),
}


@pytest.mark.parametrize("case", BAD_GAMES)
def test_a_bad_textworld_game_is_one_error_line_naming_it(case, tw_game, tmp_path):
    p = BAD_GAMES[case](tmp_path, tw_game)
    for args in (["run", "find a/an apple", "--env", "textworld", "--game", str(p)],
                 ["eval", "--env", "textworld", "--games", str(p.parent), "--out",
                  str(tmp_path / "ev")]):
        last = assert_one_line_error(args)
        assert str(p) in last or str(p.with_suffix(".json")) in last, last
    assert not (tmp_path / "ev" / "episodes").exists()


def test_a_truncated_game_never_reaches_the_interpreter(tw_game, tmp_path):
    """Frotz (under TextWorld) ends the whole process on a story file it cannot read,
    printing "Fatal error: Story file read error" and naming no file: as a user's shell
    runs it, the command says which file instead."""
    p = BAD_GAMES["a truncated story file"](tmp_path, tw_game)
    r = cogagent("run", "find a/an apple", "--env", "textworld", "--game", str(p))
    assert r.returncode == 1 and "Fatal error" not in r.stderr
    assert r.stderr.strip().splitlines() == [
        f"Error: {p}: truncated: its header says "
        f"{int.from_bytes(tw_game.read_bytes()[0x1A:0x1C], 'big') * 8} bytes, the file has "
        "20000"]


def replay_config(tmp: Path, **options: object) -> Path:
    """A replay model config (no model runs) with the recording the bootstrap tests use."""
    opts = {"path": str(DATA / "bootstrap" / "smollm2.jsonl"), "model": "smollm2-135m",
            **options}
    p = tmp / "replay.toml"
    p.write_text('id = "replay-smollm2"\nbackend = "replay"\n[options]\n'
                 + "".join(f"{k} = {json.dumps(v)}\n" for k, v in opts.items()))
    return p


def _toml(text: str | bytes) -> Callable[[Path], Path]:
    def make(tmp: Path) -> Path:
        p = tmp / "model.toml"
        p.write_bytes(text if isinstance(text, bytes) else text.encode())
        return p
    return make


LLAMA = 'id = "m"\nbackend = "llama_cpp"\n'
OPENAI = 'id = "m"\nbackend = "openai"\n[options]\nmodel = "x"\n'


def _recording(content: bytes) -> Callable[[Path], Path]:
    def make(tmp: Path) -> Path:
        rec = tmp / "rec.jsonl"
        rec.write_bytes(content)
        return replay_config(tmp, path=str(rec))
    return make


BAD_MODEL_CONFIGS: dict[str, Callable[[Path], Path]] = {
    "path = 42": _toml(LLAMA + "[weights]\npath = 42\n"),
    'count = "three"': _toml(LLAMA + '[weights]\nfilename = "m.gguf"\n[weights.chunks]\n'
                             'package = "p{n}"\nfile = "f"\ncount = "three"\n'),
    'a chunk package "p{oops}"': _toml(
        LLAMA + '[weights]\nfilename = "m.gguf"\n[weights.chunks]\npackage = "p{oops}"\n'
        'file = "f"\ncount = 2\n'),
    'timeout = "soon"': _toml(OPENAI + 'timeout = "soon"\n'),
    'max_retries = "many"': _toml(OPENAI + 'max_retries = "many"\n'),
    "max_retries = -1 (options)": _toml(OPENAI + "max_retries = -1\n"),
    "max_retries = -1 (generation)": _toml(OPENAI + "[generation]\nmax_retries = -1\n"),
    "base_url = 8000": _toml(OPENAI + "base_url = 8000\n"),
    "invalid UTF-8": _toml(b'id = "m\xff\xfe"\nbackend = "replay"\n'),
    "not TOML": _toml("id = = 3\n"),
    "a 5000-digit context length": _toml(OPENAI.replace("[options]",
                                                        "context_length = " + "9" * 5000
                                                        + "\n[options]")),
    "a binary replay recording": _recording(b"\x00\xff\xfe\x80 garbage"),
    "a JSON-list replay recording": _recording(b"[1, 2, 3]\n"),
}


def model_commands(cfg: Path, tmp: Path) -> list[list[str]]:
    return [["models", "check", str(cfg)],
            ["run", "find a/an egg", "--model", str(cfg)],
            ["eval", "--model", str(cfg), "--out", str(tmp / "ev"), "--trials", "1"],
            ["bootstrap", "--model", str(cfg), "--out", str(tmp / "bs"),
             "--curriculum", str(DATA / "bootstrap" / "curriculum.txt")]]


@pytest.mark.parametrize("case", BAD_MODEL_CONFIGS)
def test_a_bad_model_config_is_one_error_line_for_every_command(case, tmp_path):
    cfg = BAD_MODEL_CONFIGS[case](tmp_path)
    for args in model_commands(cfg, tmp_path):
        assert_one_line_error(args)
    assert not (tmp_path / "bs" / "state.json").exists()


def _curriculum(tmp: Path, text: str) -> str:
    p = tmp / "curriculum.txt"
    p.write_text(text)
    return str(p)


def _bootstrap(tmp: Path, *extra: str, out: Path | None = None) -> list[str]:
    return ["bootstrap", "--model", str(replay_config(tmp)), "--out", str(out or tmp / "bs"),
            "--curriculum", str(DATA / "bootstrap" / "curriculum.txt"), *extra]


def _bootstrap_out(files: dict[str, str | bytes]) -> Callable[[Path], list[str]]:
    def make(tmp: Path) -> list[str]:
        return _bootstrap(tmp, out=rules_folder(tmp, files))
    return make


def _out_is_a_file(tmp: Path) -> list[str]:
    (tmp / "afile").write_text("x")
    return _bootstrap(tmp, out=tmp / "afile")


def _results(text: str) -> Callable[[Path], list[str]]:
    def make(tmp: Path) -> list[str]:
        d = tmp / "ev"
        d.mkdir()
        (d / "results.json").write_text(text)
        return ["report", str(d)]
    return make


def _ledger(tmp: Path) -> list[str]:
    d = tmp / "bs"
    d.mkdir()
    (d / "ledger.jsonl").write_text('1\n"text"\n[2]\n')
    return ["report", str(d)]


def _record_unwritable(tmp: Path) -> list[str]:
    (tmp / "afile").write_text("x")
    return ["run", "find a/an egg", "--model", str(replay_config(tmp)),
            "--record", str(tmp / "afile" / "rec.jsonl")]


BAD_ARGUMENTS: dict[str, Callable[[Path], list[str]]] = {
    "bootstrap --out a file": _out_is_a_file,
    "bootstrap --out with a corrupt state.json": _bootstrap_out({"state.json": '{"vers'}),
    "bootstrap --out with a state.json list": _bootstrap_out({"state.json": "[]"}),
    "bootstrap --out with a corrupt .rule": _bootstrap_out({"rules/x.rule": "RULE ?!\n"}),
    "bootstrap --out with a corrupt world_knowledge.json": _bootstrap_out(
        {"world_knowledge.json": "{"}),
    "bootstrap --section-scale nan": lambda t: _bootstrap(t, "--section-scale", "nan"),
    "bootstrap --section-scale -1": lambda t: _bootstrap(t, "--section-scale", "-1"),
    "bootstrap --max-attempts 0": lambda t: _bootstrap(t, "--max-attempts", "0"),
    "bootstrap --max-attempts -1": lambda t: _bootstrap(t, "--max-attempts", "-1"),
    "bootstrap --max-steps 0": lambda t: _bootstrap(t, "--max-steps", "0"),
    "bootstrap --max-revisions -1": lambda t: _bootstrap(t, "--max-revisions", "-1"),
    "a curriculum slot of unknown kind": lambda t: [
        *_bootstrap(t)[:-2], "--curriculum", _curriculum(t, "paint a/an <colour>\n")],
    "a curriculum family with a repeated slot": lambda t: [
        *_bootstrap(t)[:-2], "--curriculum", _curriculum(t, "put <object> on <object>\n")],
    "a binary curriculum": lambda t: [
        *_bootstrap(t)[:-2], "--curriculum", str(_toml(b"\xff\xfe")(t))],
    "run --max-steps -1": lambda t: ["run", "find a/an egg", "--max-steps", "-1"],
    "run --max-steps 0": lambda t: ["run", "find a/an egg", "--max-steps", "0"],
    "run --record to an unwritable path": _record_unwritable,
    "report on a truncated results.json": _results('{"results": [{"task"'),
    "report on a results.json list": _results("[]"),
    "report on a results.json of the wrong layout": _results('{"results": 3}'),
    "report on a ledger with non-object lines": _ledger,
}


@pytest.mark.parametrize("case", BAD_ARGUMENTS)
def test_a_bad_argument_is_one_error_line(case, tmp_path):
    assert_one_line_error(BAD_ARGUMENTS[case](tmp_path))


def test_a_bad_budget_leaves_the_folder_untouched_for_a_later_run(tmp_path):
    assert_one_line_error(_bootstrap(tmp_path, "--max-attempts", "0"))
    assert not (tmp_path / "bs").exists()


def test_run_in_ai2thor_without_a_build_is_one_error_line(monkeypatch):
    from cogagent.sim import thor

    def no_build(**_kw):
        raise thor._unavailable(Exception("Invalid commit_id"))

    monkeypatch.setattr(thor, "_default_factory", no_build)
    last = assert_one_line_error(["run", "find a/an egg", "--env", "ai2thor",
                                  "--scene", "FloorPlan1"])
    assert "AI2THOR's simulator cannot start here" in last


def test_control_characters_in_rules_are_escaped_on_the_terminal(tmp_path):
    d = rules_folder(tmp_path, {"rules/find_done.rule": GOOD_RULE.replace(
        "IF", 'DESCRIPTION "title \x1b]0;PWNED\x07 set"\nIF')})
    code, out = invoke(["rules", "show", str(d)])
    assert code == 0 and "\x1b" not in out and "\x07" not in out
    assert "\\x1b]0;PWNED\\x07" in out


# ---------------------------------------------------- as a user's shell runs them
def cogagent(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    exe = shutil.which("cogagent")
    cmd = [exe] if exe else [sys.executable, "-m", "cogagent.cli"]
    return subprocess.run([*cmd, *args], capture_output=True, text=True, timeout=timeout)


def test_a_fifo_as_the_kitchen_file_is_an_error_not_a_hang(tmp_path):
    fifo = tmp_path / "kitchen.json"
    os.mkfifo(fifo)
    for args in (["scenes", "--check", str(fifo)], ["run", "find a/an egg", "--scene",
                                                    str(fifo)]):
        r = cogagent(*args, timeout=30)
        assert r.returncode == 1 and "Traceback" not in r.stderr
        assert r.stderr.strip() == (f"Error: {fifo}: a kitchen file must be a plain file, "
                                  "not a FIFO (named pipe)")


def test_the_installed_command_prints_no_traceback(tmp_path):
    d = BAD_RULES_FOLDERS["truncated utilities.json"](tmp_path)
    r = cogagent("rules", "show", str(d))
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and str(d) in r.stderr


def test_an_eval_folder_refuses_another_or_an_edited_kitchen(tmp_path):
    from cogagent.sim.scene_file import shipped_scenes

    kitchen = tmp_path / "k.json"
    kitchen.write_text(shipped_scenes()["test_kitchen"].read_text())
    args = ["eval", "--scene", str(kitchen), "--out", str(tmp_path / "ev"), "--tasks", "find",
            "--trials", "1"]
    code, out = invoke(args)
    assert code == 0, out
    data = json.loads(kitchen.read_text())
    kitchen.write_text(json.dumps({**data, "description": "the same kitchen, edited"}))
    last = assert_one_line_error(args)
    assert "other settings (world_hash)" in last
    last = assert_one_line_error([*args[:2], "train_kitchen", *args[3:]])
    assert "other settings (world_hash)" in last


# ------------------------------------------------- a killed run never counts twice
CURRICULUM = DATA / "bootstrap" / "curriculum.txt"
TEACHER_ARGS = ["--teacher", "handwritten", "--rule-writer", "induce", "--max-attempts", "2",
                "--max-steps", "30", "--curriculum", str(CURRICULUM)]
"""A bootstrap that needs no model: the hand-written rules decide, the inducer writes."""


def teacher_run(out: Path, stop_after_step: int | None = None) -> None:
    from cogagent.learn.bootstrap import Bootstrap, Settings
    from cogagent.learn.curriculum import load_curriculum, load_descriptions

    class Killed(Exception):
        pass

    s = Settings(scene="train_kitchen", curriculum=load_curriculum(CURRICULUM), seed=0,
                 max_attempts=2, max_steps=30, descriptions=load_descriptions(CURRICULUM),
                 teacher="handwritten", rule_writer="induce")
    b = Bootstrap(out, None, s)
    steps = [0]
    on_step = b._on_step

    def counting(*args) -> None:
        on_step(*args)
        steps[0] += 1
        if steps[0] == stop_after_step:
            raise Killed  # after the step's learning is on disk, before the checkpoint

    b._on_step = counting  # type: ignore[method-assign]
    try:
        b.run()
    except Killed:
        pass


def learned(out: Path) -> dict:
    """What a bootstrap folder knows, which a rerun after a kill must not count twice."""
    state = json.loads((out / "state.json").read_text())
    return {"episodes": [{k: v for k, v in e.items() if k != "seconds"}
                         for e in state["episodes"]],
            "families": state["families"],
            "rules": sorted(p.read_text() for p in (out / "rules").glob("*.rule")),
            **{f: json.loads((out / f).read_text()) if (out / f).exists() else {} for f in
               ("utilities.json", "world_knowledge.json", "end_conditions.json")}}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("uninterrupted")
    teacher_run(out)
    return learned(out)


@pytest.mark.parametrize("step", [1, 2, 3, 5, 9, 14, 20])
def test_a_run_killed_inside_an_episode_ends_as_an_uninterrupted_one(uninterrupted, tmp_path,
                                                                      step):
    teacher_run(tmp_path / "b", stop_after_step=step)
    assert learned(tmp_path / "b") != uninterrupted  # it was stopped before the end
    teacher_run(tmp_path / "b")
    assert learned(tmp_path / "b") == uninterrupted


def test_kill_9_at_any_moment_then_a_rerun_ends_as_an_uninterrupted_one(uninterrupted,
                                                                        tmp_path):
    exe = shutil.which("cogagent")
    cmd = [exe] if exe else [sys.executable, "-m", "cogagent.cli"]
    for i, delay in enumerate((0.6, 0.8, 1.0)):
        out = tmp_path / f"k{i}"
        args = [*cmd, "bootstrap", "--out", str(out), *TEACHER_ARGS]
        proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            proc.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        r = subprocess.run(args, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        assert learned(out) == uninterrupted
        assert not list(out.rglob("*.tmp"))


def test_temporary_files_left_by_a_kill_are_removed(tmp_path):
    out = tmp_path / "t"
    teacher_run(out)
    (out / "rules" / ".x.rule.abc123.tmp").write_text("half a rule")
    (out / ".state.json.def456.tmp").write_text("{")
    state = json.loads((out / "state.json").read_text())
    teacher_run(out)  # finished: it only cleans up
    assert not list(out.rglob("*.tmp"))
    assert json.loads((out / "state.json").read_text()) == state


def test_eval_workers_die_with_their_parent():
    """kill -9 of `eval --workers N` left its workers running their episodes (each with a
    model loaded); they now exit within a second or so."""
    script = ("import os, sys, time\n"
              "from cogagent.evaluation.execute import worker_pool\n"
              "pool = worker_pool(1)\n"
              "print(pool.submit(os.getpid).result(), flush=True)\n"
              "pool.submit(time.sleep, 60)\n"
              "time.sleep(60)\n")
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                              text=True)
    try:
        worker = int(parent.stdout.readline())
    finally:
        parent.kill()
        parent.wait()

    def alive(pid: int) -> bool:
        try:
            status = Path(f"/proc/{pid}/status").read_text()
        except FileNotFoundError:
            return False
        return "\nState:\tZ" not in status  # a zombie has exited

    deadline = time.monotonic() + 10
    while alive(worker) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not alive(worker)


@pytest.mark.parametrize("learned", [
    {"rules": {"../../escape.rule": "x"}, "files": {}, "appended": {}},
    {"rules": {}, "files": {"../escape.json": "x"}, "appended": {}},
    {"rules": {}, "files": {}, "appended": {"state.json": 0}},
    {"rules": []},
])
def test_a_checkpoint_that_would_write_outside_its_files_is_refused(tmp_path, learned):
    out = tmp_path / "t"
    teacher_run(out)
    state = json.loads((out / "state.json").read_text())
    (out / "state.json").write_text(json.dumps({**state, "learned": learned}))
    last = assert_one_line_error(["bootstrap", "--out", str(out), *TEACHER_ARGS])
    assert "not a checkpoint cogagent wrote" in last
    assert not (tmp_path / "escape.rule").exists() and not (tmp_path / "escape.json").exists()


def test_a_model_that_always_breaks_the_format_stops_the_bootstrap(tmp_path):
    """It used to end with exit 0 and every family marked finished."""
    from cogagent.backends import Completion, GenerationParams
    from cogagent.backends.base import complete_validated
    from cogagent.backends.config import parse_config

    from cogagent.learn.bootstrap import Bootstrap, BootstrapError, Settings
    from cogagent.learn.curriculum import load_curriculum

    class Garbage:
        config = parse_config({"id": "garbage", "backend": "replay"}, "test")

        def complete(self, messages, constraint=None, params=None):
            return complete_validated(
                lambda m, c, p: Completion("no sections here", 5, 3, None, 0.0, "stop",
                                           "garbage"),
                messages, constraint, params or GenerationParams())

    s = Settings(scene="train_kitchen", model="garbage", seed=0, max_attempts=2, max_steps=5,
                 curriculum=load_curriculum(CURRICULUM))
    with pytest.raises(BootstrapError, match="replies broke the format"):
        Bootstrap(tmp_path / "g", Garbage(), s).run()
    state = json.loads((tmp_path / "g" / "state.json").read_text())
    assert state["families"] == {}
    assert [e["ended_by"] for e in state["episodes"]] == ["no_reply", "no_reply"]


def test_control_characters_in_a_kitchen_file_are_escaped_on_the_terminal(tmp_path):
    from cogagent.sim.scene_file import shipped_scenes

    kitchen = tmp_path / "k.json"
    data = json.loads(shipped_scenes()["test_kitchen"].read_text())
    kitchen.write_text(json.dumps({**data, "name": "k\x1b[2J",
                                   "description": "\x1b]0;PWNED\x07 a kitchen"}))
    code, out = invoke(["scenes", "--check", str(kitchen)])
    assert code == 0 and "\x1b" not in out and "\x07" not in out
    assert "k\\x1b[2J: \\x1b]0;PWNED\\x07 a kitchen" in out


# ------------------------------------------------------ matching scales with the kitchen
def count_predicate_tests(monkeypatch) -> list[int]:
    """A counter ([0]) of the matcher's predicate tests (RuleProduction._test calls)."""
    from cogagent.productions import rule_lang

    calls = [0]
    test = rule_lang.RuleProduction._test

    def counting(self, *args):
        calls[0] += 1
        return test(self, *args)

    monkeypatch.setattr(rule_lang.RuleProduction, "_test", counting)
    return calls


def apple_kitchen(tmp_path: Path, n: int) -> str:
    """The testing kitchen with `n` more apples spread over its countertops, as a file."""
    from cogagent.sim.scene_file import shipped_scenes

    data = json.loads(shipped_scenes()["test_kitchen"].read_text())
    counters = [r["id"] for r in data["receptacles"] if r["type"] == "CounterTop"]
    data["objects"] += [{"id": f"Apple_{0x10000000 + i:08x}", "type": "Apple",
                         "in": counters[i % len(counters)]} for i in range(n)]
    path = tmp_path / f"k{n}.json"
    path.write_text(json.dumps(data))
    return str(path)


def handwritten_episode(kitchen: str, task: str, max_steps: int):
    """One episode of `task` by the hand-written rules (nothing saved)."""
    from cogagent.engine.episode import run_episode
    from cogagent.productions.memory import ProceduralMemory, ruleset_path
    from cogagent.sim.kitchen import KitchenSim

    memory = ProceduralMemory.load(ruleset_path("handwritten"))
    memory.path = None
    return run_episode(KitchenSim(), kitchen, task, memory, max_steps=max_steps,
                       learn_utilities=False)


def apple_episodes(tmp_path: Path, monkeypatch, task: str, max_steps: int,
                   sizes: tuple[int, ...]) -> dict[int, tuple[Any, int]]:
    """Per number of added apples, the hand-written rules' episode of `task` in the
    testing kitchen with that many more apples, and the predicate tests it made."""
    tests = count_predicate_tests(monkeypatch)
    out = {}
    for n in sizes:
        kitchen = apple_kitchen(tmp_path, n)
        tests[0] = 0
        out[n] = (handwritten_episode(kitchen, task, max_steps), tests[0])
    return out


def test_matching_work_grows_linearly_with_the_objects_known(tmp_path, monkeypatch):
    """`located_in(<o>, <l>)` tried every object against every thing: a kitchen of
    10,000 apples took 176 s for one episode. Now the predicate tests of the hand-written
    `find a/an apple` grow with the apples in view, not with their square."""
    ran = apple_episodes(tmp_path, monkeypatch, "find a/an apple", 50, (500, 1000))
    assert all(r.ended_by == "done" for r, _ in ran.values())
    tests = {n: t for n, (_, t) in ran.items()}
    assert tests[1000] < 2.2 * tests[500] and tests[1000] < 5 * 1000  # was 3.8x, 265,633



def test_matching_work_does_not_grow_with_the_objects_known(tmp_path, monkeypatch):
    """With 1,000 apples in view, `find_move_to_known` (is_a, located_in, receptacle,
    NOT in_gripper_or_view) tried each apple: 230 ms a step with 5,005 known. Now a
    binder takes the later conditions on its thing, or on where it is, as filters read
    from one truth set per step, so the predicate tests on bindings, and the truth sets
    built, are the same whatever the number of apples on the countertops (find, slice,
    pick and place; clearing the countertops: the next test)."""
    from cogagent.productions import rule_lang

    tests, truths = count_predicate_tests(monkeypatch), set()
    truth = rule_lang._truth

    serial = itertools.count()

    def counting_truth(s, p, k, values):
        # a serial stamped on the situation, not id(s): a freed situation's id is reused,
        # which made the count depend on memory allocation (a flaky failure)
        truths.add((s.__dict__.setdefault("_test_serial", next(serial)), p.name, k, values))
        return truth(s, p, k, values)

    monkeypatch.setattr(rule_lang, "_truth", counting_truth)
    tasks = ("find a/an apple", "slice a/an apple", "pick and place a/an apple in/on a/an Fridge")
    work = {}
    for n in (300, 1200):
        kitchen = apple_kitchen(tmp_path, n)
        for task in tasks:
            tests[0] = 0
            truths.clear()
            r = handwritten_episode(kitchen, task, 50)
            assert r.ended_by == "done"
            work[task, n] = (r.steps, tests[0], len(truths))
    for task in tasks:
        assert work[task, 1200] == work[task, 300]
        assert work[task, 300][1] < 1000  # 74, 286, 795; find with 1,000 apples was 1,510


def test_clearing_does_not_try_each_apple_for_a_twin(tmp_path, monkeypatch):
    """`clear_put_away` tried every object on a countertop, nearest first, and rejected
    each apple by `NOT (is_a(<o2>, <t>) AND NOT same(<o2>, <o>))` (with 10,000 apples up
    to 180 ms in one decision; 5,146 and 17,296 predicate tests in these 60 steps with 300
    and 1,200 apples). The group is now a filter read from a count of the known things per
    type, so the predicate tests are the same for 300 and 1,200 apples."""
    ran = apple_episodes(tmp_path, monkeypatch, "clear the countertops", 60, (300, 1200))
    work = {n: (r.steps, [(s.production, s.action) for s in r.trace], t)
            for n, (r, t) in ran.items()}
    assert work[1200] == work[300]
    assert work[300][2] < 3000  # 1,170


def test_a_weights_file_that_is_no_model_is_one_error_line(tmp_path, monkeypatch):
    """llama.cpp raises ValueError("Failed to load model from file: ...") on a garbage
    .gguf; that load is stood in for here (the suite loads no GGUF outside `model` tests)."""
    from cogagent.backends import llama_cpp

    garbage = tmp_path / "m.gguf"
    garbage.write_bytes(b"not a model at all")

    def refuse(config):
        raise ValueError(f"Failed to load model from file: {garbage}")

    monkeypatch.setattr(llama_cpp, "LlamaCppBackend", refuse)
    cfg = _toml(LLAMA + f'[weights]\npath = "{garbage}"\n')(tmp_path)
    for args in model_commands(cfg, tmp_path):
        last = assert_one_line_error(args)
        assert "cannot be loaded: ValueError: Failed to load model from file" in last


def test_an_unreadable_file_is_one_error_line(tmp_path, monkeypatch):
    """chmod 000 does not stop root, who runs this suite: the refusal is stood in for."""
    d = rules_folder(tmp_path, {})
    cfg = replay_config(tmp_path)
    locked = {d / "rules" / "find_done.rule", cfg}
    read_text = Path.read_text

    def refuse(self, *args, **kwargs):
        if self in locked:
            raise PermissionError(13, "Permission denied", str(self))
        return read_text(self, *args, **kwargs)

    monkeypatch.setattr(Path, "read_text", refuse)
    for args in rules_commands(d, tmp_path):
        assert "find_done.rule: cannot read rule file: Permission denied" in \
            assert_one_line_error(args)
    for args in model_commands(cfg, tmp_path):
        assert "cannot read model config: Permission denied" in assert_one_line_error(args)
