"""Output folders (`--out` of bootstrap, eval and practice; `--learn` of run and eval): a
command writes, truncates and deletes only its own files there. A folder records which
command made it (`made_by.txt`), so that another command refuses it instead of mixing its
files in (a practice run replaced a bootstrap's learned rules), and a folder holding a
symbolic or hard link is refused, since writing through it would change a file outside
the folder."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from .atomic import write_text
from .userfile import UserFileError

KINDS = ("bootstrap", "eval", "practice", "learn")
COMMANDS = {"learn": "cogagent run/eval --learn"}
"""How a message names the command of a kind that is no command's name."""
MARKER = "made_by.txt"
"""One word, the command that made the folder (not .json: a rules folder's hash skips it)."""
OWN_FOLDERS = ("rules", "logs", "episodes", "recordings")
"""Sub-folders the commands write into, checked all the way down (the folder's other
entries are checked at its top level only: --out may name a folder with other files)."""


class OutputFolderError(UserFileError):
    """An output folder cannot be written safely; the message names it and says why."""


def _check_entry(p: Path) -> os.stat_result:
    st = os.lstat(p)
    if stat.S_ISLNK(st.st_mode):
        raise OutputFolderError(f"{p}: a symbolic link in an output folder; cogagent writes "
                                "only files of its own there (remove the link, or use "
                                "another --out)")
    if stat.S_ISREG(st.st_mode) and st.st_nlink > 1:
        raise OutputFolderError(f"{p}: a file with other hard links in an output folder; "
                                "writing it would change them too (use another --out)")
    return st


def check_no_links(out: Path) -> None:
    """Refuse a link at the top of `out` or anywhere under its OWN_FOLDERS."""
    for entry in os.scandir(out):
        p = Path(entry.path)
        st = _check_entry(p)
        if entry.name in OWN_FOLDERS and stat.S_ISDIR(st.st_mode):
            for root, dirs, files in os.walk(p, followlinks=False):
                for name in dirs + files:
                    _check_entry(Path(root) / name)


def made_by(out: Path) -> str | None:
    """The command that made `out`: its marker, else (a folder made before markers) what
    its files say: a checkpoint is a bootstrap's, results or episodes an evaluation's,
    rules with neither someone's rules folder ("rules": a bootstrap may start from its
    rules, learning on them; practice and eval would replace or mix into them)."""
    marker = out / MARKER
    if marker.is_file():
        with marker.open("rb") as f:
            word = f.read(64).decode("utf-8", "replace").strip()
        if word not in KINDS:
            raise OutputFolderError(f"{marker}: not a marker cogagent wrote (expected one of "
                                    f"{', '.join(KINDS)}); use another --out")
        return word
    if (out / "state.json").is_file():
        return "bootstrap"
    if any((out / n).exists() for n in ("eval.json", "results.json", "episodes")):
        return "eval"
    if (out / "rules").is_dir() or any(out.glob("*.rule")):
        return "rules"  # someone's rules folder: writing there would replace its rules
    return None


def claim(out: str | Path, kind: str) -> Path:
    """Create or reopen `out` for the command `kind`, and mark it as made by that command.
    Raises OutputFolderError for a folder another command made, or one holding a link."""
    assert kind in KINDS
    out = Path(out)
    who = COMMANDS.get(kind, f"cogagent {kind}")
    flag = "--learn" if kind == "learn" else "--out"
    if out.exists() and not out.is_dir():
        raise OutputFolderError(f"{out}: not a folder; {flag} must name a folder")
    if out.is_dir():
        check_no_links(out)
        made = made_by(out)
        if made == "rules" and kind != "bootstrap":  # a bootstrap may be seeded with rules
            raise OutputFolderError(
                f"{out}: a rules folder no cogagent command marked as its own; `{who}` will "
                f"not write into it (use another {flag}; for a folder an older {who} made, "
                f"write `{kind}` into {out / MARKER})")
        if made is not None and made not in (kind, "rules"):
            raise OutputFolderError(
                f"{out}: a folder `{COMMANDS.get(made, 'cogagent ' + made)}` made; `{who}` "
                f"will not write into it (use another {flag})")
    out.mkdir(parents=True, exist_ok=True)
    if not (out / MARKER).is_file():
        write_text(out / MARKER, kind + "\n")
    return out
