"""One usage type and a typed episode outcome."""

from __future__ import annotations

from cogagent.evaluation.outcome import EpisodeOutcome
from cogagent.evaluation.protocol import EpisodeSpec
from cogagent.usage import Usage


class _Reply:
    def __init__(self, p: int, c: int):
        self.prompt_tokens, self.completion_tokens = p, c


def test_usage_adds_and_reads_records():
    total = Usage.total([_Reply(100, 20), _Reply(50, 5)]) + Usage(1, 1, 1)
    assert total == Usage(3, 151, 26) and total.tokens == 177
    assert Usage.from_record(total.to_record()) == total
    assert Usage.from_record({"prompt_tokens": None}) == Usage()


def test_an_outcome_round_trips_through_its_record():
    spec = EpisodeSpec("bootstrapped", "clear", "clear the countertops", 1, 4, "test_kitchen",
                       reset={"countertop_objects": 5}, possible=True)
    out = EpisodeOutcome(spec, "done", 12, Usage(2, 300, 40), 1.5, 0.0, True, 5, 5,
                         "goal checker", True, model="m", config="abc",
                         extra={"later_key": 1})
    d = out.to_dict()
    assert d["key"] == spec.key and d["llm_calls"] == 2 and d["later_key"] == 1
    assert EpisodeOutcome.from_dict(d) == out
