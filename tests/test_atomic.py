"""Atomic writes: the whole new text or the old one, never a temporary file left behind,
and the file mode a plain open() would give (a shipped or shared rules folder is read by
other users; mkstemp alone would make every learned rule 0600)."""

from __future__ import annotations

import os
import stat

from cogagent.atomic import read_jsonl, write_json, write_text


def test_write_text_replaces_whole_and_leaves_no_temporary(tmp_path):
    f = tmp_path / "sub" / "rule.rule"
    write_text(f, "old\n")
    write_text(f, "new\n")
    assert f.read_text() == "new\n"
    assert [p.name for p in f.parent.iterdir()] == ["rule.rule"]


def test_written_files_get_the_umask_mode_not_0600(tmp_path):
    old = os.umask(0o022)
    try:
        write_json(tmp_path / "utilities.json", {"a": 1})
    finally:
        os.umask(old)
    mode = stat.S_IMODE((tmp_path / "utilities.json").stat().st_mode)
    assert mode & 0o044, oct(mode)  # group and others can read


def test_read_jsonl_skips_a_line_cut_short(tmp_path):
    f = tmp_path / "log.jsonl"
    f.write_text('{"a": 1}\n{"b": \n', encoding="utf-8")
    assert read_jsonl(f) == [{"a": 1}]
