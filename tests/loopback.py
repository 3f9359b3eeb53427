"""An OpenAI-compatible endpoint on 127.0.0.1 for the tests of the `openai` backend: the
fault tests (test_backend_openai_faults.py) and the hostile-input tests
(test_hostile_inputs.py) differ only in what each POST is answered with (`answer`)."""

from __future__ import annotations

import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

OK = {"id": "x", "object": "chat.completion", "created": 0, "model": "m",
      "choices": [{"index": 0, "message": {"role": "assistant", "content": "hello"},
                   "finish_reason": "stop"}],
      "usage": {"prompt_tokens": 3, "completion_tokens": 1, "total_tokens": 4}}
"""A good chat completion."""

Answer = tuple[int, dict[str, str], bytes]


class LoopbackServer:
    """Answers every POST with `answer(handler)` (status, headers, body; None where the
    answer wrote the reply itself), JSON unless its headers say otherwise; counts the
    requests. `close()` stops it."""

    def __init__(self) -> None:
        self.mode = "ok"
        self.requests = 0
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: Any) -> None:
                pass

            def do_POST(self) -> None:
                self.rfile.read(int(self.headers.get("content-length", 0)))
                server.requests += 1
                got = server.answer(self)
                if got is None:
                    return
                status, headers, body = got
                self.send_response(status)
                for k, v in {"content-type": "application/json", **headers}.items():
                    self.send_header(k, v)
                self.send_header("content-length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.httpd.server_port}/v1"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    def answer(self, handler: BaseHTTPRequestHandler) -> Answer | None:
        return 200, {}, json.dumps(OK).encode()

    def close(self) -> None:
        self.httpd.shutdown()
