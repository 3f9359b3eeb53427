"""Evaluation: the protocol, the scoring and the statistics, on hand-made episode records
with answers worked out by hand (no model, no simulator run beyond a reset)."""

import math
from pathlib import Path

import pytest

from cogagent.envs import UnknownEnvError, open_env
from cogagent.evaluation.protocol import (
    EpisodeSpec,
    family_of,
    kitchen_protocol,
    kitchen_targets,
)
from cogagent.evaluation.report import bootstrap_tokens, results_markdown, tree_lines
from cogagent.evaluation.stats import aggregate, paired_ttest, score
from cogagent.sim.goals import object_exists, possible
from cogagent.sim.kitchen import KitchenSim


def rec(agent, family, task, trial, steps, *, success=True, achieved=None, units=1,
        prompt=0, completion=0, calls=0, seconds=1.0, ended_by="done", cost=0.0,
        possible=True):
    return {"agent": agent, "family": family, "task": task, "trial": trial, "seed": trial,
            "scene": "test_kitchen", "model": "m", "steps": steps, "success": success,
            "achieved": int(success) if achieved is None else achieved, "units": units,
            "prompt_tokens": prompt, "completion_tokens": completion, "llm_calls": calls,
            "seconds": seconds, "ended_by": ended_by, "cost": cost, "possible": possible}


# --------------------------------------------------------------------------- t-test
def t_cdf_df3(t: float) -> float:
    """Student's t CDF with 3 degrees of freedom, in closed form."""
    x = t / math.sqrt(3)
    return 0.5 + (x / (1 + x * x) + math.atan(x)) / math.pi


def test_paired_ttest_matches_a_hand_computation():
    a, b = [10, 12, 15, 11], [8, 13, 10, 9]
    # d = [2, -1, 5, 2]: mean 2, sample sd sqrt(18 / 3) = sqrt(6), t = 2 / (sqrt(6) / 2)
    t = 4 / math.sqrt(6)
    p = 2 * (1 - t_cdf_df3(t))
    res = paired_ttest(a, b)
    assert res["n"] == 4 and res["t"] == pytest.approx(t)
    assert res["p"] == pytest.approx(p, rel=1e-9)
    assert res["p"] == pytest.approx(0.2010, abs=1e-4)
    assert paired_ttest(b, a)["t"] == pytest.approx(-t)


@pytest.mark.parametrize("a,b,why", [
    ([5, 6, 7], [5, 6, 7], "identical"),
    ([6, 7, 8], [5, 6, 7], "same difference"),
    ([5], [4], "at least 2"),
    ([], [], "at least 2"),
])
def test_paired_ttest_degenerate_samples_give_null_with_a_note(a, b, why):
    res = paired_ttest(a, b)
    assert res["p"] is None and why in res["note"]


def test_paired_ttest_rejects_unpaired_samples():
    with pytest.raises(ValueError, match="differ in length"):
        paired_ttest([1, 2], [1])


