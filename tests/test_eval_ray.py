"""Evaluation past one machine (issue 19, item 6): the same episodes as Ray tasks on a
local Ray of 2 CPUs give the same results.json rows and episode records as the process
pool with 2 workers. Slow (a Ray instance starts); skipped where Ray is not installed."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner
from learn_helpers import records, untimed

from cogagent.cli import main
from cogagent.evaluation import execute
from cogagent.evaluation.api import EvalRequest, evaluate


@pytest.mark.slow
def test_ray_tasks_give_the_process_pools_results(tmp_path, monkeypatch):
    pytest.importorskip("ray")
    args = dict(rules="handwritten", tasks=["find", "slice", "clear"], trials=1, workers=2)
    pool = evaluate(EvalRequest(out=tmp_path / "pool", **args), log=lambda m: None)

    def no_pool(*a, **k):
        raise AssertionError("the Ray executor used the process pool")

    monkeypatch.setattr(execute, "worker_pool", no_pool)
    seen = []
    ray = evaluate(EvalRequest(out=tmp_path / "ray", executor="ray", **args),
                   progress=lambda i, n, rec, resumed: seen.append(rec["key"]),
                   log=lambda m: None)
    assert len(seen) == pool["episodes"] == 11
    assert untimed(ray["results"]) == untimed(pool["results"])
    assert untimed(records(tmp_path / "ray")) == untimed(records(tmp_path / "pool"))
    assert json.loads((tmp_path / "ray" / "results.json").read_text())["episodes"] == 11


def test_address_without_ray_is_a_usage_error(tmp_path):
    r = CliRunner().invoke(main, ["eval", "--rules", "handwritten", "--out", str(tmp_path),
                                  "--address", "127.0.0.1:6379"])
    assert r.exit_code == 2 and "--address is for --executor ray" in r.output
