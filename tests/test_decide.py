"""Ways of asking (cogagent.learn.decide): scoring picks what the scores prefer, the
normalisations differ where they should, the chosen option is always legal, every call is
in the ledger, a backend that cannot score falls back to `option` with a note, and the
[decide] table of a model config is read and checked."""

import random
import re
from pathlib import Path

import pytest
from cogagent.backends import Backend, BackendError, Completion, ConfigError, TokenLedger
from cogagent.backends.config import parse_config

from cogagent.learn.caller import ModelCaller
from cogagent.learn.decide import CONTENT_FREE, DecideConfig, Scorer, choose_action
from cogagent.learn.decision_set import item_request
from cogagent.learn.ids import HASHED_ID, ShortIds, option_kind
from cogagent.learn.selection import build_options
from cogagent.learn.views import messages_for, prompt_view
from cogagent.productions.base import DONE, MOTOR_PREFIX, QUIT, SUBTASK_PREFIX

DECISION_SET = Path(__file__).resolve().parents[1] / "benchmarks" / "data" / "decisions.jsonl"

EXPLORE = SUBTASK_PREFIX + "explore a/an <receptacle>"


class ScriptedScores:
    """A logits source: each candidate's token log-probabilities come from `table`
    (prompt is content-free or not, prefix, candidate)."""

    can_score = True

    def __init__(self, table):
        self.config = parse_config({"id": "scripted", "backend": "replay",
                                    "options": {"path": "none"}}, "scripted")
        self.table = table
        self.calls = []

    def score(self, messages, prefix, candidates):
        free = messages[-1].content == CONTENT_FREE
        lps = [self.table(free, prefix, c) for c in candidates]
        self.calls.append((free, prefix, list(candidates)))
        return Completion("", prompt_tokens=100 + sum(len(lp) for lp in lps),
                          completion_tokens=0, cached_tokens=90, seconds=0.01,
                          finish_reason="score", model="scripted", backend="scripted",
                          extra={"logprobs": lps})


def preferences(free, prefix, cand):
    """sum prefers done, mean the explore subtask (long, sure tokens), PMI quit (unlikely
    without the situation)."""
    if prefix:
        return [-1.0]  # every slot value alike: the first one
    table = {DONE: ([-2.0], [-1.0]), QUIT: ([-2.5], [-9.0]),
             EXPLORE: ([-0.5] * 6, [-1.0] * 6)}
    normal, prior = table.get(cand, ([-3.0] * 4, [-3.0] * 4))
    return prior if free else normal


def _explore_item(items):
    for it in items:
        req = item_request(it)
        legal = build_options(req, {}).legal
        kinds = {option_kind(o, req)[0] for o in legal}
        if {DONE, QUIT, EXPLORE} <= kinds:
            return it, req, legal
    raise AssertionError("no item offers done, quit and explore")


@pytest.mark.parametrize("normalise,expected", [("sum", DONE), ("mean", EXPLORE),
                                                ("pmi", QUIT)])
def test_scoring_picks_what_the_scores_prefer_under_each_normalisation(items, normalise,
                                                                        expected):
    _it, req, legal = _explore_item(items)
    backend = ScriptedScores(preferences)
    call = ModelCaller(backend)
    choice = choose_action(call, req, [], {}, {}, DecideConfig("score", "compact", normalise))
    assert choice.option in legal
    if expected == EXPLORE:
        explores = [o for o in legal if option_kind(o, req)[0] == EXPLORE]
        assert choice.option == explores[0]  # then the slot's first value (all alike)
        assert backend.calls[1][1] == SUBTASK_PREFIX + "explore a/an "
    else:
        assert choice.option == expected
    frees = [free for free, _, _ in backend.calls]
    if normalise == "pmi":  # every prior first, so the situation's prompt stays cached
        assert frees[0] and not frees[-1] and frees == sorted(frees, reverse=True)
    else:
        assert not any(frees)


