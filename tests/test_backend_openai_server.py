"""The `openai` backend against a real OpenAI-compatible server on loopback: llama-cpp-python's
own server (through `cogagent.backends.llama_server`, AMX buffers off) serving the SmolLM2
GGUF, spoken to through the official SDK. One server for the module, killed at the end."""

from __future__ import annotations

import contextlib
import importlib.util
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cogagent.backends import (
    BackendError,
    BackendTimeout,
    BackendUnavailable,
    Choice,
    ConstraintViolation,
    GenerationParams,
    Message,
    SectionReply,
    availability,
    get_config,
    load_backend,
)
from cogagent.backends.config import parse_config, resolve_weights

_MISSING = [m for m in ("openai", "llama_cpp", "uvicorn", "fastapi", "sse_starlette")
            if importlib.util.find_spec(m) is None]
pytestmark = [
    pytest.mark.model,
    pytest.mark.skipif(bool(_MISSING), reason=f"needs {_MISSING}: "
                       f"pip install 'cogagent[openai,server]'"),
]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def server_config(port: int, chat_format: str = "template", **options) -> object:
    """Like models/local-server.toml, on `port`."""
    opts = {"base_url": f"http://127.0.0.1:{port}/v1", "model": "local", "api_key": "none",
            "structured": "grammar", "local": True, "check_model": True, "timeout": 60.0,
            "max_retries": 0}
    opts.update(options)
    return parse_config({"id": "test-server", "backend": "openai", "context_length": 2048,
                         "chat_format": chat_format,
                         "generation": {"temperature": 0.0, "seed": 0, "max_tokens": 128},
                         "options": opts}, "test_backend_openai_server")


@contextlib.contextmanager
def serving(log_dir: Path, *extra: str):
    """llama-cpp-python's server on a free loopback port, serving SmolLM2 as "local"."""
    gguf = resolve_weights(get_config("smollm2-135m"))
    port = free_port()
    log = log_dir / "server.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "cogagent.backends.llama_server", "--model", str(gguf),
             "--model_alias", "local", "--port", str(port), "--n_threads", "2",
             "--n_ctx", "2048", *extra], stdout=out, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 120
        while True:
            if proc.poll() is not None:
                pytest.fail(f"server exited with {proc.returncode}:\n{log.read_text()[-3000:]}")
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=2):
                    break
            except OSError:
                if time.monotonic() > deadline:
                    pytest.fail(f"server did not answer in 120 s:\n{log.read_text()[-3000:]}")
                time.sleep(0.3)
        yield port
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with serving(Path(tmp_path_factory.mktemp("server"))) as port:
        yield port


def test_grammar_pass_through_names_a_legal_option(server):
    cfg = server_config(server)
    assert availability(cfg)[0]
    b = load_backend(cfg)
    opts = ['motor action: put "Egg_1" on a/an <receptacle>', "special action: 'done'",
            "attend to subtask: find a/an x/y\\z"]
    c = SectionReply([("Current Task", 30), ("Option Suggestion", 1), ("Purpose", 30)],
                     "Option Suggestion", opts)
    msgs = [Message("system", "You control a kitchen robot.\n" + c.format_hint()),
            Message("user", "[Current Task] find a/an egg\n[Possible Options]\n"
                    + "\n".join(f" * {o}" for o in opts))]
    r = b.complete(msgs, c, GenerationParams(max_tokens=100, max_retries=0))
    assert r.attempts == 1 and r.parsed.option in opts, r.text
    assert r.prompt_tokens > 0 and r.completion_tokens > 0 and r.seconds > 0
    assert r.finish_reason == "stop" and r.backend == "openai"
    assert r.extra == {"served_model": "local", "structured": "grammar"}
    ch = b.complete([Message("user", "Pick one: " + "; ".join(opts))], Choice(opts),
                    GenerationParams(max_tokens=40, max_retries=0))
    assert ch.attempts == 1 and ch.parsed in opts
    # The grammar field is what does it: the same odd options, unenforced, fail validation.
    odd = Choice(["zzqx option one", "zzqx option two"])
    q = [Message("user", "Say hello.")]
    p = GenerationParams(max_tokens=20, max_retries=0)
    assert b.complete(q, odd, p).parsed in odd.options
    with pytest.raises(ConstraintViolation):
        load_backend(server_config(server, structured="none")).complete(q, odd, p)


