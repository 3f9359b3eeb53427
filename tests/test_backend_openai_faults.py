"""The `openai` backend against a loopback server that misbehaves on purpose (issue 16):
a body that is not JSON, no choices, a 5xx, a reply dripped a byte at a time. Each is
retried like a 5xx and then reported as a BackendError naming the endpoint; the timeout
bounds the whole request."""

from __future__ import annotations

import importlib.util
import json
import time
from http.server import BaseHTTPRequestHandler

import pytest
from cogagent.backends import BackendError, BackendTimeout, Message
from cogagent.backends.config import parse_config
from loopback import OK, Answer, LoopbackServer

pytestmark = pytest.mark.skipif(importlib.util.find_spec("openai") is None,
                                reason="needs openai: pip install 'cogagent[openai]'")

BODIES = {
    "not JSON": (200, "application/json", b'{"choices": ['),
    "plain text": (200, "text/plain", b"hello there"),
    "no choices": (200, "application/json", json.dumps({**OK, "choices": []}).encode()),
    "null": (200, "application/json", b"null"),
    "HTTP 500": (500, "application/json", b'{"error": {"message": "down"}}'),
}
# /v1/completions with echo and logprobs as llama.cpp's own server answers it: the
# generated token's log-probability only, none of the prompt's (ggml-org/llama.cpp#27174).
NO_ECHO = {"id": "x", "object": "text_completion", "created": 0, "model": "m",
           "choices": [{"index": 0, "text": " yes", "finish_reason": "length",
                        "logprobs": {"tokens": [" yes"], "token_logprobs": [-0.1],
                                     "top_logprobs": [{" yes": -0.1}], "text_offset": [9]}}],
           "usage": {"prompt_tokens": 12, "completion_tokens": 1, "total_tokens": 13}}
BODIES["no echo"] = (200, "application/json", json.dumps(NO_ECHO).encode())


class FaultServer(LoopbackServer):
    """Answers every POST as `mode` says; counts the requests."""

    def answer(self, handler: BaseHTTPRequestHandler) -> Answer | None:
        if self.mode == "drip":  # a byte every 0.3 s, for up to 30 s
            handler.send_response(200)
            handler.send_header("content-type", "application/json")
            handler.send_header("content-length", "100")
            handler.end_headers()
            for _ in range(100):
                try:
                    handler.wfile.write(b" ")
                    handler.wfile.flush()
                except OSError:
                    return None
                time.sleep(0.3)
            return None
        status, ctype, body = BODIES.get(self.mode) or (
            200, "application/json", json.dumps(OK).encode())
        return status, {"content-type": ctype}, body


@pytest.fixture(scope="module")
def server():
    s = FaultServer()
    yield s
    s.close()


def backend(chat_format: str = "template", **options):
    from cogagent.backends.openai_backend import OpenAIBackend

    opts = {"model": "m", "api_key": "none", "structured": "none", "timeout": 5.0,
            "max_retries": 1, **options}
    return OpenAIBackend(parse_config({"id": "faulty", "backend": "openai",
                                       "chat_format": chat_format, "options": opts}, "test"))


MSGS = [Message("user", "hi")]


def test_a_good_reply_is_a_completion(server):
    server.mode = "ok"
    c = backend(base_url=server.url).complete(MSGS)
    assert c.text == "hello" and c.prompt_tokens == 3


@pytest.mark.parametrize("mode", [m for m in BODIES if m != "no echo"])
def test_a_malformed_reply_is_retried_then_reported(server, mode):
    server.mode, server.requests = mode, 0
    with pytest.raises(BackendError) as e:
        backend(base_url=server.url).complete(MSGS)
    assert not isinstance(e.value, BackendTimeout)
    assert server.requests == 2  # asked again once, as options.max_retries says
    assert server.url in str(e.value) and "after 2 tries" in str(e.value)


def test_the_timeout_bounds_the_whole_request(server):
    server.mode, server.requests = "drip", 0
    t0 = time.monotonic()
    with pytest.raises(BackendTimeout, match="timed out after 1.0s"):
        backend(base_url=server.url, timeout=1.0, max_retries=0).complete(MSGS)
    assert time.monotonic() - t0 < 5 and server.requests == 1


def test_errors_name_the_endpoint_set_in_the_environment(server, monkeypatch):
    monkeypatch.setenv("OPENAI_BASE_URL", server.url)
    server.mode = "no choices"
    with pytest.raises(BackendError) as e:
        backend(max_retries=0).complete(MSGS)
    assert server.url in str(e.value) and "OpenAI API" not in str(e.value)


def test_scoring_is_off_unless_the_config_says_the_server_echoes():
    from cogagent.backends import ConfigError

    assert not backend(base_url="http://127.0.0.1:9/v1").can_score
    assert backend("chatml", base_url="http://127.0.0.1:9/v1", score="echo").can_score
    with pytest.raises(BackendError, match="cannot score"):
        backend(base_url="http://127.0.0.1:9/v1").score(MSGS, "", ["yes", "no"])
    with pytest.raises(ConfigError, match="must name its chat_format"):
        backend(base_url="http://127.0.0.1:9/v1", score="echo")
    with pytest.raises(ConfigError, match=r"options.score 'logits' is not one of"):
        backend("chatml", base_url="http://127.0.0.1:9/v1", score="logits")


def test_a_server_that_does_not_echo_the_prompt_says_how_to_turn_scoring_off(server):
    server.mode, server.requests = "no echo", 0
    b = backend("chatml", base_url=server.url, score="echo", max_retries=0)
    with pytest.raises(BackendError, match=r'did not echo .* set options.score = "none"') as e:
        b.score(MSGS, "", ["yes", "no"])
    assert server.url in str(e.value) and server.requests == 1