def test_the_pmi_prior_is_asked_once_per_candidate(items):
    _it, req, _legal = _explore_item(items)
    backend = ScriptedScores(preferences)
    scorer = Scorer(ModelCaller(backend), "pmi")
    choose_action(scorer.call, req, [], {}, {}, DecideConfig("score", "compact", "pmi"),
                  scorer=scorer)
    n = len(backend.calls)
    asked = [(p, c) for free, p, cs in backend.calls if free for c in cs]
    assert len(asked) == len(set(asked)) > 0
    choose_action(scorer.call, req, [], {}, {}, DecideConfig("score", "compact", "pmi"),
                  scorer=scorer)
    assert len(backend.calls) > n  # the second decision was scored
    assert not any(free for free, _, _ in backend.calls[n:])


def test_the_chosen_option_is_always_legal(items):
    rng = random.Random(0)

    def noise(_free, _prefix, cand):
        return [rng.uniform(-9, 0) for _ in range(1 + len(cand) % 5)]
    call = ModelCaller(ScriptedScores(noise))
    assert items
    for it in items[::7]:
        req = item_request(it)
        legal = build_options(req, {}).legal
        for norm in ("sum", "mean", "pmi"):
            choice = choose_action(call, req, [], {}, {}, DecideConfig("score", "paper", norm))
            assert choice.option in legal, (it["id"], choice.option)


def test_every_scoring_call_is_in_the_ledger_as_prompt_tokens(items):
    _it, req, _legal = _explore_item(items)
    ledger = TokenLedger()
    backend = ScriptedScores(preferences)
    call = ModelCaller(backend, ledger)
    choose_action(call, req, [], {}, {}, DecideConfig("score", "compact", "mean"))
    usage = call.take_usage()
    assert len(ledger.entries) == len(backend.calls) == usage.calls == 2
    assert all(e.purpose == "action_selection" and e.completion_tokens == 0
               and e.prompt_tokens > 100 for e in ledger.entries)
    assert usage.prompt_tokens == sum(e.prompt_tokens for e in ledger.entries)


def test_a_backend_that_cannot_score_is_asked_for_the_option(items, capsys):
    cfg = parse_config({"id": "no-logprobs", "backend": "openai",
                        "options": {"base_url": "http://127.0.0.1:9/v1", "api_key": "none",
                                    "structured": "grammar"}}, "test")
    from cogagent.backends.openai_backend import OpenAIBackend

    assert not OpenAIBackend(cfg).can_score
    with pytest.raises(BackendError, match="openai backend cannot score"):
        OpenAIBackend(cfg).score([], "", ["a"])
    _it, req, legal = _explore_item(items)

    class OptionOnly(Backend):
        asked = []

        def generate_once(self, messages, constraint, params):
            self.asked.append(constraint)
            return Completion(legal[-1], 10, 3, None, 0.1, "stop", "no-logprobs")
    backend = OptionOnly(cfg)
    choice = choose_action(ModelCaller(backend), req, [], {}, {},
                           DecideConfig("score", "compact", "mean"))
    assert choice.option == legal[-1]
    short = ShortIds(req.situation.env)
    assert backend.asked[0].options == [short(o) for o in legal]  # a Choice over them
    assert "cannot score" in choice.purpose and "option" in choice.purpose
    assert "cannot score options" in capsys.readouterr().err


def test_decide_config_from_the_model_table_and_the_command_line():
    cfg = parse_config({"id": "m", "backend": "replay", "options": {"path": "x"},
                        "decide": {"way": "score", "normalise": "pmi",
                                   "prompt": "compact"}}, "m.toml")
    d = DecideConfig.parse(cfg.decide)
    assert (d.way, d.normalise, d.prompt) == ("score", "pmi", "compact")
    assert DecideConfig.parse(cfg.decide, "option").way == "option"
    assert DecideConfig.parse({}, "score:sum:paper") == DecideConfig("score", "paper", "sum")
    # what label() writes and RESULTS.md names, for the ways that do not score
    assert DecideConfig.parse({}, "option:compact") == DecideConfig("option", "compact")
    assert DecideConfig.parse({}, "option:paper").label() == "option:paper"
    assert DecideConfig.parse(cfg.decide, "score::paper") == DecideConfig("score", "paper", "pmi")
    assert DecideConfig.parse({}) == DecideConfig("sections", "paper", "mean")
    with pytest.raises(ValueError, match="way 'guess'"):
        DecideConfig.parse({}, "guess")
    # a spelling that one way would ignore is refused, not quietly taken as another
    assert DecideConfig.parse(cfg.decide, "sections") == DecideConfig("sections", "paper",
                                                                      "pmi")
    for ignored in ("sections:compact", "option:mean:compact", "score:sum:paper:x",
                    "sections:listed", "option:", "score:pmi:", "score::",
                    "option::conversation"):
        with pytest.raises(ValueError, match="--decide|sections way"):
            DecideConfig.parse({}, ignored)
    with pytest.raises(ValueError, match="sections way asks the paper's prompt only"):
        DecideConfig.parse({"way": "sections", "prompt": "examples"})
    with pytest.raises(ConfigError, match=r"\[decide\]"):
        parse_config({"id": "m", "backend": "replay", "decide": {"style": "x"}}, "m.toml")


