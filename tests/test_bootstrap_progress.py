"""A bootstrap you can watch (issue 19, item 2): on the replayed Qwen bootstrap, a line per
model call, per rule learned or discarded with why, and the time left; the estimate's
arithmetic; the live footer on a terminal (tokens so far, tokens/s); named budgets."""

from __future__ import annotations

import io
import json
import re
from pathlib import Path

from click.testing import CliRunner
from cogagent.backends import Completion, ModelConfig, replay_backend

from cogagent.cli import main
from cogagent.learn.bootstrap import Bootstrap, Settings
from cogagent.learn.budgets import BUDGETS
from cogagent.learn.caller import ModelCaller
from cogagent.learn.curriculum import load_curriculum, load_descriptions
from cogagent.learn.decide import PAPERS_WAY
from cogagent.learn.progress import LineWatch, LiveWatch, duration, event_line

DATA = Path(__file__).parent / "data" / "bootstrap"
MODEL = "qwen2.5-coder-1.5b"


class Clock:
    """A clock that moves only when told."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_the_replayed_bootstrap_reports_calls_rules_and_time_left(tmp_path):
    lines: list[str] = []
    watch = LineWatch(lines.append)
    paper = DATA / "curriculum_with_goals.txt"  # the curriculum of the recording's day
    settings = Settings(scene="train_kitchen", model=MODEL, curriculum=load_curriculum(paper),
                        descriptions=load_descriptions(paper),
                        seed=0, max_attempts=1, max_steps=4, max_revisions=1,
                        # recorded before revisits were left out and detours dropped
                        avoid_revisits=False, drop_detours=False,
                        refit_forgotten=False, foresight=False, typed_arguments=False)
    Bootstrap(tmp_path, replay_backend(DATA / f"{MODEL}.jsonl", MODEL, PAPERS_WAY), settings,
              progress=watch.line, watch=watch).run()
    ledger = [json.loads(x) for x in (tmp_path / "ledger.jsonl").read_text().splitlines()]
    calls = [x for x in lines if x.startswith("    model call ")]
    assert len(calls) == len(ledger) == 81  # every call, the critic's included
    first = ledger[0]
    assert calls[0] == (f"    model call action_selection: {first['prompt_tokens']} prompt + "
                        f"{first['completion_tokens']} completion tokens in "
                        f"{first['seconds']:.1f} s, "
                        f"{first['completion_tokens'] / first['seconds']:.1f} tokens/s")
    # each rule the run learned or discarded is one line, with why for a discarded one
    events = [json.loads(x) for x in (tmp_path / "logs/events.jsonl").read_text().splitlines()]
    learned = [x for x in lines if x.startswith("    rule learned: ")]
    discarded = [x for x in lines if x.startswith("    rule discarded: ")]
    assert len(learned) == sum(e["event"] == "rule_learned" for e in events) == 2
    assert len(discarded) == sum(e["event"] == "rule_discarded" for e in events) == 18
    assert learned[0].startswith("    rule learned: explore_a_an_receptacle: IF at(")
    assert learned[0].endswith("(after 1 revision)")
    assert all(re.search(r" \((precondition|RuleError|.*does not hold).*\)$", x)
               for x in discarded[:3])
    # the rule line comes before the step whose decision it was learned from
    i = lines.index(learned[0])
    assert lines[i + 1] == "    step 1 (LLM): motor action: move to Cabinet_1941c8ae"
    # after each attempt, the budget left: 5 one-attempt families of 4 steps
    left = [int(m.group(1)) for x in lines if (m := re.search(r"\((\d+) steps of budget", x))]
    assert left == [16, 12, 8, 4, 0]
    assert all("time left: at most " in x for x in lines if "steps of budget" in x)


def test_the_estimate_is_the_steps_left_at_the_measured_seconds_per_step():
    clock = Clock()
    lines: list[str] = []
    w = LineWatch(lines.append, clock)
    w.begin({"a": 2, "b": 2}, max_steps=10)
    assert w.estimate() == "time left: not known until a step has run"
    w.episode("a", 1, "a 1")
    for _ in range(4):
        clock.t += 3.0
        w.step(llm=True)
    # 4 steps of the 40 done, 3 s each
    assert w.estimate().startswith("time left: at most 1m48s (36 steps of budget at 3.0 s")
    w.episode_done("a", 1)
    assert lines[-1] == "    time left: at most 1m30s (30 steps of budget at 3.0 s per step)"
    w.family_done("a")  # learned: its second attempt is not run
    assert "(20 steps of budget" in w.estimate()
    w.call_start("critic")
    clock.t += 2.0
    w.call_end("critic", Completion("x", 10, 8, 0, 2.0, "stop", "m"))
    assert lines[-1] == ("    model call critic: 10 prompt + 8 completion tokens in 2.0 s, "
                         "4.0 tokens/s")
    assert w.estimate().endswith("3.0 s per step, 2.0 s per model call)")
    assert duration(3 * 3600 + 5 * 60 + 9) == "3h05m" and duration(59.6) == "1m00s"


def test_event_lines_say_why():
    assert event_line("rule_rejected", {"english": "IF x THEN y",
                                        "errors": ["fires with 'done' where 'quit' was "
                                                   "chosen"]}) == \
        "    rule rejected: IF x THEN y (fires with 'done' where 'quit' was chosen)"
    assert event_line("rule_removed", {"rule": "find_done", "reason": "too general"}) == \
        "    rule removed: find_done (too general)"
    assert event_line("decide_fallback", {}) is None


class TokenBackend:
    """A backend whose generation reports tokens as it goes, like llama.cpp's."""

    name = "tokens"
    on_token = None

    def __init__(self) -> None:
        self.config = ModelConfig(id="tokens", backend="tokens", source="test")

    def complete(self, messages, constraint=None, params=None) -> Completion:
        for n in (1, 2, 3):
            self.on_token(n)
        return Completion("ok", 5, 3, 0, 1.5, "stop", "tokens")


