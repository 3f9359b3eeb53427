"""Reading the files a user gives (rules folders, kitchens, curricula, results): every way
such a file can be unusable becomes one UserFileError naming the file and the problem,
never a traceback, and never a read that blocks (a FIFO given as a file)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any


class UserFileError(ValueError):
    """A file the user gave cannot be used; the message names it and says why."""


def _plain_file(p: Path, what: str) -> None:
    if not p.exists():
        broken = " (a broken or looping symbolic link)" if p.is_symlink() else ""
        raise UserFileError(f"{p}: no such {what}{broken}")
    if not p.is_file():
        raise UserFileError(f"{p}: a {what} must be a plain file")


def read_text(path: str | Path, what: str = "file") -> str:
    """The UTF-8 text of a plain file (not a folder, FIFO or device)."""
    p = Path(path)
    try:
        _plain_file(p, what)
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise UserFileError(f"{p}: cannot read {what}: not UTF-8 text (byte {e.start})") from None
    except OSError as e:  # unreadable, a symlink loop, ...
        raise UserFileError(f"{p}: cannot read {what}: {e.strerror or e}") from None


def read_bytes(path: str | Path, what: str = "file") -> bytes:
    """The bytes of a plain file (not a folder, FIFO or device)."""
    p = Path(path)
    try:
        _plain_file(p, what)
        return p.read_bytes()
    except OSError as e:
        raise UserFileError(f"{p}: cannot read {what}: {e.strerror or e}") from None


def parse_json(text: str, source: str) -> Any:
    """Decoded JSON; malformed, too deeply nested or too long numbers are one error."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise UserFileError(f"{source}: line {e.lineno} column {e.colno}: not valid JSON: "
                            f"{e.msg}") from None
    except RecursionError:
        raise UserFileError(f"{source}: not usable JSON: nested too deeply") from None
    except ValueError:  # Python refuses integers of more than 4300 digits
        raise UserFileError(f"{source}: not usable JSON: a number has more than "
                            f"{sys.get_int_max_str_digits()} digits") from None


def read_json(path: str | Path, what: str = "file") -> Any:
    return parse_json(read_text(path, what), str(path))