def test_decide_on_the_command_line_replaces_the_config_table(tmp_path):
    import click

    from cogagent.cli_common import open_backend
    from cogagent.learn.decide import configured

    rec = tmp_path / "rec.jsonl"
    rec.write_text("", encoding="utf-8")
    toml = tmp_path / "m.toml"
    toml.write_text(f'id = "m"\nbackend = "replay"\n[options]\npath = "{rec}"\n'
                    '[decide]\nway = "option"\nprompt = "compact"\n', encoding="utf-8")
    backend = open_backend(str(toml))
    assert configured(ModelCaller(backend)) == DecideConfig("option", "compact", "mean")
    backend = open_backend(str(toml), None, "score:pmi")
    assert configured(ModelCaller(backend)) == DecideConfig("score", "compact", "pmi")
    with pytest.raises(click.BadParameter, match="normalise 'max'"):
        open_backend(str(toml), None, "score:max")


def test_the_oracle_scores_true_against_false_when_the_config_says_score():
    import dataclasses

    from cogagent.learn.oracle import llm_oracle

    def truth(_free, _prefix, cand):
        return [-0.2] if cand == "true" else [-1.9]
    backend = ScriptedScores(truth)
    backend.config = dataclasses.replace(backend.config, decide={"way": "score"})
    ledger = TokenLedger()
    ask = llm_oracle(ModelCaller(backend, ledger))
    assert ask("apples are commonly stored in a fridge") is True
    assert backend.calls[0][2] == ["true", "false"]
    assert [e.purpose for e in ledger.entries] == ["oracle"]
    backend.table = lambda _f, _p, cand: [-3.0] if cand == "true" else [-0.1]
    assert ask("knives are commonly stored in a sink") is False


class YesNoByQuestion(ScriptedScores):
    """'yes' is likely only for the question about exploring; slot values all alike."""

    def score(self, messages, prefix, candidates):
        if candidates == ["yes", "no"]:
            q = messages[-1].content.rsplit("\n", 1)[-1]
            self.calls.append((False, "yes/no", [q]))
            lps = [[-0.1], [-3.0]] if "explore a receptacle" in q else [[-3.0], [-0.1]]
            return Completion("", prompt_tokens=20, completion_tokens=0, cached_tokens=0,
                              seconds=0.01, finish_reason="score", model="scripted",
                              backend="scripted", extra={"logprobs": lps})
        return super().score(messages, prefix, candidates)


def test_the_yesno_way_asks_of_every_kind_and_takes_the_likeliest_yes(items):
    _it, req, legal = _explore_item(items)
    backend = YesNoByQuestion(preferences)
    choice = choose_action(ModelCaller(backend), req, [], {}, {},
                           DecideConfig("score", "compact", "yesno"))
    assert option_kind(choice.option, req)[0] == EXPLORE and choice.option in legal
    questions = [cs[0] for _free, p, cs in backend.calls if p == "yes/no"]
    kinds = list(dict.fromkeys(option_kind(o, req)[0] for o in legal))
    assert len(questions) == len(kinds)
    assert "Should the robot now explore a receptacle? Answer yes or no." in questions
    assert all(q.startswith("Should the robot now ") for q in questions)