# ---------------------------------------------------------------------- aggregation
def test_aggregate_hand_made_records():
    recs = [
        # find, bootstrapped: 3 episodes; the second needed the LLM (150 tokens)
        rec("bootstrapped", "find", "find a/an mug", 0, 10),
        rec("bootstrapped", "find", "find a/an mug", 1, 20, prompt=100, completion=50,
            calls=1),
        rec("bootstrapped", "find", "find a/an fork", 0, 30, success=False,
            ended_by="max_steps", possible=False),
        # find, action-only: every step an LLM call
        rec("action-only", "find", "find a/an mug", 0, 12, prompt=1000, completion=200,
            calls=12),
        rec("action-only", "find", "find a/an mug", 1, 18, prompt=1500, completion=300,
            calls=18),
        rec("action-only", "find", "find a/an fork", 0, 33, success=True, prompt=3000,
            completion=600, calls=33, cost=0.5, ended_by="quit", possible=False),
        # clear: one episode of 5 objects, 4 relocated, 40 steps
        rec("bootstrapped", "clear", "clear the countertops", 0, 40, success=False,
            achieved=4, units=5, seconds=10.0),
    ]
    out = aggregate(recs)
    rows = {(r["family"], r["agent"]): r for r in out["results"]}
    assert [(r["family"], r["agent"]) for r in out["results"]] == [
        ("find", "action-only"), ("find", "bootstrapped"), ("clear", "bootstrapped")]
    b = rows["find", "bootstrapped"]
    assert b["task"] == "find a/an <object>" and b["trials"] == 3 and b["success"] == 2
    assert b["success_without_llm"] == 1  # the first; the second used the LLM
    assert b["mean_steps"] == pytest.approx(20.0)
    assert b["mean_tokens"] == pytest.approx(50.0)
    assert b["mean_seconds"] == pytest.approx(1.0)
    assert b["ended_by"] == {"done": 2, "max_steps": 1}
    assert b["impossible"] == {"trials": 1, "success": 0}
    a = rows["find", "action-only"]
    assert a["success"] == 3 and a["success_without_llm"] is None
    assert a["impossible"] == {"trials": 1, "success": 1}
    assert a["mean_tokens"] == pytest.approx((1200 + 1800 + 3600) / 3)
    assert a["total_cost"] == pytest.approx(0.5)
    c = rows["clear", "bootstrapped"]
    # per object relocated: 4 of 5; means over the 5 objects (the paper's instances)
    assert (c["success"], c["trials"], c["episodes"]) == (4, 5, 1)
    assert c["mean_steps"] == pytest.approx(8.0) and c["mean_steps_per_episode"] == 40
    assert c["mean_seconds"] == pytest.approx(2.0)
    # t-test on find: pairs by (task, trial): ours [10, 20, 30] vs base [12, 18, 33]
    expected = paired_ttest([10, 20, 30], [12, 18, 33])
    assert out["ttest"]["find a/an <object>"] == pytest.approx(expected["p"])
    assert out["ttest_detail"]["find a/an <object>"]["n"] == 3
    # clear has no action-only episodes: no pairs, p is null with a note
    assert out["ttest"]["clear the countertops"] is None
    assert "pair" in out["ttest_detail"]["clear the countertops"]["note"]
    md = results_markdown({**out, "settings": {}})
    assert ("| Task | Agent | Success | of which impossible | Success w/o LLM | Steps | "
            "Tokens |") in md
    assert ("| `find a/an <object>` | bootstrapped (m) | 2 / 3 | 0 / 1 | 1 / 3 | 20.00 | "
            "50.00 |") in md
    assert ("| `clear the countertops` | bootstrapped (m) | 4 / 5 | - | 4 / 5 | 8.00 | "
            "0.00 |") in md


def test_identical_steps_give_a_null_p_value_not_a_crash():
    recs = [rec(agent, "slice", "slice a/an apple", t, 10 + t)
            for agent in ("bootstrapped", "action-only") for t in range(3)]
    out = aggregate(recs)
    assert out["ttest"] == {"slice a/an <object>": None}
    assert "identical" in out["ttest_detail"]["slice a/an <object>"]["note"]


# -------------------------------------------------------------------------- scoring
def test_score_absent_object_wants_quit_and_clearing_counts_objects():
    env = KitchenSim()
    env.reset("test_kitchen", 0)
    start = env.start_state
    assert not object_exists("find a/an fork", start)
    assert score("find a/an fork", "quit", start, start, False)["success"] is True
    assert score("find a/an fork", "done", start, start, False)["success"] is False
    # the environment's truth wins over what the protocol expected
    assert score("find a/an fork", "quit", start, start, True)["success"] is True
    assert score("slice a/an apple", "done", start, start, True) == {
        "success": False, "achieved": 0, "units": 1, "possible": True,
        "scored_by": "goal checker"}
    env.reset("test_kitchen", 0, options={"countertop_objects": 5})
    s = score("clear the countertops", "done", env.start_state, env.world_state())
    assert (s["success"], s["achieved"], s["units"]) == (False, 0, 5)


def test_slicing_without_a_knife_is_impossible_and_wants_quit():
    env = KitchenSim()
    env.reset("test_kitchen", 0)
    start = env.start_state
    assert possible("slice a/an apple", start)
    knives = [o for o, (t, _, _) in start.objects.items() if t in ("Knife", "ButterKnife")]
    assert knives
    for k in knives:
        del start.objects[k]
    assert not possible("slice a/an apple", start) and possible("find a/an apple", start)
    assert score("slice a/an apple", "quit", start, start)["success"] is True
    s = score("slice a/an apple", "no_rule", start, start)
    assert s["success"] is False and s["possible"] is False
    assert not possible("pick and place a/an apple in/on a/an toaster", start)
    assert possible("pick and place a/an apple in/on a/an fridge", start)