def test_server_down_is_unavailable():
    cfg = server_config(free_port())
    ok, why = availability(cfg)
    assert not ok and "no server listening" in why
    b = load_backend(cfg)
    with pytest.raises(BackendUnavailable, match="cannot reach .*is the server running"):
        b.complete([Message("user", "hi")], None, GenerationParams(max_tokens=2))


def test_wrong_model_name(server):
    """llama-cpp-python's server answers ANY model name with the model it serves (and
    echoes the asked name back), so the backend checks /v1/models first."""
    b = load_backend(server_config(server, model="smollm2-typo"))
    with pytest.raises(BackendError, match=r"'smollm2-typo' is not served .*\['local'\]"):
        b.complete([Message("user", "hi")], None, GenerationParams(max_tokens=2))
    unchecked = load_backend(server_config(server, model="smollm2-typo", check_model=False))
    r = unchecked.complete([Message("user", "hi")], None, GenerationParams(max_tokens=2))
    assert r.extra["served_model"] == "smollm2-typo"  # what the check is there to catch


def test_timeout(server):
    b = load_backend(server_config(server, timeout=0.01))
    with pytest.raises(BackendTimeout, match=r"timed out after 0.01s"):
        b.complete([Message("user", "Tell me a long story.")], None,
                   GenerationParams(max_tokens=4))


def test_wrong_api_key_is_a_clear_401(tmp_path, server):
    """A server started with --api_key refuses another key; the error says so. (Started
    after the shared server's tests, one model process at a time.)"""
    with serving(tmp_path, "--api_key", "right-key") as port:
        b = load_backend(server_config(port, api_key="wrong-key", check_model=False))
        with pytest.raises(BackendError, match="401"):
            b.complete([Message("user", "hi")], None, GenerationParams(max_tokens=4))


def test_requests_take_turns_over_two_real_servers_and_skip_one_that_is_gone(tmp_path):
    """options.base_urls (issue 19, item 6) on two real llama.cpp servers: the requests
    alternate, and once one server is stopped its turn goes to the other."""
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    opts = ["special action: 'done'", "special action: 'quit'"]
    msgs = [Message("user", "Pick one: " + "; ".join(opts))]
    p = GenerationParams(max_tokens=20, max_retries=0)

    def served(d: Path) -> int:
        return (d / "server.log").read_text().count("POST /v1/chat/completions")

    with serving(tmp_path / "a") as port_a:
        with serving(tmp_path / "b") as port_b:
            urls = [f"http://127.0.0.1:{port}/v1" for port in (port_a, port_b)]
            b = load_backend(server_config(port_a, base_urls=urls))  # base_urls wins
            for _ in range(4):
                assert b.complete(msgs, Choice(opts), p).parsed in opts
            time.sleep(0.5)  # the access log line is written after the reply
            assert (served(tmp_path / "a"), served(tmp_path / "b")) == (2, 2)
        for _ in range(2):  # b is gone: every request, its turn too, is a's
            assert b.complete(msgs, Choice(opts), p).parsed in opts
        time.sleep(0.5)
        assert served(tmp_path / "a") == 4


def test_echo_scoring_gives_the_local_backends_log_probabilities(server):
    """options.score = "echo": the server's echo of each prompt's log-probabilities gives
    what LlamaCppBackend.score computes on the same weights, tokens shared by every
    candidate left out as there, so the goal questions and the `score` way run on it."""
    remote = load_backend(server_config(server, "chatml", score="echo"))
    assert remote.can_score
    local = load_backend(get_config("smollm2-135m"))
    msgs = [Message("system", "You control a kitchen robot."),
            Message("user", "The robot holds a knife and sees an apple. What next?")]
    assert local.render(msgs) == __import__("cogagent.backends.chat", fromlist=["x"]
                                            ).render_chatml(msgs)
    for prefix, cands in (("", ["yes", "no"]),
                          ("motor action: ", ["slice Apple_1", "open Fridge_2",
                                              "pick up Apple_1"])):
        want = local.score(msgs, prefix, cands)
        got = remote.score(msgs, prefix, cands)
        assert got.extra["shared_tokens"] == want.extra["shared_tokens"]
        assert got.prompt_tokens == want.prompt_tokens and got.backend == "openai"
        for g, w in zip(got.extra["logprobs"], want.extra["logprobs"], strict=True):
            assert g == pytest.approx(w, abs=1e-3)
    local.close()