def test_the_compact_prompt_names_things_short_and_reads_the_reply_back(items):
    """`Cabinet_49f2f3c4` is ~10 tokens, `Cabinet_2` three: the compact prompt, its
    options and candidates carry short names, and a reply in them is the legal option
    with the real ids; the paper-sized prompt keeps the ids."""
    it = next(i for i in items if i["family"] == "slice" and len(item_request(i)
                                                                  .situation.env.objects) > 2)
    req = item_request(it)
    legal = build_options(req, {}).legal
    env = req.situation.env
    short = ShortIds(env)
    assert set(short.short) == set(env.receptacles) | set(env.objects)
    assert len(set(short.short.values())) == len(short.short)
    compact = messages_for(req, [], build_options(req, {}), {}, "compact")[-1].content
    paper = messages_for(req, [], build_options(req, {}), {}, "paper")[-1].content
    assert not HASHED_ID.search(compact) and HASHED_ID.search(paper)
    moves = [o for o in legal if o.startswith("motor action: move to ")]
    assert moves and all(short(o) != o for o in moves)

    class Replies(Backend):
        asked = []

        def generate_once(self, messages, constraint, params):
            self.asked.append(constraint)
            return Completion(short(moves[-1]), 10, 3, None, 0.1, "stop", "m")
    cfg = parse_config({"id": "m", "backend": "replay", "options": {"path": "x"}}, "m")
    backend = Replies(cfg)
    choice = choose_action(ModelCaller(backend), req, [], {}, {}, DecideConfig("option",
                                                                                "compact"))
    assert choice.option == moves[-1]
    assert short(moves[-1]) in backend.asked[0].options
    assert moves[-1] not in backend.asked[0].options


def test_short_names_give_way_to_a_thing_whose_id_is_one():
    from cogagent.knowledge.environment import EnvironmentKnowledge, ObjectKnowledge

    k = EnvironmentKnowledge()
    for oid in ("Apple_0123abcd", "Apple_1"):
        k.objects[oid] = ObjectKnowledge(oid, "Apple", None)
    assert ShortIds(k)("pick up Apple_0123abcd") == "pick up Apple_0123abcd"
    del k.objects["Apple_1"]
    assert ShortIds(k)("pick up Apple_0123abcd") == "pick up Apple_1"


def test_the_listed_prompt_lists_filled_options_of_what_it_shows(items):
    """`listed`: the compact view with the legal options filled in instead of their
    kinds; only those whose ids the view shows (a thing, where it lies, a receptacle)
    and whose types the task names, done and quit always. The reply is one of those
    listed (the grammar offers no other), read back to its real ids."""
    from cogagent.learn.views import namer

    seen = 0
    for it in items[::7]:
        req = item_request(it)
        legal = build_options(req, {}).legal
        name = namer(req, "listed")
        text = messages_for(req, [], build_options(req, {}), {}, "listed", name)[-1].content
        view, options = text.split("\nOptions:\n")
        options = options.split("\nBlacklisted")[0]
        lines = [x[3:] for x in options.splitlines() if x.startswith(" * ")]
        short_legal = {name(o): o for o in legal}
        assert lines and all(x in short_legal for x in lines)  # filled, and legal
        assert DONE in lines and QUIT in lines and "<" not in options.split("\nReply")[0]
        for x in lines:  # every (short) id an option names is in the view
            assert all(i in view for i in re.findall(r"\b[A-Z][A-Za-z]*_\d+\b", x))
        seen += len(legal) > len(lines)
    assert seen > 10  # most situations have legal options it leaves out

    it = next(i for i in items if i["family"] == "find")
    req = item_request(it)
    name = namer(req, "listed")
    text = messages_for(req, [], build_options(req, {}), {}, "listed", name)[-1].content
    listed = [x[3:] for x in text.split("\nOptions:\n")[1].splitlines() if x.startswith(" * ")]
    left_out = [o for o in build_options(req, {}).legal if name(o) not in listed]
    assert left_out and listed

    class Replies(Backend):  # the grammar offers what the prompt lists, nothing else
        def generate_once(self, messages, constraint, params):
            assert sorted(constraint.options) == sorted(listed)
            return Completion(listed[-1], 10, 3, None, 0.1, "stop", "m")
    backend = Replies(parse_config({"id": "m", "backend": "replay",
                                    "options": {"path": "x"}}, "m"))
    choice = choose_action(ModelCaller(backend), req, [], {}, {},
                           DecideConfig("option", "listed"))
    assert name(choice.option) == listed[-1] and choice.option in build_options(req, {}).legal


GOALS = {"explore a/an <receptacle>": "IF explored(<receptacle>)",
         "find a/an <object>": "IF is_a(<o>, <object>)\nAND in_gripper_or_view(<o>)"}
