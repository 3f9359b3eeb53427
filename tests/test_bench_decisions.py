"""The decision benchmark end to end, from a recording of a real SmolLM2 run
(tests/data/decisions/): the replayed run prints the table the real run printed; every
table carries the no-model rows (the baselines, run, never replayed); the test split runs
on the baselines alone, reproducibly."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from cogagent.productions.base import DONE, QUIT

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "decisions"
BENCH = ROOT / "benchmarks" / "bench_decisions.py"
SPLITS = {"dev": ROOT / "benchmarks" / "data" / "decisions.jsonl",
          "test": ROOT / "benchmarks" / "data" / "decisions_test.jsonl"}
MODEL = "smollm2-135m"
BASELINES = ["baseline-first", "baseline-random", "baseline-uniform", "baseline-overlap"]


def bench(*args: str) -> subprocess.CompletedProcess:
    p = subprocess.run([sys.executable, str(BENCH), *args], capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return p


def lines(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text(encoding="utf-8").splitlines() if x]


def model_part(got: dict, model: str) -> tuple[list[dict], list[dict]]:
    return ([s for s in got["summaries"] if s["model"] == model],
            [r for r in got["results"] if r["model"] == model])


def recorded(name: str) -> dict:
    """The table a real SmolLM2 run wrote (tests/data/decisions/NAME.json)."""
    return json.loads((DATA / f"{name}.json").read_text(encoding="utf-8"))


def replay(name: str, tmp_path: Path, *args: str):
    """The quick benchmark on SmolLM2, replayed from NAME.jsonl with ARGS: its output, what
    it printed, and the model's results and the recorded ones, its summaries checked equal
    to the recorded (NAME.json's)."""
    out = tmp_path / "out.json"
    p = bench("--quick", "--models", MODEL, *args, "--replay", str(DATA / f"{name}.jsonl"),
              "--json", str(out))
    got = json.loads(out.read_text(encoding="utf-8"))
    summaries, results = model_part(got, MODEL)
    expected_summaries, expected_results = model_part(recorded(name), MODEL)
    assert summaries and summaries == expected_summaries
    return got, p.stdout, summaries, results, expected_results


def test_the_benchmark_replays_a_recording_to_the_same_table(tmp_path):
    ways = ",".join(s["way"] for s in model_part(recorded("smollm2_quick"), MODEL)[0])
    got, stdout, summaries, results, expected_results = replay(
        "smollm2_quick", tmp_path, "--ways", ways)
    assert results and all(r["rows"] for r in results)
    for g, e in zip(results, expected_results, strict=True):
        assert [r["option"] for r in g["rows"]] == [r["option"] for r in e["rows"]]
    assert f"| {MODEL} | " in stdout and "accuracy" in stdout
    assert all(s["illegal"] == 0 for s in got["summaries"])
    # the no-model rows beside it, asked the same ways on the same items
    assert [s["model"] for s in got["summaries"]] == \
        [MODEL] * len(summaries) + [b for b in BASELINES for _ in summaries]
    for b in BASELINES:
        assert [s["way"] for s in model_part(got, b)[0]] == [s["way"] for s in summaries]
        assert f"| {b} | " in stdout


def test_goal_rules_end_the_tasks_and_the_way_is_asked_only_the_steps(tmp_path):
    """`--ending rank`: the goal rules made from the model's ranked goal conditions say
    done or quit where they hold, at no model call, and the way is asked the others
    without done and quit among its options (the learner with goal rules); replayed
    from a real run to the same table."""
    got, _, _, results, expected_results = replay(
        "smollm2_quick_ending", tmp_path, "--ways", "option:compact", "--ending", "rank")
    assert {s["model"] for s in got["summaries"]} == {MODEL, *BASELINES}
    rows = results[0]["rows"]
    assert [r["option"] for r in rows] == [r["option"] for r in expected_results[0]["rows"]]
    ended = [r for r in rows if r["option"] in (DONE, QUIT)]
    asked = [r for r in rows if r["option"] not in (DONE, QUIT)]
    assert ended and asked and all(r["calls"] == 0 and r["seconds"] == 0 for r in ended)
    assert all(r["calls"] >= 1 for r in asked)
    assert got["summaries"][0]["way"] == "option:compact, ends: rank goals"


def test_the_test_split_runs_on_the_baselines_and_counts_its_items(tmp_path):
    """`--split test` asks the held-out split's items (every k-th with `--limit`); the
    table has a row per baseline and way, each counting the items asked, its accuracy the
    share of its right rows; the baselines are run even where a recording is named (a
    replay miss would be an error), and the same run gives the same answers."""
    test = lines(SPLITS["test"])
    dev_ids = {i["id"] for i in lines(SPLITS["dev"])}
    n = 12
    asked = [test[int(k * len(test) / n)]["id"] for k in range(n)]
    empty = tmp_path / "none.jsonl"
    empty.write_text("")
    runs = []
    for k in range(2):
        out = tmp_path / f"out{k}.json"
        p = bench("--split", "test", "--models", "baseline-first", "--limit", str(n),
                  "--ways", "option:examples,option:listed", "--replay", str(empty),
                  "--json", str(out))
        got = json.loads(out.read_text(encoding="utf-8"))
        assert got["split"] == "test" and got["set"] == str(SPLITS["test"])
        assert f"split test (decisions_test.jsonl), {n} items" in p.stdout
        assert [(s["model"], s["way"]) for s in got["summaries"]] == \
            [(b, w) for b in BASELINES for w in ("option:examples", "option:listed")]
        for s, r in zip(got["summaries"], got["results"], strict=True):
            assert s["items"] == n and [x["id"] for x in r["rows"]] == asked
            assert 0 <= s["accuracy"] <= 1
            assert s["accuracy"] == round(sum(x["right"] for x in r["rows"]) / n, 3)
            assert s["prompt_tokens"] == 0 and s["illegal"] == 0
            assert f"| {s['model']} | {s['way']} | {n} | " in p.stdout
        assert not dev_ids & set(asked)
        runs.append([[x["option"] for x in r["rows"]] for r in got["results"]])
    assert runs[0] == runs[1]


def test_no_baselines_and_a_set_of_ones_own(tmp_path):
    """`--no-baselines` leaves only the models named; `--set PATH` reads another set in
    place of the split's (here the test split's first five items)."""
    mine = tmp_path / "mine.jsonl"
    mine.write_text("".join(json.dumps(i) + "\n" for i in lines(SPLITS["test"])[:5]))
    out = tmp_path / "out.json"
    bench("--set", str(mine), "--models", "baseline-first", "--no-baselines", "--ways",
          "option:examples", "--json", str(out))
    got = json.loads(out.read_text(encoding="utf-8"))
    assert got["split"] == "custom" and got["set"] == str(mine)
    assert [(s["model"], s["items"]) for s in got["summaries"]] == [("baseline-first", 5)]


@pytest.mark.slow  # 350 items and four baselines, ~20 s
def test_the_qwen_test_split_recording_replays_to_its_table(tmp_path):
    """The reported Qwen run on the whole test split (the learner's way, its own compare
    goal rules ending the tasks) replays to the same per-item answers and table, with
    the first listed option beside it as the run had it."""
    qwen = "qwen2.5-coder-1.5b"
    out = tmp_path / "out.json"
    p = bench("--split", "test", "--models", qwen, "--ways", "option:examples", "--ending",
              "compare", "--replay", str(DATA / "qwen_test_compare.jsonl"), "--json", str(out))
    got = json.loads(out.read_text(encoding="utf-8"))
    (summary,), (result,) = model_part(got, qwen)
    (want,), (want_result,) = model_part(recorded("qwen_test_compare"), qwen)
    assert summary == want and summary["items"] == 350
    assert [r["option"] for r in result["rows"]] == [r["option"] for r in want_result["rows"]]
    (first,), _ = model_part(got, "baseline-first")
    assert summary["other"] - first["other"] > 0.1  # the model's own lift on the steps
    assert f"| {qwen} | option:examples, ends: compare goals | 350 | " in p.stdout
