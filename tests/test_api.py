"""The Python API (issue 19, item 5): the README's example runs as written; each result
is typed and has to_dict; a model can be passed as a loaded backend (a replay)."""

from __future__ import annotations

import json
import re
from pathlib import Path

from cogagent.backends import load_backend
from learner_scenarios import handwritten_without

from cogagent import api

ROOT = Path(__file__).parents[1]


def readme_example() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Python API", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_readme_example_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    exec(compile(readme_example(), "README.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    assert re.fullmatch(r"\d+ rules in .*handwritten", out[0])
    assert re.fullmatch(r"done True \d+ steps", out[1])
    learned = len(api.load_rules(tmp_path / "runs/taught").memory)
    assert out[2] == f"{learned} rules learned, 0 model calls" and learned > 0
    results = json.loads((tmp_path / "runs/eval-taught/results.json").read_text())
    row = results["results"][0]
    assert out[3] == f"find a/an <object> bootstrapped {row['success']} of 5"
    assert row["success"] >= 1  # the taught rules find things without a model


def test_results_are_typed_and_have_to_dict(tmp_path):
    rules = api.load_rules("handwritten")
    d = rules.to_dict()
    assert {r["name"] for r in d["rules"]} >= {"find_done", "slice_with_knife"}
    ep = api.run_episode("find a/an egg", scene="train_kitchen", rules=rules, max_steps=3)
    assert (ep.success, ep.ended_by, ep.steps) == (False, "max_steps", 3)
    assert ep.to_dict()["steps"] == len(ep.to_dict()["trace"]) == 3
    with api.open_env("kitchen") as env:  # an open environment is used and left open
        again = api.run_episode("find a/an egg", scene="train_kitchen", rules=rules,
                                max_steps=3, env=env)
        assert env.world_state() is not None
    assert [r.action for r in again.trace] == [r.action for r in ep.trace]


def test_an_episode_with_a_model_given_as_a_backend(tmp_path):
    """The replayed SmolLM2 run of tests/data/run: the model fills in where no rule
    applies."""
    rules = tmp_path / "rules-dir"
    rules.mkdir()
    handwritten_without(rules, "explore_done")
    cfg = tmp_path / "replay.toml"
    cfg.write_text(f'id = "replay-smollm2"\nbackend = "replay"\n[options]\n'
                   f'path = "{ROOT / "tests/data/run/smollm2.jsonl"}"\n'
                   f'model = "smollm2-135m"\n')
    ep = api.run_episode("explore a/an Fridge_d90c928b", scene="train_kitchen", seed=1,
                         rules=rules, model=load_backend(str(cfg)), max_steps=6)
    assert ep.usage.calls == 2 and ep.to_dict()["llm_calls"] == 2
    assert ep.ended_by == "max_steps"