"""Goal conditions as a model might state them (the agent's own goal rules)."""


def goal_learner(goals: dict[str, str] = GOALS):
    """A GoalLearner holding `goals` as accepted goal rules, as a bootstrap would."""
    from types import SimpleNamespace

    from cogagent.knowledge.world import WorldKnowledge
    from cogagent.learn.ending import FamilyGoal, GoalLearner, goal_rule
    from cogagent.productions.memory import ProceduralMemory

    memory = ProceduralMemory()
    call = SimpleNamespace(backend=SimpleNamespace(can_score=False))
    learner = GoalLearner(call, memory, WorldKnowledge(), {}, {})
    for family, condition in goals.items():
        rule = goal_rule(condition, family, family.split()[0] + "_goal")
        rule.provenance = {"source": "goal"}  # as GoalLearner._accept adds it
        memory.add(rule)
        learner.goals[family] = FamilyGoal(condition, [rule.name])
    return learner


def test_the_listed_prompt_leaves_out_subtasks_the_agents_goal_rules_call_achieved(items):
    """A subtask whose goal, by the agent's own goal rules, holds already is legal but
    would end at once: `listed` does not list it and the grammar does not offer it, and
    no item of the set accepts one. Without goal rules (no model has stated a goal)
    nothing is left out as achieved: the prompt knows no goal the agent does not."""
    from cogagent.learn.views import achieved_already, namer

    achieved = goal_learner().achieved
    kinds, unfiltered = set(), 0
    for it in items:
        req = item_request(it)
        legal = build_options(req, {}).legal
        assert not any(achieved_already(a, req.situation, achieved)
                       for a in it["acceptable"])
        name = namer(req, "listed")
        text = messages_for(req, [], build_options(req, {}), {}, "listed", name,
                            achieved)[-1].content
        bare = messages_for(req, [], build_options(req, {}), {}, "listed", name)[-1].content
        for o in legal:
            assert not achieved_already(o, req.situation, None)
            if achieved_already(o, req.situation, achieved):
                assert f" * {name(o)}\n" not in text
                kinds.add(o.split(" a/an ")[0])
                unfiltered += f" * {name(o)}\n" in bare
    assert kinds == {"attend to subtask: explore", "attend to subtask: find"}
    assert unfiltered > 10
    it = next(i for i in items if i["family"] == "find" and any(
        achieved_already(o, item_request(i).situation, achieved)
        for o in build_options(item_request(i), {}).legal))
    req = item_request(it)
    done_already = [o for o in build_options(req, {}).legal
                    if achieved_already(o, req.situation, achieved)]

    class Replies(Backend):  # the grammar of a listed prompt does not offer them either
        def generate_once(self, messages, constraint, params):
            offered = set(constraint.options)
            name = namer(req, "listed")
            assert offered and not offered & {name(o) for o in done_already}
            return Completion(sorted(offered)[0], 10, 3, None, 0.1, "stop", "m")
    backend = Replies(parse_config({"id": "m", "backend": "replay",
                                    "options": {"path": "x"}}, "m"))
    for prompt in ("listed", "examples"):
        choice = choose_action(ModelCaller(backend), req, [], {}, {},
                               DecideConfig("option", prompt), achieved=achieved)
        assert choice.option not in done_already
    it = next(i for i in items if i["family"] == "find" and i["history"])
    situation = item_request(it).situation
    env = situation.env
    explored = next(r for r in env.receptacles.values() if r.explored)
    unexplored = next(r for r in env.receptacles.values() if not r.explored)
    assert achieved(f"explore a/an {explored.id}", situation)
    assert not achieved(f"explore a/an {unexplored.id}", situation)
    seen = next(o for o in env.objects.values() if o.visible)
    assert achieved(f"find a/an {seen.type.lower()}", situation)
    assert not achieved("find a/an unicorn", situation)
    assert not achieved("slice a/an apple", situation)  # a family with no goal rule
    assert not achieved_already(f"motor action: move to {explored.id}", situation, achieved)


def _listed(req):
    from cogagent.learn.views import namer

    name = namer(req, "listed")
    text = messages_for(req, [], build_options(req, {}), {}, "listed", name)[-1].content
    options = text.split("\nOptions:\n")[1].split("\n\n")[0]
    return text, name, [x[3:] for x in options.splitlines() if x.startswith(" * ")]


