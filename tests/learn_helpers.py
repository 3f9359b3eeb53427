"""What the tests share: the learner's (the paper's curriculum, a kitchen situation, grammar
checkers (llguidance), scripted-model replies), the decision benchmark's sets, running the
CLI in a subprocess, an evaluation's records without their timings, and the real-model
tests' prompt. Fixtures are in conftest.py."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from cogagent.backends import Choice, GenerationParams, Message, TokenLedger
from scripted import ScriptedBackend

from cogagent.engine.agent import Agent
from cogagent.engine.tasks import TaskStack
from cogagent.learn.caller import ModelCaller
from cogagent.learn.rulegen import (
    CODE_SECTIONS,
)
from cogagent.learn.selection import (
    OPTION_SECTION,
)
from cogagent.productions.memory import ProceduralMemory, ruleset_path
from cogagent.sim.kitchen import KitchenSim

PAPER_CURRICULUM = [
    "explore a/an <receptacle>",
    "find a/an <object>",
    "pick and place a/an <object> in/on a/an <receptacle>",
    "slice a/an <object>",
    "clear the countertops",
]


FIND = "find a/an <object>"

DECISION_SETS = {split: Path(__file__).resolve().parents[1] / "benchmarks" / "data" / name
                 for split, name in (("dev", "decisions.jsonl"),
                                     ("test", "decisions_test.jsonl"))}
"""The sets benchmarks/make_decisions.py writes (data of the source checkout, not installed)."""


def cli(*args: str, stdin: str = "", timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """`python -m cogagent.cli ARGS` in a subprocess, as a user's shell runs it."""
    return subprocess.run([sys.executable, "-m", "cogagent.cli", *args], input=stdin,
                          capture_output=True, text=True, timeout=timeout)


def invoke(*args: str):
    """The CLI in this process (click's runner): its result, output and exit code."""
    from click.testing import CliRunner

    from cogagent.cli import main

    return CliRunner().invoke(main, list(args))


def error_line(output: str) -> str:
    """The one `Error:` line of a refusal (asserted to be one)."""
    lines = [x for x in output.splitlines() if x.startswith("Error:")]
    assert len(lines) == 1, output
    return lines[0]


TIMING = {"mean_seconds", "seconds"}


def untimed(x):
    """Drop wall-clock figures, the only thing allowed to differ between two runs."""
    if isinstance(x, dict):
        return {k: untimed(v) for k, v in x.items() if k not in TIMING}
    if isinstance(x, list):
        return [untimed(v) for v in x]
    return x


def records(out: Path) -> dict[str, dict]:
    """An evaluation folder's episode records, by path under it."""
    return {str(p.relative_to(out)): json.loads(p.read_text())
            for p in sorted((out / "episodes").rglob("*.json"))}


OPTION_PREFIXES = ["motor action: ", "special action: ", "attend to subtask: ", ""]
ROBOT_SYSTEM = ("You control a kitchen robot. Choose one of the possible options and reply "
                "in the required format.")


def action_prompt(opts: list[str], constraint, thing: str) -> list[Message]:
    """The system prompt with the constraint's format hint, and a task slicing `thing`."""
    return [Message("system", ROBOT_SYSTEM + "\n" + constraint.format_hint()),
            Message("user", f"[Current Task] slice a/an {thing}\n[Possible Options]\n"
                    + "\n".join(f" * {o}" for o in opts))]


def pick_best(backend, opts: list[str]):
    """A real backend asked plainly to name one of `opts` (Choice, no retry): the model
    tests' check that a constrained reply is always a legal option."""
    return backend.complete([Message("user", "Pick the best option: " + "; ".join(opts))],
                            Choice(opts), GenerationParams(max_tokens=40, max_retries=0))


