"""The episode as one growing conversation (learn.conversation, `[decide] conversation`):
what a later decision sends (the last exchange, the reply, what changed and the options
now), when the conversation starts again (a new episode, a full context, another head),
that the chat formats keep the earlier turns byte for byte so a local backend reads only
the delta, that a conversation replays, and that the recordings made without it keep
their keys."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from cogagent.backends import Message, TokenLedger, get_config, replay_backend
from cogagent.backends.chat import render, render_gemma
from cogagent.backends.config import ModelConfig, parse_config
from cogagent.backends.local import LocalBackend
from cogagent.backends.replay import RecordingBackend
from scripted import ScriptedBackend

from cogagent.engine.episode import run_episode
from cogagent.learn.caller import ModelCaller
from cogagent.learn.conversation import MARGIN, estimate_tokens
from cogagent.learn.decide import OPTION_REPLY_TOKENS, DecideConfig
from cogagent.learn.deciders import ModelDecider
from cogagent.learn.ids import HASHED_ID, ShortIds
from cogagent.learn.sources import ActionOnlySource, LearningSource
from cogagent.productions.memory import ProceduralMemory, ruleset_path
from cogagent.sim.kitchen import KitchenSim

CHAT = Path(__file__).resolve().parent / "data" / "chat"
TASK = "find a/an apple"
WAY = {"way": "option", "prompt": "examples"}
TALK = {**WAY, "conversation": True}


def config(decide: dict, context_length: int = 16384) -> ModelConfig:
    return ModelConfig(id="scripted", backend="scripted", source="test", decide=decide,
                       context_length=context_length)


def wander(asked: list):
    """Replies that walk the kitchen: the n-th reply moves to the n-th receptacle offered
    (round the list), else takes the first option; each (options, reply) kept in `asked`."""
    def reply(c) -> str:
        moves = [o for o in c.options if "move to" in o]
        got = moves[len(asked) % len(moves)] if moves else c.options[0]
        asked.append((list(c.options), got))
        return got
    return reply


def episode(decide: dict, *, steps: int = 10, context_length: int = 16384, source=None,
            backend=None, asked=None):
    """One action-only episode of TASK in the testing kitchen; the backend and source."""
    asked = [] if asked is None else asked
    backend = backend or ScriptedBackend([wander(asked)] * 200,
                                         config=config(decide, context_length))
    source = source or ActionOnlySource(ModelCaller(backend, TokenLedger()))
    result = run_episode(KitchenSim(), "test_kitchen", TASK, ProceduralMemory(),
                         source=source, max_steps=steps)
    return result, backend, source


def is_full(messages: list[Message]) -> bool:
    return messages[-1].role == "user" and messages[-1].content.startswith("Task: ")


def test_each_later_decision_appends_the_reply_and_what_changed():
    asked: list = []
    result, backend, source = episode(TALK, asked=asked)
    sent = backend.prompts
    assert len(sent) == result.steps == 10 and source.conversation.starts == 1
    assert is_full(sent[0])
    for i in range(1, len(sent)):
        before, now = sent[i - 1], sent[i]
        assert now[:len(before)] == before and len(now) == len(before) + 2
        assert now[len(before)] == Message("assistant", asked[i - 1][1])
        delta = now[-1].content
        assert delta.startswith("Since the last decision:\n * motor action: move to ")
        assert "(ok)" in delta and "its gripper holds nothing" in delta
        options = delta.split("\nOptions:\n", 1)[1].split("\n\n", 1)[0]
        assert options.splitlines() == [f" * {o}" for o in asked[i][0]]  # what it may say
        assert HASHED_ID.search(delta) is None  # short names, as the full view's
    # what came into view is said where it came (the walk sees the apple on the table)
    assert any("Now in view:\n * Apple_" in m[-1].content for m in sent[1:])
    # the same options as the full prompts list, so the same walk
    off, _, _ = episode(WAY)
    assert [r.action for r in off.trace] == [r.action for r in result.trace]


def test_the_conversation_restarts_before_the_context_is_full():
    _, backend, _ = episode(TALK, steps=3)
    full = estimate_tokens(backend.prompts[0])
    delta = estimate_tokens(backend.prompts[1]) - full
    room = full + OPTION_REPLY_TOKENS + MARGIN + 2 * delta  # about two deltas more
    result, backend, source = episode(TALK, steps=12, context_length=room)
    sent = backend.prompts
    starts = [i for i, m in enumerate(sent) if is_full(m)]
    assert len(starts) == source.conversation.starts >= 3 and starts[0] == 0
    for i, m in enumerate(sent):
        assert estimate_tokens(m) <= room - OPTION_REPLY_TOKENS - MARGIN or i in starts
        if i in starts and i:  # a restart sends the full situation after the same head
            assert m[:-1] == sent[0][:-1] and len(m) == len(sent[0])


def test_a_new_episode_starts_a_new_conversation():
    _, backend, source = episode(TALK, steps=4)
    n = len(backend.prompts)
    episode(TALK, steps=3, source=source, backend=backend)
    second = backend.prompts[n:]
    assert is_full(second[0]) and len(second[0]) == len(backend.prompts[0])
    assert [is_full(m) for m in second] == [True, False, False]
    assert source.conversation.starts == 2


def test_each_head_has_its_own_and_it_starts_again_where_a_name_changes_or_a_reply_broke():
    requests = []

    class Keep(ActionOnlySource):
        def __call__(self, request):
            requests.append(request)
            return super().__call__(request)

    backend = ScriptedBackend([wander([])] * 20, config=config(TALK))
    source = Keep(ModelCaller(backend, TokenLedger()))
    episode(TALK, steps=3, source=source, backend=backend)
    talk, request = source.conversation, requests[-1]
    name = ShortIds(request.situation.env)

    def ask(messages):
        got = talk.messages(request, messages, [], name, {}, 10**6)
        talk.answered([*got, Message("assistant", "x")])
        return got

    full = [*backend.prompts[0][:-1], Message("user", "the situation")]
    other = [Message("system", "another system prompt"), full[-1]]
    assert ask(full) != full  # the same head: it goes on
    assert ask(other) == other  # another head: its own conversation starts
    assert ask(full) != full  # and the first head's goes on after it
    ident = next(iter(talk.seen.names))
    talk.seen = dataclasses.replace(talk.seen, names={ident: "Thing_99"})
    assert ask(full) == full  # a short name that came to mean another thing
    assert ask(full) != full
    assert ask(other) != other  # the other head's was parked, not lost
    talk.answered(None)  # a reply that broke its format
    assert ask(full) == full


def test_a_model_decider_says_the_rules_steps_and_the_task_stack_in_its_delta():
    """In the learner the rules take the steps they can and the model is asked the rest:
    its delta says what the rules did and where the task stack went meanwhile (on the
    listed prompt, whose head, the system prompt, every family shares)."""
    memory = ProceduralMemory.load(ruleset_path("handwritten"))
    memory.path = None
    for rule in ("find_move_to_known", "find_done", "find_explore_nearest", "find_quit",
                 "explore_done"):
        memory.remove(rule)

    def explore(c) -> str:
        return next((o for o in c.options if o.startswith("attend to subtask: explore")),
                    next((o for o in c.options if o.endswith("'done'")), c.options[0]))

    backend = ScriptedBackend([explore] * 200, config=config({**TALK, "prompt": "listed"}))
    call = ModelCaller(backend, TokenLedger())
    decider = ModelDecider(call, memory.families(), descriptions={})
    run_episode(KitchenSim(), "test_kitchen", TASK, memory,
                source=LearningSource(decider, call=call), max_steps=12)
    deltas = [m[-1].content.split("\nOptions:")[0] for m in backend.prompts[1:]]
    assert deltas and not any(is_full(m) for m in backend.prompts[1:])
    assert any("\n * motor action: move to " in d and "\n\nTask: explore a/an " in d
               and "Task stack: find a/an apple > explore a/an " in d for d in deltas)


def test_the_conversation_is_turned_on_by_config_and_by_decide():
    assert DecideConfig.parse(TALK) == DecideConfig("option", "examples", "mean", True)
    assert DecideConfig.parse(WAY, "option:examples:conversation").conversation
    assert DecideConfig.parse(WAY, "option:conversation").prompt == "examples"
    assert not DecideConfig.parse(TALK, "option:examples").conversation  # --decide says
    way = DecideConfig.parse({}, "score:mean:listed:conversation")
    assert way.label() == "score:mean:listed:conversation"
    assert DecideConfig.parse({}, way.label()) == way
    assert DecideConfig.parse(way.table()) == way
    assert DecideConfig.parse(WAY).table() == {**WAY, "normalise": "mean"}  # as before
    for ignored in ("sections:conversation", "option:compact:conversation",
                    "option:paper:conversation", "score:yesno:examples:conversation"):
        with pytest.raises(ValueError, match="conversation is for the listed prompts"):
            DecideConfig.parse({}, ignored)
    with pytest.raises(ValueError, match="true or false"):
        DecideConfig.parse({**WAY, "conversation": "yes"})
    cfg = parse_config({"id": "m", "backend": "replay", "options": {"path": "x"},
                        "decide": TALK}, "m.toml")
    assert DecideConfig.parse(cfg.decide).conversation


def test_a_conversation_replays_and_leaves_the_keys_of_full_prompts_alone(tmp_path):
    keys = {}
    for label, decide in (("off", WAY), ("on", TALK)):
        path = tmp_path / f"{label}.jsonl"
        inner = ScriptedBackend([wander([])] * 200, config=config(decide))
        recorded, _, _ = episode(decide, backend=RecordingBackend(inner, path))
        replayed, _, _ = episode(decide, backend=replay_backend(path, "scripted", decide,
                                                                 16384))
        assert [r.action for r in replayed.trace] == [r.action for r in recorded.trace]
        keys[label] = [line.split('"', 4)[3] for line in path.read_text().splitlines()]
    assert keys["on"][0] == keys["off"][0]  # the first decision sends what it sent before
    assert not set(keys["on"][1:]) & set(keys["off"])
    with pytest.raises(Exception, match="replay miss"):  # asked as it was not recorded
        episode(TALK, backend=replay_backend(tmp_path / "off.jsonl", "scripted", TALK, 16384))
    with pytest.raises(Exception, match="replay miss"):  # it restarts where it did not
        episode(TALK, backend=replay_backend(tmp_path / "on.jsonl", "scripted", TALK, 4500))
    assert replay_backend(tmp_path / "on.jsonl", "qwen2.5-coder-1.5b").config.context_length \
        == get_config("qwen2.5-coder-1.5b").context_length


# ------------------------------------------------------------ the backends' prefix
TURNS = [Message("system", "You decide."), Message("user", "Task: find a/an apple"),
         Message("assistant", "motor action: move to Fridge_1"),
         Message("user", "Since the last decision:\n * motor action: move to Fridge_1 (ok)")]


@pytest.mark.parametrize("chat_format,weights", [
    ("chatml", ""), ("gemma", ""), ("template", "qwen2.5-coder-1.5b"),
    ("template", "smollm2-135m")])
def test_a_turn_appended_leaves_the_earlier_prompt_byte_for_byte(chat_format, weights):
    """The rendered prompt of a conversation is the last prompt, then the reply and the
    new turn: the earlier tokens are the same, and the prefix cache keeps them. The
    templates the shipped weights carry are checked as they are (tests/data/chat)."""
    template = (CHAT / f"{weights}.jinja").read_text(encoding="utf-8") if weights else None
    before = render(chat_format, TURNS[:2], template, "m")
    after = render(chat_format, TURNS, template, "m")
    assert after.startswith(before)
    assert after[len(before):].startswith(TURNS[2].content)
    assert render_gemma(TURNS).count("You decide.") == 1


class CharBackend(LocalBackend):
    """A local backend of one token a byte whose model replies the constraint's first
    option: the KV prefix cache as llama.cpp's and transformers' keep it."""

    name = "chars"

    def __init__(self, config):
        super().__init__(config)
        self.n_vocab, self.eos, self.ids, self.reply, self.start = 257, {256}, [], b"", 0
        self.then = ord("m")
        """The token after the reply: "m" where it scores (a motor action's first)."""

    def generate_once(self, messages, constraint, params):
        self.reply, self.then = constraint.options[0].encode(), 256
        return super().generate_once(messages, constraint, params)

    def encode(self, text):
        self.start = len(text.encode())
        return list(text.encode())

    def decode(self, tokens):
        return bytes(tokens).decode()

    def _eval(self, tokens):
        self.ids += tokens
        k = len(self.ids) - self.start
        z = np.zeros(self.n_vocab)
        z[self.reply[k] if 0 <= k < len(self.reply) else self.then] = 100.0
        return z

    def _cached_ids(self):
        return self.ids

    def _keep(self, n):
        del self.ids[n:]
        return n

    def _rest_logits(self, common, tokens):
        del self.ids[common:]
        return np.zeros((len(tokens), self.n_vocab))

    def _llg_tokenizer(self):
        raise AssertionError("validated only")


@pytest.mark.parametrize("way", ["option", "score"])
def test_a_local_backend_reads_only_the_delta_of_a_conversation(way):
    """New (uncached) prompt tokens, conversation against full prompts: in the
    conversation each call after the first reads no more than its delta's turn (the
    last prompt and the reply are in the cache), asked by score as well (the situation's
    prefix is evaluated once for its candidates, and the next decision's prompt begins
    with it, but for the chosen option's turn); asked by option it reads fewer in all
    than full prompts."""
    new, calls = {}, {}
    for decide in ({**WAY, "way": way, "normalise": "sum"},
                   {**TALK, "way": way, "normalise": "sum"}):
        cfg = ModelConfig(id="chars", backend="scripted", source="test", decide=decide,
                          chat_format="chatml", context_length=60000,
                          options={"constraint_engine": "none"})
        call = ModelCaller(CharBackend(cfg), TokenLedger())
        episode(decide, steps=6, source=ActionOnlySource(call))
        talk = "conversation" in decide
        new[talk] = [e.prompt_tokens - e.cached_tokens for e in call.ledger.entries]
        calls[talk] = call.log.exchanges
    assert len(new[True]) == len(calls[True]) >= 6
    # scored, the cache ends at the last candidate, so the chosen option's turn is read
    # again before the delta (and the kept prefix of full prompts saves about as much)
    slack = 64 if way == "option" else 256
    for fresh, asked in zip(new[True][1:], calls[True][1:], strict=True):
        assert fresh <= len(asked["messages"][-1]["content"].encode()) + slack
    if way == "option":
        assert sum(new[True]) < sum(new[False])


def test_the_benchmark_runs_both_modes_on_the_same_episodes_without_weights(tmp_path):
    import json
    import subprocess
    import sys

    bench = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_conversation.py"
    out = tmp_path / "r.json"
    p = subprocess.run([sys.executable, str(bench), "--models", "baseline-first",
                        "--episodes", "2", "--max-steps", "6", "--ending", "model",
                        "--json", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "| baseline-first | option:examples:conversation | " in p.stdout
    r = json.loads(out.read_text())["results"][0]
    full, talk = r["full"]["summary"], r["conversation"]["summary"]
    assert full["decisions"] == talk["decisions"] == full["starts"] == 12
    assert r["unkept"]["summary"]["decisions"] == 12  # the same episodes, no kept states
    assert "| baseline-first | option:examples (no kept states) | " in p.stdout
    assert talk["starts"] == 2  # one full prompt an episode
    assert talk["new_chars_median_later"] < full["new_chars_median_later"]
    # the learner's ending (the baseline's own goal rules): subtasks of other families
    # bring other worked examples, so the conversation starts again more often, never
    # more often than the full mode sends full prompts
    p = subprocess.run([sys.executable, str(bench), "--models", "baseline-first",
                        "--episodes", "1", "--max-steps", "6", "--json", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    r = json.loads(out.read_text())["results"][0]
    full, talk = r["full"]["summary"], r["conversation"]["summary"]
    assert full["decisions"] == full["starts"] == 6
    assert 1 <= talk["starts"] <= talk["decisions"] == 6