def test_the_listed_options_begin_with_what_the_current_task_is_about(items):
    """A small model favours the first lines (Qwen moved to the first receptacle listed
    on half the explore steps it got wrong): the listed options acting on the current
    task's receptacle or things come first, then those on the stack's other tasks'."""
    from cogagent.sim.catalog import normalize_type
    from cogagent.sim.families import task_family

    checked = 0
    for it in items:
        top = it["stack"][-1]
        if not top.startswith("explore a/an ") or len(it["stack"]) < 2:
            continue
        req = item_request(it)
        _, name, lines = _listed(req)
        target = name(top.split()[-1])
        about = [x for x in lines if re.search(rf"\b{target}\b", x)]
        assert lines[:len(about)] == about
        outer = {w.replace(" ", "") for t in it["stack"][:-1]
                 for w in re.findall(r"a/an ([\w ]+?)(?= in/on |$)", t)
                 + list(task_family(t).tools)}  # named, or used (slicing's knife)
        rest = lines[len(about):]
        read = {name(o): o for o in build_options(req, {}).legal}
        env = req.situation.env
        firsts = [bool(outer & {normalize_type(t) for v in option_kind(read[x], req)[1]
                                for t in (v, getattr(env.objects.get(v) or env.receptacles
                                                     .get(v), "type", v))}) for x in rest]
        assert firsts == sorted(firsts, reverse=True)  # the stack's others' next
        checked += bool(about) and any(firsts) and not all(firsts)
    assert checked > 10

    gets = 0  # what the task must get hold of first: slicing's knife, placing's thing
    for it in items:
        top = it["stack"][-1]
        if not top.startswith(("slice a/an ", "pick and place a/an ")):
            continue
        req = item_request(it)
        env = req.situation.env
        _, name, lines = _listed(req)
        kind = "knife" if top.startswith("slice") else normalize_type(
            top.split(" a/an ")[1].split(" in/on")[0])
        loose = [o for o in env.objects.values() if normalize_type(o.type) == kind
                 and o.location != "RobotGripper"]
        if not loose or env.gripper:
            continue
        marks = {name(o.id) for o in loose} | {name(o.location) for o in loose
                                                if not o.visible}
        assert set(lines[0].split()) & marks, (top, lines[:3])
        gets += 1
    assert gets > 10


def test_clearing_lists_the_things_on_the_countertops_and_where_most_things_go(items):
    """Clearing names no type: its things are those on the countertops (in the view's
    Things, their options first), and a pick-and-place subtask may name the type most
    receptacles known are of, but the countertops (the cabinets; the reference puts
    things there, and the listed view had shown only the types of the receptacles
    nearby)."""
    from collections import Counter

    from cogagent.sim.catalog import normalize_type

    seen = 0
    for it in items:
        if it["stack"] != ["clear the countertops"]:
            continue
        req = item_request(it)
        env = req.situation.env
        text, name, lines = _listed(req)
        things_view = text.split("\nThings:\n")[1].split("\n\n")[0]
        on_tops = [o for o in env.objects.values() if o.location in env.receptacles
                   and normalize_type(env.receptacles[o.location].type) == "countertop"]
        if not on_tops:
            continue
        assert sum(f" * {name(o.id)} " in things_view for o in on_tops) \
            == min(len(on_tops), 4)
        most = Counter(normalize_type(r.type) for r in env.receptacles.values()
                       if normalize_type(r.type) != "countertop").most_common(1)[0][0]
        placed = [x for x in lines if x.startswith(SUBTASK_PREFIX + "pick and place")
                  and x.endswith(f" a/an {most}")]
        assert placed
        about = {name(o.id) for o in on_tops} | {o.type.lower() for o in on_tops}
        first = [i for i, x in enumerate(lines) if set(x.split()) & about]
        others = [i for i, x in enumerate(lines) if x.startswith("motor action: ")
                  and not set(x.split()) & about]
        assert first[0] == 0 and max(first) < min(others, default=len(lines))
        seen += any(a in it["acceptable"] for a in
                    [o for o in build_options(req, {}).legal if name(o) in placed])
    assert seen > 10


