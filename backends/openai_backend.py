"""OpenAI-compatible chat APIs through the official `openai` SDK.

`options.structured` says what the server can enforce:
  * "json_schema": OpenAI strict structured outputs; the JSON reply is mapped back to the
    constraint's canonical text, so callers parse one format whatever the backend.
    Constraints with no JSON form (Grammar) fall back to validate-and-retry.
  * "grammar": the llama.cpp server's `grammar` field (GBNF), sent via extra_body.
  * "vllm": vLLM's `structured_outputs: {"grammar": ...}` field.
  * "none": validate-and-retry only.
`options.score = "echo"` lets the backend score replies (`score()`, for the `score` way of
asking and the ranked goal questions): each candidate is sent to the server's legacy
`/v1/completions` with `echo`, `logprobs` and one token to generate, and the
log-probabilities of the prompt's own tokens come back. llama-cpp-python's server and
vLLM answer that; llama.cpp's own C++ server and OpenAI's chat models do not, so it is
off by default ("none"). The prompt is rendered here, so the config must name its
`chat_format` (chatml or gemma): the server's template is not known to the client.
429/5xx/connection errors, timeouts and replies that are not a chat completion (a body
that is not JSON, no choices) are retried with exponential backoff (`options.max_retries`),
each attempt bounded as a whole by `options.timeout`; errors that retrying cannot fix are
turned into messages that say what to do, naming the endpoint.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
import warnings
import zlib
from collections.abc import Sequence
from typing import Any

import openai

from ..terminal import redact
from ..userfile import finite
from . import chat
from .base import (
    Backend,
    BackendError,
    BackendTimeout,
    BackendUnavailable,
    Completion,
    ConfigError,
    ContextLengthError,
    GenerationParams,
    Message,
    token_count_problem,
)
from .config import ModelConfig, url_problem
from .constraints import Constraint

MODES = ("json_schema", "grammar", "vllm", "none")
SCORE_MODES = ("none", "echo")
"""How the server gives log-probabilities of a reply: not at all, or by echoing the
prompt's on /v1/completions (options.score)."""
RETRY_STATUS = (408, 409, 429)
"""HTTP statuses worth asking again (with every 5xx)."""


MAX_REPLY_BYTES = 32 << 20
"""The largest reply body read from a server, decompressed: a chat completion is a few KB,
an echo of a long prompt's log-probabilities a few MB; a gzip bomb is gigabytes."""
_WBITS = {"gzip": 31, "x-gzip": 31, "deflate": 15}
"""The compressions a reply may come in (zlib's window bits for each), all the request
accepts: the rest would be decoded by the HTTP library, unbounded."""


class _Retryable(Exception):
    """An attempt that asking again may fix: a malformed reply, or the deadline passed."""


class _BadBody(Exception):
    """A reply body not read: bigger than MAX_REPLY_BYTES decompressed, or compressed in
    a way not asked for."""


def _accept_gzip(request: Any) -> None:
    """Request hook: ask only for the compressions `_bounded_body` decodes."""
    request.headers["Accept-Encoding"] = ", ".join(k for k in _WBITS if k != "x-gzip")


def _bounded_body(response: Any) -> None:
    """Response hook: read the body here, decompressing it, and stop past MAX_REPLY_BYTES
    (the HTTP library would decompress a gzip bomb whole); the response then holds the
    plain body."""
    codings = [c.strip().lower() for c in response.headers.get("content-encoding", "")
               .split(",") if c.strip().lower() not in ("", "identity")]
    if len(codings) > 1 or codings and codings[0] not in _WBITS:
        raise _BadBody(f"a reply compressed as {', '.join(codings)!r}, which was not asked for")
    inflate = zlib.decompressobj(_WBITS[codings[0]]) if codings else None
    raw, body = response.stream, bytearray()
    try:
        for chunk in raw:
            body += inflate.decompress(chunk, MAX_REPLY_BYTES + 1 - len(body)) if inflate \
                else chunk
            if len(body) > MAX_REPLY_BYTES:
                raise _BadBody(f"a reply of more than {MAX_REPLY_BYTES:,} bytes"
                               + (" decompressed" if inflate else ""))
    except zlib.error as e:
        raise _BadBody(f"a reply that does not decompress ({e})") from None
    finally:
        raw.close()
    http = sys.modules[type(response).__module__.partition(".")[0]]  # httpx (or httpx2)
    if codings:
        del response.headers["content-encoding"]
    response.headers["content-length"] = str(len(body))
    response.stream = http.ByteStream(bytes(body))