def test_score_wants_done_when_the_goal_holds_without_the_agent_claiming_it():
    """An object in view from the start satisfies the find checker; an agent that then
    stopped for want of a rule (or ran out of steps) still found nothing."""
    env = KitchenSim()
    env.reset("test_kitchen", 0)
    step = None
    for rid in sorted(env.world_state().receptacles):
        step = env.step(f"move to {rid}")
        seen = [o.type for o in step.observation.objects]
        if seen:
            break
    assert step is not None and seen, "no object in view anywhere"
    task = f"find a/an {seen[0].lower()}"
    start, end = env.start_state, env.world_state()
    assert score(task, "done", start, end)["success"] is True
    for ended in ("no_rule", "max_steps", "quit"):
        s = score(task, ended, start, end)
        assert s["success"] is False and s["achieved"] == 0, ended
        assert "not done" in s["scored_by"]


# ------------------------------------------------------------------------- protocol
def test_kitchen_protocol_is_the_papers():
    tg = kitchen_targets("test_kitchen")
    assert tg.find_present == ("Egg", "Mug", "Cup", "Bowl") and tg.find_absent == ("Fork",)
    assert tg.slice == ("Apple", "Tomato", "Lettuce", "Potato", "Bread")
    specs = kitchen_protocol("test_kitchen", ["bootstrapped", "action-only"], seed=7)
    assert len(specs) == 2 * (15 + 15 + 3)
    ours = [s for s in specs if s.agent == "bootstrapped"]
    by_fam = {f: [s for s in ours if s.family == f] for f in ("find", "slice", "clear")}
    assert {len(v) for v in by_fam.values()} == {15, 3}
    assert len({s.task for s in by_fam["find"]}) == 5
    assert [s.possible for s in by_fam["find"]].count(False) == 3
    assert {s.seed for s in ours} == {7, 8, 9}
    # every shuffle nests objects and adds a twin, on purpose
    assert all(s.reset == {"countertop_objects": 5, "nesting": True, "twins": 1}
               for s in by_fam["clear"])
    assert all(s.reset == {"nesting": True, "twins": 1}
               for s in by_fam["find"] + by_fam["slice"])
    thor = kitchen_protocol("FloorPlan1", ["bootstrapped"], types=["Apple", "Mug"],
                            clear_objects=None, env="ai2thor")
    assert thor and all(s.reset == {} for s in thor)  # AI2THOR's reset takes no options
    assert len({s.key for s in specs}) == len(specs)
    # the same arguments, the same episodes
    assert kitchen_protocol("test_kitchen", ["bootstrapped", "action-only"], seed=7) == specs
    # a reduced protocol on request
    small = kitchen_protocol("test_kitchen", ["bootstrapped"], families=["slice"], trials=1)
    assert [s.task for s in small] == [f"slice a/an {t.lower()}" for t in tg.slice]
    with pytest.raises(ValueError, match="no family"):
        kitchen_protocol("test_kitchen", families=["dance"])
    assert EpisodeSpec(**{k: v for k, v in specs[0].to_dict().items() if k != "key"}) \
        == specs[0]


@pytest.mark.parametrize("task,fam", [
    ("find a/an mug", "find"), ("slice a/an apple", "slice"),
    ("pick and place a/an apple in/on a/an fridge", "place"),
    ("clear the countertops", "clear"), ("put things on the countertop away", "clear"),
    ("explore a/an Fridge_1", "explore")])
def test_family_of(task, fam):
    assert family_of(task) == fam


def test_open_env():
    assert isinstance(open_env("kitchen"), KitchenSim)
    with pytest.raises(UnknownEnvError, match="kitchen, textworld, ai2thor"):
        open_env("minecraft")


# --------------------------------------------------------------------- report parts
def test_bootstrap_tokens_per_curriculum_task():
    entries = [
        {"task": "explore a/an Fridge_1", "purpose": "action_selection",
         "prompt_tokens": 100, "completion_tokens": 10},
        {"task": "find a/an egg", "purpose": "rule_code", "prompt_tokens": 50,
         "completion_tokens": 5, "cost": 0.01},
        {"task": "find a/an apple", "purpose": "oracle", "prompt_tokens": 5,
         "completion_tokens": 1},
        {"task": "put things on the countertop away", "prompt_tokens": 1},
        {"prompt_tokens": 2},
    ]
    out = bootstrap_tokens(entries)
    assert [t["task"] for t in out] == ["explore a/an <receptacle>", "find a/an <object>",
                                        "clear the countertops", "(no task)"]
    assert out[1]["tokens"] == 61 and out[1]["calls"] == 2
    assert out[1]["by_purpose"] == {"rule_code": 55, "oracle": 6}