def test_decide_names_no_task_family():
    """The ways of asking, their views and ids treat every family alike: no family's
    name, pattern or tool is a string in their code (docstrings aside), so a new family
    gets the same prompts with no code."""
    from cogagent.learn import conversation, decide, ids, views
    from cogagent.sim.families import TASK_FAMILIES

    words = {w for f in TASK_FAMILIES for w in (f.name, *f.tools, f.pattern.split()[0])}
    words = (words | {"explore", "find", "slice", "clear", "pick", "knife", "countertop"}
             ) - {"place"}  # "place unknown" is where a thing is; "pick" names placing
    for module in (conversation, decide, ids, views):
        assert said_in(module, words) == [], module.__name__


def said_in(module, words: set[str]) -> list[tuple[int, str]]:
    """The strings of `module`'s code (not its docstrings) that say one of `words`."""
    import ast

    tree = ast.parse(Path(module.__file__).read_text())
    docstrings = {id(n.body[0].value) for n in ast.walk(tree)
                  if isinstance(n, (ast.Module, ast.FunctionDef, ast.ClassDef))
                  and n.body and isinstance(n.body[0], ast.Expr)
                  and isinstance(n.body[0].value, ast.Constant)}
    docstrings |= {id(n.value) for n in ast.walk(tree) if isinstance(n, ast.Expr)
                   and isinstance(n.value, ast.Constant)}  # attribute docstrings
    said = [(n.lineno, n.value) for n in ast.walk(tree) if isinstance(n, ast.Constant)
            and isinstance(n.value, str) and id(n) not in docstrings
            and set(re.findall(r"[a-z]+", n.value.lower())) & words]
    return said


def test_the_examples_prompt_is_the_listed_one_after_its_familys_worked_examples(
        items, tmp_path):
    """`examples`: the worked examples of the current task's family are earlier turns, the
    same in every decision of that family (so they stay in the cached prefix), each a
    listed view answered by the option the hand-written rules fired there; they are what
    benchmarks/make_examples.py makes from the home kitchen (the reference policy's
    answers, not a model's; no scene of the decision set), and the situation's own
    message is the listed prompt's."""
    import sys

    from cogagent.learn.decision_set import short_family
    from cogagent.learn.views import examples

    sys.path.insert(0, str(DECISION_SET.parents[1]))
    import make_examples

    shipped = examples()
    assert sorted(shipped) == sorted(make_examples.FAMILIES)
    for family, pairs in shipped.items():
        assert len(pairs) == make_examples.STEPS_PER_FAMILY + 1
        assert [a for _, a in pairs][-1] == DONE and DONE not in [a for _, a in pairs][:-1]
        for situation, answer in pairs:
            assert f" * {answer}\n" in situation
            task = situation.split("\n")[0].removeprefix("Task: ").split(" (")[0]
            assert short_family(task) == family
    assert make_examples.SCENE not in {i["scene"] for i in items}
    out = tmp_path / "examples.txt"
    assert make_examples.main(["--out", str(out)]) == 0
    shipped_file = Path(__file__).resolve().parents[1] / "prompts" / "decide_examples.txt"
    assert out.read_text(encoding="utf-8") == shipped_file.read_text(encoding="utf-8")
    for family in ("find", "slice"):
        it = next(i for i in items if short_family(i["task"]) == family)
        req = item_request(it)
        opts = build_options(req, {})
        msgs = messages_for(req, [], opts, {}, "examples")
        listed = messages_for(req, [], opts, {}, "listed")
        assert msgs[0] == listed[0] and msgs[-1] == listed[-1]
        turns = msgs[1:-1]
        assert [m.role for m in turns] == ["user", "assistant"] * len(shipped[family])
        assert [(u.content, a.content) for u, a in zip(turns[::2], turns[1::2], strict=True)] == \
            list(shipped[family])


