"""Atomic file writes: learned rules, utilities and knowledge survive an interrupted run."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from .userfile import read_text


def _plain_mode() -> int:
    """The mode open() would give a new file: 0666 less the process umask."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


_PLAIN_MODE = _plain_mode()


def write_text(path: str | Path, text: str) -> None:
    """Write to a temporary file in the same folder, fsync, then rename over the target."""
    write_bytes(path, text.encode("utf-8"))


def write_bytes(path: str | Path, data: bytes) -> None:
    """write_text's way for bytes (a figure): a fresh temporary file, never one a link
    names, renamed over the target."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, _PLAIN_MODE)  # mkstemp makes 0600; a rules folder is shared
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def remove_stale_temps(folder: str | Path) -> None:
    """Delete the temporary files write_text leaves when killed before its rename
    (`.NAME.XXXX.tmp`); for a process that owns the folder, at its start."""
    for p in Path(folder).rglob(".*.tmp"):
        if p.is_file():
            p.unlink(missing_ok=True)


def write_json(path: str | Path, data: Any) -> None:
    write_text(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def append_jsonl(path: str | Path, record: dict[str, Any]) -> None:
    """Append one JSON line; a line is written whole or (if killed mid-write) ignored
    by readers that skip a truncated last line."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with p.open("a", encoding="utf-8") as f:
        f.write(json.dumps(record, sort_keys=True) + "\n")
        f.flush()


def read_jsonl(path: str | Path) -> list[dict[str, Any]]:
    p = Path(path)
    if not p.exists():
        return []
    out = []
    for line in read_text(p, "JSON lines file").splitlines():
        try:
            out.append(json.loads(line))
        except (ValueError, RecursionError):
            continue  # a line cut short by an interrupted run (or no JSON cogagent wrote)
    return out
