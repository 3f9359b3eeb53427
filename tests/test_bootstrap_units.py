"""The bootstrap loop with a scripted model: its checkpoint and resuming."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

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


def test_a_checkpoint_episode_holds_one_usage_and_keeps_its_flat_keys():
    """EpisodeRecord's usage is a Usage; on disk it is spelt as every record spells it
    (llm_calls, prompt_tokens, completion_tokens), so older checkpoints still resume: one
    written before `decisions` was kept counts its model calls as its decisions."""
    from cogagent.learn.bootstrap import EpisodeRecord
    from cogagent.usage import Usage

    rec = EpisodeRecord(family=FIND, attempt=2, task="find a/an egg", ended_by="done",
                        steps=7, usage=Usage(3, 1200, 80), seconds=9.5, success=True,
                        rules_learned=1, rules_total=4, decisions=2)
    d = rec.to_dict()
    assert "usage" not in d and Usage.from_record(d) == Usage(3, 1200, 80)
    assert d["llm_calls"] == 3 and d["decisions"] == 2
    assert EpisodeRecord.from_dict(json.loads(json.dumps(d))) == rec
    del d["decisions"]
    assert EpisodeRecord.from_dict(d).decisions == 3
    paper_run = Path(__file__).parent / "data" / "bootstrap" / "paper_run"  # a real run's
    shipped = json.loads((paper_run / "state.json").read_text())  # checkpoint, model calls
    first = EpisodeRecord.from_dict(shipped["episodes"][0])
    assert first.usage == Usage.from_record(shipped["episodes"][0]) and first.usage.calls


@pytest.mark.parametrize("episode", [{"family": FIND}, 3, {"family": FIND, "attempt": 1,
                                                            "oops": True}])
def test_a_checkpoint_episode_that_is_no_record_is_refused(tmp_path, episode):
    """Resuming reads every episode of the checkpoint as an EpisodeRecord: one that is
    not (fields missing, with or without keys it does not know; not an object) is one
    error, not a KeyError later."""
    (tmp_path / "rules").mkdir()
    for f in ruleset_path("handwritten").glob("*.rule"):
        shutil.copy(f, tmp_path / "rules")
    s = Settings(model="scripted", curriculum=[FIND], critic=False, max_attempts=1,
                 max_steps=80)
    Bootstrap(tmp_path, ScriptedBackend([]), s).run()
    state = json.loads((tmp_path / "state.json").read_text())
    state["episodes"].append(episode)
    (tmp_path / "state.json").write_text(json.dumps(state))
    with pytest.raises(BootstrapError, match="not a checkpoint cogagent wrote"):
        Bootstrap(tmp_path, ScriptedBackend([]), s)
