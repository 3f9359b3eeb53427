"""The bootstrap loop with a scripted model: its checkpoint and resuming."""

from __future__ import annotations

import json
import shutil

import pytest
from learn_helpers import (
    FIND,
)
from scripted import ScriptedBackend

from cogagent.learn.bootstrap import Bootstrap, BootstrapError, Settings
from cogagent.productions.memory import ruleset_path


def test_bootstrap_checkpoint_and_resume(tmp_path):
    """Seeded with the hand-written rules, every family is learned on its first attempt
    with no LLM call; a rerun resumes, also after a kill between an episode's checkpoint
    and its family's result (it used to run another attempt)."""
    (tmp_path / "rules").mkdir()
    for f in ruleset_path("handwritten").glob("*.rule"):
        shutil.copy(f, tmp_path / "rules")
    s = Settings(model="scripted", curriculum=[FIND, "slice a/an <object>"], critic=False,
                 max_attempts=3, max_steps=80)
    out = Bootstrap(tmp_path, ScriptedBackend([]), s).run()
    assert out["episodes"] == 2 and out["llm_calls"] == 0
    assert out["families"] == {FIND: {"result": "learned"},
                               "slice a/an <object>": {"result": "learned"}}
    state = json.loads((tmp_path / "state.json").read_text())
    del state["families"]["slice a/an <object>"]
    (tmp_path / "state.json").write_text(json.dumps(state))
    msgs: list[str] = []
    again = Bootstrap(tmp_path, ScriptedBackend([]), s, progress=msgs.append).run()
    assert again["episodes"] == 2 and again["families"] == out["families"]
    assert msgs and msgs[0].startswith("resuming")
    assert not any("attempt" in m for m in msgs)
    with pytest.raises(BootstrapError, match="other settings"):
        Bootstrap(tmp_path, ScriptedBackend([]), Settings(model="scripted", curriculum=[FIND]))
