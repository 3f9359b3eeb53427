"""The backend registry: one entry per backend is what config validation, the lazy
import, the missing-extra error and `cogagent models` read, and a new backend is one
`Backend` subclass (only `generate_once`) plus one registered entry. No model runs here."""

from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path

import pytest
from click.testing import CliRunner
from cogagent.backends import (
    BACKENDS,
    Backend,
    BackendEntry,
    BackendError,
    BackendUnavailable,
    Completion,
    ConfigError,
    GenerationParams,
    Message,
    TriState,
    get_config,
    load_backend,
    register,
    replay_backend,
)
from cogagent.backends.config import availability, parse_config

from cogagent.cli import main

ROOT = Path(__file__).resolve().parents[1]


class EchoBackend(Backend):
    """The whole of a new backend: it answers with the first message, or `replies` in
    turn while there are any (to show that validation and retries come from the base)."""

    name = "echo"
    replies: list[str] = []

    def generate_once(self, messages, constraint, params) -> Completion:
        text = self.replies.pop(0) if self.replies else messages[0].content
        return Completion(text, len(messages), 1, None, 0.0, "stop", self.config.id,
                          self.name)


@pytest.fixture
def echo(monkeypatch):
    """`echo` registered for one test (the registry is left as it was after)."""
    monkeypatch.setattr(EchoBackend, "replies", [])
    register("echo", BackendEntry(f"{__name__}:EchoBackend"))
    yield BACKENDS["echo"]
    BACKENDS.pop("echo", None)


def test_a_backend_is_one_class_and_one_entry(echo, tmp_path):
    toml = tmp_path / "echo.toml"
    toml.write_text('id = "my-echo"\nbackend = "echo"\n')
    backend = load_backend(str(toml))
    assert isinstance(backend, EchoBackend) and backend.config.id == "my-echo"
    assert backend.complete([Message("user", "hello")]).text == "hello"
    EchoBackend.replies = ["maybe"]  # not a tri-state: the base asks again, with the error
    c = backend.complete([Message("user", "true")], TriState(), GenerationParams())
    assert (c.parsed, c.attempts, c.prompt_tokens) == ("true", 2, 1 + 3)
    assert not backend.can_score
    with pytest.raises(BackendError, match="echo backend cannot score"):
        backend.score([Message("user", "q")], "", ["a", "b"])
    assert availability(backend.config) == (True, "")
    # the base's defaults: load_backend measures the load, close() has nothing to do
    assert backend.load_seconds > 0
    backend.close()


def test_a_new_backend_records_and_replays_like_any_other(echo, tmp_path):
    """RecordingBackend wraps it; the recording replays."""
    cfg = parse_config({"id": "my-echo", "backend": "echo"}, "test")
    rec = tmp_path / "echo.jsonl"
    recorder = load_backend(cfg, record_to=rec)
    assert recorder.complete([Message("user", "false")], TriState()).parsed == "false"
    recorder.on_token = print  # a bootstrap's live line reaches the recorded backend
    assert recorder.inner.on_token is print and recorder.can_score is False
    assert recorder.load_seconds == recorder.inner.load_seconds > 0
    recorder.close()
    assert replay_backend(rec, "my-echo").complete([Message("user", "false")],
                                                   TriState()).parsed == "false"


def test_config_validation_reads_the_registry(echo):
    assert parse_config({"id": "e", "backend": "echo"}, "x").backend == "echo"
    del BACKENDS["echo"]
    with pytest.raises(ConfigError, match=r"backend 'echo' is not one of \('llama_cpp'"):
        parse_config({"id": "e", "backend": "echo"}, "x")
    register("echo", dataclasses.replace(echo, weights=True))
    with pytest.raises(ConfigError, match=r"backend echo needs a \[weights\] table"):
        parse_config({"id": "e", "backend": "echo"}, "x")


def test_a_name_is_registered_once(echo):
    with pytest.raises(ConfigError, match="'echo' is already registered"):
        register("echo", echo)


def test_the_missing_extra_error_names_the_entrys_extra(monkeypatch):
    monkeypatch.setitem(BACKENDS, "echo", BackendEntry("no_such_module_xyz:EchoBackend",
                                                       extra="xyz",
                                                       modules=("no_such_module_xyz",)))
    cfg = parse_config({"id": "e", "backend": "echo"}, "x")
    with pytest.raises(BackendUnavailable, match=r"needs backend 'echo', whose library is "
                       r"missing \(No module named 'no_such_module_xyz'\); "
                       r"pip install 'cogagent\[xyz\]'"):
        load_backend(cfg)
    assert availability(cfg) == (False, "missing Python module(s) ['no_such_module_xyz']: "
                                        "pip install 'cogagent[xyz]'")


def test_cogagent_models_reads_the_registry(monkeypatch):
    """A shipped model whose backend's modules are missing is listed as not runnable,
    with the entry's extra to install."""
    monkeypatch.setitem(BACKENDS, "openai", dataclasses.replace(
        BACKENDS["openai"], modules=("no_such_module_xyz",)))
    r = CliRunner().invoke(main, ["models", "--json"])
    assert r.exit_code == 0, r.output
    row = {x["id"]: x for x in json.loads(r.output)}[get_config("gpt-4o-mini").id]
    assert row["runnable"] is False
    assert row["detail"] == ("missing Python module(s) ['no_such_module_xyz']: "
                             "pip install 'cogagent[openai]'")


def test_every_shipped_entry_loads_and_names_a_real_extra():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    assert BACKENDS
    for name, entry in BACKENDS.items():
        assert entry.extra is None or entry.extra in extras, name
        if not entry.missing_modules():
            cls = entry.load()
            assert issubclass(cls, Backend) and cls.name == name
