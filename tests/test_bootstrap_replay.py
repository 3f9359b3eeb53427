"""`cogagent bootstrap` end to end on the replay backend, serving a real SmolLM2 run
(tests/data/bootstrap/README.md says how it was recorded): the output folder, the logs,
the ledger, and resuming after an interruption between or inside episodes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from cogagent.backends import TokenLedger, replay_backend

from cogagent.learn.bootstrap import Bootstrap, BootstrapError, Settings
from cogagent.learn.curriculum import load_curriculum, load_descriptions
from cogagent.productions.memory import ProceduralMemory

DATA = Path(__file__).parent / "data" / "bootstrap"
MODEL = "smollm2-135m"


def settings() -> Settings:
    return Settings(scene="train_kitchen", model=MODEL,
                    curriculum=load_curriculum(DATA / "curriculum.txt"), seed=0,
                    max_attempts=2, max_steps=3,
                    descriptions=load_descriptions(DATA / "curriculum.txt"))


def backend():
    return replay_backend(DATA / "smollm2.jsonl", MODEL)


def run(out: Path, progress=lambda s: None) -> dict:
    return Bootstrap(out, backend(), settings(), progress=progress).run()


def episodes(out: Path) -> list[dict]:
    state = json.loads((out / "state.json").read_text())
    return [{k: v for k, v in e.items() if k != "seconds"} for e in state["episodes"]]


def rules(out: Path) -> dict[str, str]:
    return {p.name: p.source_text() for p in ProceduralMemory.load(out)}


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("reference")
    run(out)
    return out


def test_bootstrap_writes_a_rules_folder_with_logs_and_ledger(reference):
    state = json.loads((reference / "state.json").read_text())
    fams = state["families"]
    assert list(fams) == ["explore a/an <receptacle>", "find a/an <object>"]
    assert all(f["critic_done"] for f in fams.values())
    eps = state["episodes"]
    assert 2 <= len(eps) <= 4 and all(e["steps"] <= 3 for e in eps)
    ledger = TokenLedger.load(reference / "ledger.jsonl")
    exchanges = (reference / "logs" / "llm.jsonl").read_text().splitlines()
    # Every call is in the ledger and in the exchange log, with its tokens.
    assert len(ledger.entries) == len(exchanges) > 0
    assert sum(e["llm_calls"] for e in eps) + 2 >= len(ledger.entries) >= \
        sum(e["llm_calls"] for e in eps)
    assert {e.purpose for e in ledger.entries} >= {"action_selection", "rule_description",
                                                   "rule_code", "critic"}
    assert ledger.totals().prompt_tokens == sum(
        e["prompt_tokens"] for e in eps) + sum(
        e.prompt_tokens for e in ledger.entries if e.purpose == "critic")
    steps = (reference / "logs" / "steps.jsonl").read_text().splitlines()
    assert len(steps) == sum(e["steps"] for e in eps)
    # It is a rules folder: everything in it compiles, and run/eval can read it.
    ProceduralMemory.load(reference)
    assert json.loads((reference / "end_conditions.json").read_text()).keys() <= set(fams)


def test_rerunning_a_finished_bootstrap_makes_no_call(reference, tmp_path):
    import shutil

    out = tmp_path / "again"
    shutil.copytree(reference, out)
    before = len(TokenLedger.load(out / "ledger.jsonl").entries)
    run(out)
    assert len(TokenLedger.load(out / "ledger.jsonl").entries) == before
    assert episodes(out) == episodes(reference)


class Stop(KeyboardInterrupt):
    pass


def stop_at(marker: str, nth: int = 1):
    """A progress callback that stops the run at the nth line holding `marker`."""
    seen = [0]

    def progress(line: str) -> None:
        if marker in line:
            seen[0] += 1
            if seen[0] == nth:
                raise Stop
    return progress


def test_interrupted_between_episodes_resumes_to_the_same_result(reference, tmp_path):
    out = tmp_path / "b"
    with pytest.raises(Stop):
        run(out, stop_at("LLM calls,"))  # the line printed after an episode's checkpoint
    assert len(episodes(out)) == 1
    run(out)
    assert episodes(out) == episodes(reference)
    assert rules(out) == rules(reference)
    assert len(TokenLedger.load(out / "ledger.jsonl").entries) == \
        len(TokenLedger.load(reference / "ledger.jsonl").entries)


def test_a_folder_of_another_run_is_refused(reference):
    other = settings()
    other.seed = 7
    with pytest.raises(BootstrapError, match="other settings"):
        Bootstrap(reference, backend(), other)


def known(out: Path) -> dict:
    """What the folder has learned (the ledger counts calls really made, repeats too)."""
    return {"episodes": episodes(out), "rules": rules(out),
            **{f: json.loads((out / f).read_text()) for f in
               ("utilities.json", "world_knowledge.json", "end_conditions.json")}}


@pytest.mark.parametrize("line, nth", [("step 1 (LLM)", 1), ("step 2 (LLM)", 2),
                                       ("step 3 (LLM)", 1), ("step 1 (LLM)", 4),
                                       ("critic:", 1)])
def test_a_replayed_run_stopped_inside_an_episode_resumes_to_the_same_knowledge(
        reference, tmp_path, line, nth):
    """As a kill there would (the progress line is printed after what it reports is on
    disk, before the episode's checkpoint): the rerun rolls the episode back and runs it
    again from its start, so nothing it learned counts twice."""
    out = tmp_path / "b"
    try:
        run(out, stop_at(line, nth))
    except Stop:
        pass
    else:
        raise AssertionError(f"the replayed run printed no {line!r} #{nth}")
    assert known(out) != known(reference)
    run(out)
    assert known(out) == known(reference)
