"""Reading the files a user gives (rules folders, kitchens, model configs, recordings,
curricula, results): every way such a file can be unusable becomes one UserFileError
naming the file and the problem, never a traceback, never a read that blocks (a FIFO
given as a file) and never one without end (a 3 GB file, /dev/zero, nesting 100k deep)."""

from __future__ import annotations

import json
import math
import stat
import sys
import tomllib
from pathlib import Path
from typing import IO, Any

MAX_FILE_BYTES = 64 << 20
"""The largest file read: what cogagent writes or ships is at most a few MB (a whole
bootstrap's recording); a bigger one is a mistake, and parsed it would take gigabytes."""
MAX_LINE_CHARS = 1 << 20
"""The longest line read from a stream (`play`'s input): an action is a short line, and a
stream without newlines (/dev/zero) must not be read into memory whole."""


class UserFileError(ValueError):
    """A file the user gave cannot be used; the message names it and says why."""


def _kind(mode: int) -> str:
    """What a path that is not a plain file is, as a user would name it ("" if unsure)."""
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISCHR, "a device"), (stat.S_ISBLK, "a device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return ""


def check_plain_file(p: Path, what: str) -> None:
    """`p` is a plain file of at most MAX_FILE_BYTES; else the error says what it is."""
    if not p.exists():
        broken = " (a broken or looping symbolic link)" if p.is_symlink() else ""
        raise UserFileError(f"{p}: no such {what}{broken}")
    st = p.stat()
    if not stat.S_ISREG(st.st_mode):
        kind = _kind(st.st_mode)
        raise UserFileError(f"{p}: a {what} must be a plain file" + (f", not {kind}" if kind
                                                                     else ""))
    if st.st_size > MAX_FILE_BYTES:
        raise UserFileError(f"{p}: a {what} of {st.st_size:,} bytes is too big (at most "
                            f"{MAX_FILE_BYTES:,})")


def read_text(path: str | Path, what: str = "file") -> str:
    """The UTF-8 text of a plain file (not a folder, FIFO or device) of bounded size."""
    p = Path(path)
    try:
        check_plain_file(p, what)
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise UserFileError(f"{p}: cannot read {what}: not UTF-8 text (byte {e.start})") from None
    except OSError as e:  # unreadable, a symlink loop, ...
        raise UserFileError(f"{p}: cannot read {what}: {e.strerror or e}") from None


def read_bytes(path: str | Path, what: str = "file") -> bytes:
    """The bytes of a plain file (not a folder, FIFO or device) of bounded size."""
    p = Path(path)
    try:
        check_plain_file(p, what)
        return p.read_bytes()
    except OSError as e:
        raise UserFileError(f"{p}: cannot read {what}: {e.strerror or e}") from None


def read_line(stream: IO[str], what: str) -> str:
    """One line of a text stream ("" at its end), at most MAX_LINE_CHARS long."""
    try:
        line = stream.readline(MAX_LINE_CHARS + 1)
    except UnicodeDecodeError as e:
        raise UserFileError(f"{what}: not UTF-8 text (byte {e.start} of a line)") from None
    if len(line) > MAX_LINE_CHARS:
        raise UserFileError(f"{what}: a line longer than {MAX_LINE_CHARS:,} characters")
    return line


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


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """Decoded TOML; malformed, too deeply nested or too long numbers are one error."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise UserFileError(f"{source}: not valid TOML: {e}") from None
    except RecursionError:
        raise UserFileError(f"{source}: not usable TOML: nested too deeply") from None
    except ValueError:  # Python refuses integers of more than 4300 digits
        raise UserFileError(f"{source}: not usable TOML: a number has more than "
                            f"{sys.get_int_max_str_digits()} digits") from None


def read_json(path: str | Path, what: str = "file") -> Any:
    return parse_json(read_text(path, what), str(path))


def finite(value: Any) -> float | None:
    """`value` as a float where it is a number (not a bool) a float holds finitely; else
    None (a 400-digit integer from a file overflows a float: an OverflowError deep in
    whatever compared it)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        f = float(value)
    except OverflowError:
        return None
    return f if math.isfinite(f) else None


def shown(value: Any) -> str:
    """A value read from a file as an error message quotes it: its repr, cut to 60
    characters (a 4,000-digit number is not printed whole)."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