def test_the_live_line_shows_tokens_so_far_and_tokens_per_second():
    clock = Clock()
    out = io.StringIO()
    from rich.console import Console

    live = LiveWatch(Console(file=out, force_terminal=True, width=150), clock)
    try:
        live.begin({"a": 3, "b": 1}, max_steps=5)
        live.episode("a", 1, "a 1")
        caller = ModelCaller(TokenBackend())
        seen = []

        def on_token(n: int) -> None:  # what the footer shows while the call runs
            clock.t += 2.0
            live.call_tokens(n)
            seen.append(live.__rich__())

        caller.watch = type("W", (), {"call_start": live.call_start, "call_end": live.call_end,
                                      "call_tokens": staticmethod(on_token)})()
        caller("action_selection", "a 1", [], None, 10)
        console = Console(file=io.StringIO(), width=150)
        with console.capture() as cap:
            console.print(seen[-1])
        text = cap.get()
        assert "attempt 1/4" in text and "at most" not in text  # no step has run yet
        assert "model call action_selection: 6s, 3 tokens so far, 0.5 tokens/s" in text
        assert live.calls == 1 and not live.in_call
    finally:
        live.close()
    assert "model call action_selection: 5 prompt + 3 completion tokens" in out.getvalue()


def test_budgets_set_the_limits_and_options_override_them(tmp_path):
    curriculum = DATA / "curriculum.txt"
    r = CliRunner().invoke(main, ["bootstrap", "--teacher", "handwritten", "--budget", "quick",
                                  "--curriculum", str(curriculum), "--out",
                                  str(tmp_path / "q")])
    assert r.exit_code == 0, r.output
    q = BUDGETS["quick"]
    assert f"attempt 1/{q.max_attempts}: explore a/an " in r.output
    assert "time left: at most " in r.output and "rule learned: " in r.output
    steps = [json.loads(x) for x in (tmp_path / "q/logs/steps.jsonl").read_text().splitlines()]
    assert max(s["step"] for s in steps) <= q.max_steps
    r = CliRunner().invoke(main, ["bootstrap", "--teacher", "handwritten", "--budget", "quick",
                                  "--max-attempts", "2", "--curriculum", str(curriculum),
                                  "--out", str(tmp_path / "q2")])
    assert r.exit_code == 0 and "attempt 2/2: " in r.output
    help_text = " ".join(CliRunner().invoke(main, ["bootstrap", "--help"]).output.split())
    assert "quick: 1 attempt of 4 steps, 1 revision, not measured on the default" in help_text
    assert "default: 6 attempts of 60 steps, 2 revisions, 10-17 min, measured" in help_text


def test_the_paper_budget_is_the_papers_loop_capped_past_its_1400_steps(tmp_path):
    """`--budget paper`: an attempt as long as an evaluation episode, and enough attempts
    that one family alone may take the paper's whole bootstrap (~1400 steps); its wall
    time on the default model's path is in --help."""
    from cogagent.evaluation.api import EvalRequest
    from cogagent.learn.budgets import PAPER_BOOTSTRAP_STEPS
    from cogagent.learn.rulegen import DEFAULT_MAX_REVISIONS

    paper = BUDGETS["paper"]
    assert paper.max_steps == EvalRequest(out=str(tmp_path)).max_steps == 150
    assert paper.max_attempts * paper.max_steps >= PAPER_BOOTSTRAP_STEPS
    assert paper.max_revisions == DEFAULT_MAX_REVISIONS
    # Named on the command line, its limits apply (here one attempt a family: a teacher
    # runs every attempt, and the whole budget is not run in a test either)
    r = CliRunner().invoke(main, ["bootstrap", "--teacher", "handwritten", "--budget", "paper",
                                  "--max-attempts", "1", "--curriculum",
                                  str(DATA / "curriculum.txt"), "--out", str(tmp_path / "p")])
    assert r.exit_code == 0, r.output
    assert "attempt 1/1: explore a/an " in r.output
    assert "time left: at most " in r.output and "(150 steps of budget" in r.output
    help_text = " ".join(CliRunner().invoke(main, ["bootstrap", "--help"]).output.split())
    assert "paper: 10 attempts of 150 steps, 2 revisions, not run on the default" in help_text
