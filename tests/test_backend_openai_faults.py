"""The `openai` backend against a loopback server that misbehaves on purpose (issue 16):
a body that is not JSON, no choices, a 5xx, a reply dripped a byte at a time. Each is
retried like a 5xx and then reported as a BackendError naming the endpoint; the timeout
bounds the whole request."""

from __future__ import annotations

import importlib.util
import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest
from cogagent.backends import BackendError, BackendTimeout, Message
from cogagent.backends.config import parse_config

pytestmark = pytest.mark.skipif(importlib.util.find_spec("openai") is None,
                                reason="needs openai: pip install 'cogagent[openai]'")

OK = {"id": "x", "object": "chat.completion", "created": 0, "model": "m",
      "choices": [{"index": 0, "message": {"role": "assistant", "content": "hello"},
                   "finish_reason": "stop"}],
      "usage": {"prompt_tokens": 3, "completion_tokens": 1, "total_tokens": 4}}
BODIES = {
    "not JSON": (200, "application/json", b'{"choices": ['),
    "plain text": (200, "text/plain", b"hello there"),
    "no choices": (200, "application/json", json.dumps({**OK, "choices": []}).encode()),
    "null": (200, "application/json", b"null"),
    "HTTP 500": (500, "application/json", b'{"error": {"message": "down"}}'),
}


class FaultServer:
    """Answers every POST as `mode` says; counts the requests."""

    def __init__(self) -> None:
        self.mode = "ok"
        self.requests = 0
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:
                pass

            def do_POST(self) -> None:
                self.rfile.read(int(self.headers.get("content-length", 0)))
                server.requests += 1
                if server.mode == "drip":  # a byte every 0.3 s, for up to 30 s
                    self.send_response(200)
                    self.send_header("content-type", "application/json")
                    self.send_header("content-length", "100")
                    self.end_headers()
                    for _ in range(100):
                        try:
                            self.wfile.write(b" ")
                            self.wfile.flush()
                        except OSError:
                            return
                        time.sleep(0.3)
                    return
                status, ctype, body = BODIES.get(server.mode) or (
                    200, "application/json", json.dumps(OK).encode())
                self.send_response(status)
                self.send_header("content-type", ctype)
                self.send_header("content-length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.httpd.server_port}/v1"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()


@pytest.fixture(scope="module")
def server():
    s = FaultServer()
    yield s
    s.httpd.shutdown()


def backend(**options):
    from cogagent.backends.openai_backend import OpenAIBackend

    opts = {"model": "m", "api_key": "none", "structured": "none", "timeout": 5.0,
            "max_retries": 1, **options}
    return OpenAIBackend(parse_config({"id": "faulty", "backend": "openai",
                                       "options": opts}, "test"))


MSGS = [Message("user", "hi")]


def test_a_good_reply_is_a_completion(server):
    server.mode = "ok"
    c = backend(base_url=server.url).complete(MSGS)
    assert c.text == "hello" and c.prompt_tokens == 3


@pytest.mark.parametrize("mode", BODIES)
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