def test_tree_lines():
    from cogagent.productions.explain import Node

    tree = Node("a", yes=Node("done", leaf=True), no=Node("b", yes=Node("x", leaf=True),
                                                          no=Node("ask", leaf=True)))
    assert tree_lines(tree) == ["a ?", "├─ yes: → done", "└─ no : b ?", "   ├─ yes: → x",
                                "   └─ no : → ask"]


# -------------------------------------------------------------------- token benchmark
def load_bench():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_tokens.py"
    spec = importlib.util.spec_from_file_location("bench_tokens", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_bench_tokens_table_and_headline_ratio():
    bench = load_bench()
    recs = [rec("bootstrapped", "find", "find a/an mug", t, 10, prompt=50 * t, completion=0)
            for t in range(3)]
    recs += [rec("action-only", "find", "find a/an mug", t, 12, prompt=900, completion=100)
             for t in range(3)]
    recs += [rec(a, "slice", "slice a/an apple", 0, 20, prompt=0 if a == "bootstrapped"
                 else 500) for a in ("bootstrapped", "action-only")]
    tab = bench.table({"gpt-4o-mini": aggregate(recs)})
    head = {h["task"]: h for h in tab["headline"]}
    assert head["find a/an <object>"]["ratio"] == pytest.approx(3000 / 150)
    assert head["slice a/an <object>"]["ratio"] == float("inf")
    assert head["all"]["ratio"] == pytest.approx(3500 / 150)
    from cogagent.backends import get_config

    cfg = get_config("gpt-4o-mini")
    row = next(r for r in tab["rows"] if r["agent"] == "action-only"
               and r["task"] == "find a/an <object>")
    assert row["cost"] == pytest.approx(cfg.cost(2700, 300), abs=1e-6)
    md = bench.markdown(tab, "python benchmarks/bench_tokens.py --models gpt-4o-mini")
    assert "| gpt-4o-mini | `find a/an <object>` | 3000 | 150 | 20.0x |" in md
    assert "∞ (bootstrapped used 0 tokens)" in md


def test_bench_tokens_runs_without_a_model(tmp_path, capsys):
    bench = load_bench()
    assert bench.main(["--out", str(tmp_path), "--tasks", "slice", "--trials", "1"]) == 0
    out = capsys.readouterr().out
    assert "| none | bootstrapped | `slice a/an <object>` | 5 / 5 | 5 / 5 |" in out
    assert (tmp_path / "bench_tokens.md").exists() and (tmp_path / "none/results.json").exists()


# --------------------------------------------------------------------------- plots
def test_plots_start_at_zero_say_zero_tokens_and_wrap_long_task_names():
    plt = pytest.importorskip("matplotlib.pyplot")
    from cogagent.evaluation import plots

    rows = [{"task": "pick and place a/an <object> in/on a/an <receptacle>",
             "agent": "bootstrapped", "mean_tokens": 0.0},
            {"task": "find a/an <object>", "agent": "bootstrapped", "mean_tokens": 0.0}]
    fig = plots.bar_figure(plt, rows, "mean_tokens", "t", "y", all_zero="0 tokens")
    ax = fig.axes[0]
    assert ax.get_ylim() == (0.0, 1.0)
    assert "0 tokens" in [t.get_text() for t in ax.texts]
    labels = [t.get_text() for t in ax.get_xticklabels()]
    assert "\n" in labels[0] and max(len(x) for x in labels[0].split("\n")) <= 22
    fig.canvas.draw()  # the legend lies below the axes, never over the bars' labels
    assert ax.get_legend().get_window_extent().y1 <= ax.get_window_extent().y0
    rows[0]["mean_tokens"] = 40.0
    ax = plots.bar_figure(plt, rows, "mean_tokens", "t", "y", all_zero="0 tokens").axes[0]
    assert ax.get_ylim()[0] == 0.0 and ax.get_ylim()[1] >= 40
    assert "0 tokens" not in [t.get_text() for t in ax.texts]
    plt.close("all")


def test_a_rule_set_is_named_by_its_folder_and_provenance(tmp_path):
    from cogagent.evaluation.report import ruleset_label
    from cogagent.productions.memory import ruleset_path

    assert ruleset_label(ruleset_path("handwritten")) == "handwritten (hand-written)"
    assert ruleset_label(ruleset_path("lookahead")) == \
        "lookahead (goals from qwen2.5-coder-1.5b, induced from lookahead's decisions, " \
        "utilities learned)"
    assert ruleset_label(Path(__file__).parent / "data" / "bootstrap" / "paper_run") == \
        "paper_run (learned from qwen2.5-coder-1.5b)"
    assert ruleset_label(None) == "no rules"