def kitchen_situation(task: str = "find a/an apple", seed: int = 0):
    """The training kitchen after moving to a countertop with an apple on it: the agent
    (hand-written rules, never run, so nothing is written) and what it perceives."""
    env = KitchenSim()
    obs = env.reset("train_kitchen", seed)
    ws = env.world_state()
    apple = next(o for o, (t, _p, _s) in ws.objects.items() if t == "Apple")
    counter = ws.top(apple)
    assert ws.receptacles[counter] == "CounterTop", "the scene moved the apple"
    step = env.step(f"move to {counter}")
    assert step.success, step.error
    agent = Agent(ProceduralMemory.load(ruleset_path("handwritten")))
    agent.env_knowledge.update(obs)
    agent.env_knowledge.update(step.observation)
    agent.stack = TaskStack()
    agent.stack.push(task, agent.state())
    return env, agent, agent.situation(), apple, counter


def llg():
    return pytest.importorskip("llguidance")


def lark_compiles(text: str) -> None:
    m = llg().LLMatcher
    is_error, msgs = m.validate_grammar_with_warnings(m.grammar_from_lark(text))
    assert not is_error, msgs


def gbnf_as_lark(text: str) -> str:
    """llguidance's GBNF reader: it follows llama.cpp's syntax (a rule ends at a newline,
    every referenced rule must exist), so a malformed GBNF grammar raises here."""
    llama_cpp = pytest.importorskip("llama_cpp")
    # In llama-cpp-python 0.3.x this only stores the text (it is parsed when a model's
    # sampler is built); kept as the API the backend calls. The real parse is below.
    assert llama_cpp.LlamaGrammar.from_string(text, verbose=False) is not None
    from llguidance.gbnf_to_lark import gbnf_to_lark

    return gbnf_to_lark(text)


def gbnf_compiles(text: str) -> None:
    lark_compiles(gbnf_as_lark(text))


class _ByteTokens:
    """A 256-token byte vocabulary plus EOS: enough for llguidance to run a grammar over
    text without any model's tokenizer."""

    eos_token_id = 256
    bos_token_id = None
    tokens = [bytes([i]) for i in range(256)] + [b"<|eos|>"]
    special_token_ids = [256]

    def __call__(self, s):
        return list(s)


def accepts(lark_text: str, text: str) -> bool:
    """Whether the grammar derives exactly `text` (llguidance, byte by byte)."""
    mod = llg()
    tok = mod.LLTokenizer(mod.TokenizerWrapper(_ByteTokens()))
    m = mod.LLMatcher(tok, mod.LLMatcher.grammar_from_lark(lark_text), log_level=0)
    assert not m.is_error(), m.get_error()
    data = list(text.encode())
    return m.try_consume_tokens(data) == len(data) and m.is_accepting()


def code_reply(rule: str, sections=CODE_SECTIONS) -> str:
    body = "".join(f"[{n}]\nsomething about {n.lower()}\n" for n, _ in sections)
    return body + "[Rule]\n" + rule + "[End]"


GRAB = ('RULE grab_it\nFAMILY "find a/an <object>"\nDESCRIPTION "pick up what was found"\n'
        "IF is_a(<o>, <object>)\nAND visible(<o>)\nTHEN motor action: pick up <o>\n")


def _caller(replies):
    backend = ScriptedBackend(replies)
    return ModelCaller(backend, TokenLedger()), backend


def _free_text(sections) -> str:
    return "".join(f"[{n}]\nnote on {n.lower()}\n" for n, _ in sections) + "[End]"


def _choose(pick):
    """An action-selection reply naming pick(legal options)."""
    def reply(c) -> str:
        opt = pick(c.options)
        return "".join(f"[{n}]\n" + (f'"{opt}"' if n == OPTION_SECTION else "a note") + "\n"
                       for n, _ in c.sections) + "[End]"
    return reply


CRIT = ("[End Condition]\nthe object is in view\n[Verdicts]\nfind_done: keep\n"
        "find_quit: remove: quitting ends a task that can be done\n"
        "find_move: modify: IF it is known THEN move there\n[End]")

NAMES = ["find_done", "find_quit", "find_move"]
