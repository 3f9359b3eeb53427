"""Model calls spread over several OpenAI-compatible servers of one model (issue 19, item
6): options.base_urls in a model config; requests take turns, and one a server cannot
take goes to the next. Loopback servers that answer like llama.cpp's server."""

from __future__ import annotations

import importlib.util
import socket

import pytest
from cogagent.backends import ConfigError
from cogagent.backends.config import availability, parse_config
from test_backend_openai_faults import MSGS, FaultServer

pytestmark = pytest.mark.skipif(importlib.util.find_spec("openai") is None,
                                reason="needs openai: pip install 'cogagent[openai]'")


@pytest.fixture
def servers():
    pair = [FaultServer(), FaultServer()]
    yield pair
    for s in pair:
        s.httpd.shutdown()


def dead_url() -> str:
    """A loopback port nothing listens on."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"http://127.0.0.1:{port}/v1"


def config(urls: list[str], **options):
    return parse_config({"id": "pool", "backend": "openai", "options": {
        "model": "m", "api_key": "none", "structured": "none", "timeout": 5.0,
        "max_retries": 1, "base_urls": urls, **options}}, "pool.toml")


def test_requests_take_turns_over_the_servers(servers):
    from cogagent.backends.openai_backend import OpenAIBackend

    backend = OpenAIBackend(config([s.url for s in servers]))
    for _ in range(4):
        assert backend.complete(MSGS).text == "hello"
    assert [s.requests for s in servers] == [2, 2]


def test_a_server_that_is_down_hands_its_request_to_the_next(servers):
    from cogagent.backends.openai_backend import OpenAIBackend

    live = servers[0]
    backend = OpenAIBackend(config([dead_url(), live.url]))
    for _ in range(3):
        assert backend.complete(MSGS).text == "hello"
    assert live.requests == 3


def test_availability_names_the_servers_that_are_down(servers):
    dead = dead_url()
    ok, why = availability(config([dead, servers[0].url], local=True))
    assert ok and f"not listening: {dead}" in why
    ok, why = availability(config([dead, dead_url()], local=True))
    assert not ok and why.startswith(f"no server listening at {dead} or ")


def test_base_urls_must_be_a_list_of_strings():
    with pytest.raises(ConfigError, match="base_urls"):
        config("http://127.0.0.1:8000/v1")
    with pytest.raises(ConfigError, match="base_urls"):
        config([])