class OpenAIBackend(Backend):
    """A chat completions server; it scores replies only where options.score says the
    server echoes the prompt's log-probabilities."""

    name = "openai"

    def __init__(self, config: ModelConfig):
        super().__init__(config)
        o = config.options
        self.model = str(o.get("model", config.id))
        self.base_urls: list[str | None] = list(o.get("base_urls") or [o.get("base_url")])
        """One or more servers of the same model; requests take turns, and a server that
        cannot be reached hands its request to the next (options.base_urls)."""
        self._turn = os.getpid() % len(self.base_urls)  # parallel workers start apart
        self.base_url = self.base_urls[self._turn]
        self.mode = str(o.get("structured", "json_schema"))
        if self.mode not in MODES:
            raise ConfigError(f"model {config.id!r}: options.structured {self.mode!r} is not "
                              f"one of {MODES}")
        key_env = o.get("api_key_env")
        key = o.get("api_key")
        if key_env:
            key = os.environ.get(key_env)
            if not key:
                raise ConfigError(f"model {config.id!r}: set the API key in environment "
                                  f"variable {key_env} (named by options.api_key_env in "
                                  f"{config.source})")
        self.score_mode = str(o.get("score", "none"))
        if self.score_mode not in SCORE_MODES:
            raise ConfigError(f"model {config.id!r}: options.score {self.score_mode!r} is not "
                              f"one of {SCORE_MODES}")
        if self.score_mode == "echo" and config.chat_format not in ("chatml", "gemma"):
            raise ConfigError(f"model {config.id!r}: options.score = \"echo\" renders the "
                              "prompt here, so the config must name its chat_format (chatml "
                              f"or gemma), not {config.chat_format!r}")
        self.timeout = float(o.get("timeout", 60.0))
        self.max_retries = int(o.get("max_retries", 2))
        self._key = key or "none"
        t0 = time.perf_counter()
        self.client = self._client()
        self._check_model = bool(o.get("check_model", False))
        self._model_checked = False
        self.load_seconds = time.perf_counter() - t0

    def _client(self) -> openai.OpenAI:
        """The SDK client; it retries nothing itself (see _request), and reads bodies only
        through `_bounded_body`."""
        url = self.base_url or os.environ.get("OPENAI_BASE_URL")
        if url and (problem := url_problem(url)) is not None:  # set in the environment
            raise ConfigError(f"model {self.config.id!r}: base URL {url[:100]!r} {problem}")
        http = openai.DefaultHttpxClient(event_hooks={"request": [_accept_gzip],
                                                      "response": [_bounded_body]})
        return openai.OpenAI(base_url=self.base_url, api_key=self._key, timeout=self.timeout,
                             max_retries=0, http_client=http)

    def _next_server(self) -> None:
        """Point the client at the next server of base_urls (no-op with one)."""
        if len(self.base_urls) > 1:
            self._turn = (self._turn + 1) % len(self.base_urls)
            self.base_url = self.base_urls[self._turn]
            self.client = self._client()

    def _where(self) -> str:
        """The endpoint requests go to (OPENAI_BASE_URL too, which the SDK reads)."""
        return str(self.client.base_url).rstrip("/")

    def _bounded(self, call):
        """call() with self.timeout bounding the whole request: the SDK's timeout bounds
        each read, so a server sending a byte every 2 s held a 5 s request for minutes."""
        out: dict[str, Any] = {}

        def run() -> None:
            try:
                out["reply"] = call()
            except BaseException as e:  # handed to the calling thread
                out["error"] = e

        worker = threading.Thread(target=run, daemon=True)
        worker.start()
        worker.join(self.timeout)
        if worker.is_alive():
            self.client.close()  # abandon the request's connection
            self.client = self._client()
            raise _Retryable(f"no complete reply within {self.timeout}s")
        if "error" in out:
            raise out["error"]
        return out["reply"]

    def _request(self, call):
        """call() under the deadline, retried with backoff where asking again may help. A
        server that cannot be reached hands the request to the next of base_urls at once,
        each once an attempt: that is not a retry (with max_retries 0 the request failed
        where another server was up)."""
        last: Exception | None = None
        attempt, moved = 0, 0
        while attempt <= self.max_retries:
            if attempt and not moved:
                time.sleep(min(0.5 * 2 ** (attempt - 1), 8.0))
            try:
                return self._bounded(call)
            except openai.APIConnectionError as e:
                last = e
                self._next_server()  # another server may be up
                if moved < len(self.base_urls) - 1:
                    moved += 1
                    continue
            except _Retryable as e:
                last = e
            except openai.APIStatusError as e:
                if e.status_code < 500 and e.status_code not in RETRY_STATUS:
                    raise self._translate(e) from None
                last = e
            except openai.OpenAIError as e:
                raise self._translate(e) from None
            except _BadBody as e:
                raise BackendError(f"{self.config.id}: {self._where()} sent {e}") from None
            except ValueError as e:  # the SDK's json.loads of a body that is not JSON
                last = _Retryable(f"a reply that is not JSON ({self._shown(e)})")
            except RecursionError:  # its json.loads of a reply nested 200,000 deep
                last = _Retryable("a reply nested too deeply to read")
            attempt, moved = attempt + 1, 0
        assert last is not None
        raise self._translate(last, tries=self.max_retries + 1) from None

    def _shown(self, text: object) -> str:
        """A server's words as an error may quote them (terminal.redact): cut, escaped,
        and without the key sent or anything that looks like one."""
        return redact(text, (self._key,))

    def _translate(self, e: Exception, tries: int = 1) -> BackendError:
        where = self._where()
        after = f" (after {tries} tries)" if tries > 1 else ""
        if isinstance(e, _Retryable) and str(e).startswith("no complete reply"):
            return BackendTimeout(f"{self.config.id}: request to {where} timed out after "
                                  f"{self.timeout}s{after}; raise options.timeout or lower "
                                  "max_tokens")
        if isinstance(e, _Retryable):
            return BackendError(f"{self.config.id}: {where} sent {self._shown(e)}{after}; is "
                                "it an OpenAI-compatible chat completions server?")
        if isinstance(e, openai.APITimeoutError):
            return BackendTimeout(f"{self.config.id}: request to {where} timed out after "
                                  f"{self.timeout}s; raise options.timeout or lower max_tokens")
        if isinstance(e, openai.APIConnectionError):
            return BackendUnavailable(f"{self.config.id}: cannot reach {where} "
                                      f"({self._shown(e)}){after}; is the server running? "
                                      f"(see {self.config.source})")
        if isinstance(e, openai.AuthenticationError):
            env = self.config.options.get("api_key_env", "the API key")
            return BackendError(f"{self.config.id}: 401 from {where}: the key in {env} was "
                                f"rejected; check it")
        if isinstance(e, openai.NotFoundError):
            return BackendError(f"{self.config.id}: 404 from {where}: model {self.model!r} (or "
                                f"the endpoint) does not exist; fix options.model / base_url")
        if isinstance(e, openai.BadRequestError) and "context" in str(e).lower():
            return ContextLengthError(f"{self.config.id}: {where} says the prompt is too long "
                                      f"for the context: {self._shown(e)}")
        if isinstance(e, openai.APIStatusError):
            return BackendError(f"{self.config.id}: HTTP {e.status_code} from {where}{after}: "
                                f"{self._shown(e)}")
        return BackendError(f"{self.config.id}: {type(e).__name__}: {self._shown(e)}")

    def ensure_model(self) -> None:
        """Check the server serves options.model: llama-cpp-python's server answers any
        name with its default model, so a typo would otherwise go unnoticed."""
        if self._model_checked:
            return
        try:
            served = [m.id for m in self._request(lambda: self.client.models.list())]
        except (AttributeError, TypeError):
            raise BackendError(f"{self.config.id}: {self._where()} sent a model list that "
                               "is not one") from None
        if self.model not in served:
            raise BackendError(f"{self.config.id}: model {self.model!r} is not served by "
                               f"{self._where()}; it serves {self._shown(served)}; fix "
                               "options.model in "
                               f"{self.config.source}")
        self._model_checked = True

    def request_kwargs(self, constraint: Constraint | None,
                       params: GenerationParams) -> dict[str, Any]:
        kw: dict[str, Any] = {"temperature": params.temperature, "seed": params.seed,
                              "max_tokens": params.max_tokens, "top_p": params.top_p}
        if constraint is None or self.mode == "none":
            return kw
        if self.mode == "json_schema":
            schema = constraint.json_schema()
            if schema is not None:
                kw["response_format"] = {"type": "json_schema", "json_schema": {
                    "name": constraint.kind, "strict": True, "schema": schema}}
        elif self.mode == "grammar":
            kw["extra_body"] = {"grammar": constraint.gbnf()}
        elif self.mode == "vllm":
            kw["extra_body"] = {"structured_outputs": {"grammar": constraint.gbnf()}}
        return kw

    def generate_once(self, messages: list[Message], constraint: Constraint | None,
                      params: GenerationParams) -> Completion:
        if self._check_model:
            self.ensure_model()
        kw = self.request_kwargs(constraint, params)
        self._next_server()  # the servers take turns, request by request
        t0 = time.perf_counter()

        def create() -> Any:
            r = self.client.chat.completions.create(
                model=self.model, messages=[m.to_dict() for m in messages],  # type: ignore[misc]
                **kw)
            choices = getattr(r, "choices", None)
            if not isinstance(choices, list) or not choices or getattr(
                    choices[0], "message", None) is None:
                raise _Retryable(f"a reply that is not a chat completion with a choice: "
                                 f"{str(r)[:80]!r}")
            if not isinstance(getattr(choices[0].message, "content", None), str | None):
                raise _Retryable("a reply whose message content is not text")
            return r

        r = self._request(create)
        seconds = time.perf_counter() - t0
        choice = r.choices[0]
        text = choice.message.content or ""
        if constraint is not None and "response_format" in kw:
            try:
                text = constraint.from_json(json.loads(text))
            except (ValueError, RecursionError):  # not JSON, or nested 200,000 deep
                pass  # left raw: validation reports it and the retry loop takes over
        u = r.usage
        cached = None
        if u is not None and getattr(u, "prompt_tokens_details", None) is not None:
            cached = self._tokens(u.prompt_tokens_details, "cached_tokens", None)
        finish = choice.finish_reason
        return Completion(
            text=text, prompt_tokens=self._tokens(u, "prompt_tokens"),
            completion_tokens=self._tokens(u, "completion_tokens"), cached_tokens=cached,
            seconds=seconds, finish_reason=finish if isinstance(finish, str) else "",
            model=self.config.id, backend=self.name,
            extra={"served_model": str(r.model)[:200], "structured": self.mode})

    def _tokens(self, usage: Any, name: str, default: int | None = 0) -> Any:
        """usage.`name` of a reply (`default` where the reply has no usage, or a
        prompt_tokens_details no cached_tokens), checked: a server's "many" or NaN would
        fail far from here, naming neither the server nor the model."""
        if usage is None:
            return default
        value = getattr(usage, name, None)
        if value is None and default is None:
            return None
        if (problem := token_count_problem(value)) is not None:
            raise BackendError(f"{self.config.id}: {self._where()} (model {self.model!r}) sent "
                               f"a usage.{name} that is no token count: it "
                               f"{self._shown(problem)}")
        return value

    # ------------------------------------------------------------------ scoring
    @property
    def can_score(self) -> bool:
        return self.score_mode == "echo"

    def score(self, messages: Sequence[Message], prefix: str,
              candidates: Sequence[str]) -> Completion:
        """Log-probabilities of each candidate as the reply after `prefix`, as
        LocalBackend.score gives them (the tokens after those all candidates share),
        from the server's echo of each whole prompt."""
        if self.score_mode != "echo":
            return super().score(messages, prefix, candidates)
        if not candidates:
            raise BackendError("score() needs at least one candidate")
        if self._check_model:
            self.ensure_model()
        head = chat.render(self.config.chat_format, messages, None, self.config.id) + prefix
        t0 = time.perf_counter()
        echoes = [self._echo(head + c) for c in candidates]
        shortest = min(len(toks) for toks, _, _ in echoes)
        common = min(shortest - 1, len(os.path.commonprefix([t for t, _, _ in echoes])))
        out = [[float(x) for x in lps[common:]] for _, lps, _ in echoes]
        # tokens the echo leaves out (llama-cpp-python: every BOS-id token, which chat
        # markup may hold) all lie in the shared part
        hidden = echoes[0][2] - len(echoes[0][0])
        return Completion(
            text="", prompt_tokens=hidden + common + sum(len(t) - common for t, _, _ in echoes),
            completion_tokens=0, cached_tokens=None, seconds=time.perf_counter() - t0,
            finish_reason="score", model=self.config.id, backend=self.name,
            extra={"logprobs": out, "shared_tokens": hidden + common})

    def _echo(self, prompt: str) -> tuple[list[str], list[float | None], int]:
        """The prompt's tokens and their log-probabilities as the server echoes them (the
        one generated token left off), and how many tokens the server counts in it."""
        self._next_server()

        def create() -> Any:
            with warnings.catch_warnings():  # the SDK calls /v1/completions legacy; the
                warnings.simplefilter("ignore", DeprecationWarning)  # servers serve it
                r = self.client.completions.create(model=self.model, prompt=prompt,
                                                   max_tokens=1, echo=True, logprobs=1,
                                                   temperature=0.0)
            choices = getattr(r, "choices", None)
            if not isinstance(choices, list) or not choices:
                raise _Retryable(f"a reply that is not a completion with a choice: "
                                 f"{str(r)[:80]!r}")
            return r

        r = self._request(create)
        lp = getattr(r.choices[0], "logprobs", None)
        toks = getattr(lp, "tokens", None) or []
        lps = getattr(lp, "token_logprobs", None) or []
        if not (isinstance(toks, list) and isinstance(lps, list) and all(
                isinstance(t, str) for t in toks) and all(
                x is None or finite(x) is not None for x in lps)):
            raise BackendError(f"{self.config.id}: {self._where()} (model {self.model!r}) "
                               "sent log-probabilities that are not a list of tokens and "
                               "one of numbers")
        generated = self._tokens(r.usage, "completion_tokens", 1)
        n = len(toks) - generated
        counted = self._tokens(r.usage, "prompt_tokens", n)
        if n < 2 or len(lps) != len(toks) or any(x is None for x in lps[1:n]):
            raise BackendError(
                f"{self.config.id}: {self._where()} did not echo the prompt's "
                "log-probabilities (it does not support echo with logprobs on "
                "/v1/completions; llama.cpp's own server does not); set options.score = "
                f"\"none\" in {self.config.source}")
        return toks[:n], lps[:n], max(counted, n)