def test_the_examples_answering_done_are_left_out_where_done_is_not_legal(items):
    """Asked without done and quit (the learner's steps once goal rules end tasks), the
    examples prompt shows no example answering them, and no done or quit among the
    examples' options: an example would teach an answer the grammar then refuses."""
    import dataclasses

    from cogagent.learn.decision_set import short_family
    from cogagent.learn.views import examples

    it = next(i for i in items if DONE not in i["acceptable"])
    req = item_request(it)
    steps = dataclasses.replace(req, options=[o for o in req.options if o not in (DONE, QUIT)])
    turns = messages_for(steps, [], build_options(steps, {}), {}, "examples")[1:-1]
    answers = [m.content for m in turns if m.role == "assistant"]
    assert DONE not in answers and QUIT not in answers
    assert answers == [a for _, a in examples()[short_family(it["task"])]
                       if a not in (DONE, QUIT)] and answers
    assert not any(f" * {e}\n" in m.content for m in turns for e in (DONE, QUIT))
    full = [m.content for m in messages_for(req, [], build_options(req, {}), {}, "examples")
            if m.role == "assistant"]
    assert DONE in full


def test_the_listed_view_leaves_out_what_the_task_neither_names_nor_uses(items):
    """No motor action on a thing of a type the stack neither names nor uses, but for
    putting down what the gripper holds; and no carrying the task's thing to a place of
    a type it does not name, but where its tool needs the hand (the cilantro put down to
    pick up the knife)."""
    from cogagent.sim.catalog import normalize_type
    from cogagent.sim.families import task_family, task_variables

    carried = freed = unrelated = 0
    for it in items:
        req = item_request(it)
        env = req.situation.env
        options = build_options(req, {})
        listing = prompt_view(req, [], options, {}, "examples")[1]
        top = it["stack"][-1]
        fam = task_family(top)
        if fam is None or fam.name not in ("place", "slice"):
            continue
        named = {normalize_type(v) for v in task_variables(top, fam.pattern).values()}
        used = {normalize_type(x) for t in it["stack"] if (f := task_family(t)) is not None
                for x in (*task_variables(t, f.pattern).values(), *f.tools)}  # the stack's
        picks = [o for o in options.legal if o.startswith(f"{MOTOR_PREFIX}pick up ")
                 and normalize_type(env.objects[o.split()[-1]].type) not in used]
        assert not set(picks) & set(listing), it["id"]
        unrelated += bool(picks)
        if not env.gripper or normalize_type(env.objects[env.gripper].type) not in named:
            continue
        things = {**env.objects, **env.receptacles}
        elsewhere = {o for o in options.legal if o.startswith(f"{MOTOR_PREFIX}put ")
                     and normalize_type(things[o.split()[-1]].type) not in used}
        if fam.name == "place":
            assert not elsewhere & set(listing), it["id"]
            carried += bool(elsewhere)
        else:  # the knife needs the hand
            freed += bool(elsewhere & set(listing))
    assert carried > 3 and freed >= 1 and unrelated > 3


def test_the_listed_view_puts_finding_what_the_task_must_get_and_has_not_seen_first(items):
    """Where nothing of a type the current task must get (its tool, else what it carries)
    has been seen, finding it is listed before every move: Qwen, putting away bread it
    had not found, moved between the cabinets; and the tool before the thing it is used
    on (finding the lettuce first, Qwen picked it up instead of fetching the knife)."""
    from cogagent.sim.catalog import normalize_type
    from cogagent.sim.families import task_family, task_variables

    seen_first = {"place": 0, "slice": 0}
    for it in items:
        req = item_request(it)
        env = req.situation.env
        top = it["stack"][-1]
        fam = task_family(top)
        if fam is None or fam.name not in seen_first:
            continue
        listing = prompt_view(req, [], build_options(req, {}), {}, "examples")[1]
        places = {normalize_type(r.type) for r in env.receptacles.values()}
        known = {normalize_type(o.type) for o in env.objects.values()}
        tools = {normalize_type(t) for t in fam.tools} - places
        must = tools or {normalize_type(v) for v in task_variables(top, fam.pattern).values()}
        for t in sorted(must - places - known):
            find = f"{SUBTASK_PREFIX}find a/an {t}"
            if find not in listing:
                continue
            moves = [i for i, o in enumerate(listing) if o.startswith(MOTOR_PREFIX)]
            assert all(listing.index(find) < i for i in moves), (it["id"], listing)
            others = [i for i, o in enumerate(listing) if o.startswith(
                f"{SUBTASK_PREFIX}find a/an ") and o != find]
            assert all(listing.index(find) < i for i in others), (it["id"], listing)
            seen_first[fam.name] += bool(moves)
    assert seen_first["place"] >= 1 and seen_first["slice"] >= 3, seen_first
