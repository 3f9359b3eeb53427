"""`cogagent bootstrap` on a terminal with a real model (SmolLM2-135M, ~20 s): the live
line under the progress lines counts the tokens of the model call in progress and their
rate as llama.cpp decodes them (issue 19, item 2), and the run still ends as a plain
one does."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time

import pytest
from cogagent.backends.config import availability, get_config

pytestmark = [pytest.mark.model,
              pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a pty")]


def test_the_live_line_counts_the_tokens_of_the_call_in_progress(tmp_path):
    ok, why = availability(get_config("smollm2-135m"))
    if not ok:
        pytest.skip(why)
    curriculum = tmp_path / "curriculum.txt"
    curriculum.write_text("find a/an <object> -- get a/an <object> into view\n")
    exe = shutil.which("cogagent")
    cmd = [exe] if exe else [sys.executable, "-m", "cogagent.cli"]
    master, slave = os.openpty()  # stderr a terminal: the live footer is drawn
    proc = subprocess.Popen(
        [*cmd, "bootstrap", "--model", "smollm2-135m", "--curriculum", str(curriculum),
         "--rule-writer", "induce", "--goal-rules", "none", "--max-attempts", "1",
         "--max-steps", "1", "--no-critic", "--out", str(tmp_path / "out")],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=slave,
        env={**os.environ, "COLUMNS": "120", "TERM": "xterm"})
    os.close(slave)
    seen = b""
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        try:
            chunk = os.read(master, 65536)
        except OSError:  # the other end closed: the process is gone
            break
        if not chunk:
            break
        seen += chunk
    os.close(master)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, seen[-2000:]
    text = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", seen.decode("utf-8", "replace"))
    rates = re.findall(r"model call action_selection: [^\n\r]*?(\d+) tokens so far, "
                       r"([0-9.]+) tokens/s", text)
    assert rates, text[-2000:]
    assert max(int(n) for n, _ in rates) > 1 and all(float(r) > 0 for _, r in rates)
    assert "model call action_selection:" in text and "completion tokens in" in text
    assert b"rules in" in out  # the summary on stdout, as without a terminal
