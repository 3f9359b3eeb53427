"""Model configs, weights resolution (incl. chunk assembly on fake chunk packages),
ledger, replay, and the lazy-import promise. No model runs here."""

from __future__ import annotations

import base64
import hashlib
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from cogagent.backends import (
    Completion,
    ConfigError,
    GenerationParams,
    Message,
    TokenLedger,
    TriState,
    get_config,
    load_backend,
    replay_backend,
    shipped_configs,
)
from cogagent.backends.config import assemble_chunks, availability, parse_config, resolve_weights
from cogagent.backends.replay import RecordingBackend, ReplayMiss


def test_shipped_configs_are_valid():
    ids = {c.id for c in shipped_configs()}
    assert {"smollm2-135m", "qwen2.5-coder-1.5b", "gemma3-270m", "smollm2-135m-transformers",
            "gpt-4o-mini", "local-server"} <= ids
    gemma = get_config("gemma3-270m")
    assert gemma.chat_format == "gemma"  # base model: never the silent llama-2 fallback
    assert get_config("gpt-4o-mini").options["api_key_env"] == "OPENAI_API_KEY"
    assert get_config("local-server").options["base_url"] == "http://127.0.0.1:8000/v1"
    assert get_config("smollm2-135m").generation.temperature == 0.0


def test_unknown_id_lists_known_ones():
    with pytest.raises(ConfigError, match="unknown model id 'nope'.*smollm2-135m"):
        get_config("nope")


def test_malformed_configs(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("id = \n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        get_config(str(bad))
    with pytest.raises(ConfigError, match="unknown key"):
        parse_config({"id": "a", "backend": "openai", "colour": 1}, "x")
    with pytest.raises(ConfigError, match="backend 'nope'"):
        parse_config({"id": "a", "backend": "nope"}, "x")
    with pytest.raises(ConfigError, match="needs a \\[weights\\]"):
        parse_config({"id": "a", "backend": "llama_cpp"}, "x")
    with pytest.raises(ConfigError, match="unknown key"):
        parse_config({"id": "a", "backend": "openai", "generation": {"temp": 1}}, "x")
    with pytest.raises(ConfigError, match="exactly one of"):
        parse_config({"id": "a", "backend": "llama_cpp",
                      "weights": {"path": "a", "package": "b", "file": "c"}}, "x")
    with pytest.raises(ConfigError, match="does not exist"):
        get_config(str(tmp_path / "missing.toml"))


def test_missing_weights_say_what_to_do(tmp_path):
    cfg = parse_config({"id": "m", "backend": "llama_cpp", "weights": {"path": "nope.gguf"}},
                       "m.toml", base_dir=str(tmp_path))
    with pytest.raises(ConfigError, match="do not exist"):
        resolve_weights(cfg)
    assert availability(cfg)[0] is False
    cfg = parse_config({"id": "m", "backend": "llama_cpp",
                        "weights": {"package": "no-such-pkg-xyz", "file": "a.gguf"}}, "m.toml")
    with pytest.raises(ConfigError, match="pip install no-such-pkg-xyz"):
        resolve_weights(cfg)


def test_user_config_file_by_path(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text('id = "mine"\nbackend = "openai"\n[options]\nbase_url = "http://x/v1"\n')
    assert get_config(str(p)).id == "mine"


def _fake_chunk_packages(site: Path, chunks: list[bytes], corrupt: int | None = None) -> None:
    """Installed-looking distributions fakechunk-partN with data/partN.bin and a RECORD."""
    for n, data in enumerate(chunks, 1):
        mod = site / f"fakechunk_part{n}"
        (mod / "data").mkdir(parents=True)
        rel = f"fakechunk_part{n}/data/part{n}.bin"
        digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
        (site / rel).write_bytes(data if n != corrupt else data[::-1] + b"!")
        info = site / f"fakechunk_part{n}-0.1.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: fakechunk-part{n}\n"
                                       f"Version: 0.1\n")
        (info / "RECORD").write_text(f"{rel},sha256={digest},{len(data)}\n")


def _chunk_cfg(sha: str | None):
    w = {"filename": "fake.gguf",
         "chunks": {"package": "fakechunk-part{n}", "file": "fakechunk_part{n}/data/part{n}.bin",
                    "count": 3}}
    if sha:
        w["sha256"] = sha
    return parse_config({"id": "fake", "backend": "llama_cpp", "weights": w}, "fake.toml")


@pytest.fixture
def fake_site(tmp_path, monkeypatch):
    site = tmp_path / "site"
    site.mkdir()
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setenv("COGAGENT_CACHE", str(tmp_path / "cache"))
    return site


def test_chunk_assembly_once_and_verified(fake_site, tmp_path):
    chunks = [b"GGUF" + bytes(range(200)), b"\x00" * 1000, b"tail" * 50]
    whole = b"".join(chunks)
    _fake_chunk_packages(fake_site, chunks)
    cfg = _chunk_cfg(hashlib.sha256(whole).hexdigest())
    ok, why = availability(cfg)
    assert ok and "assembled on first load" in why
    p = resolve_weights(cfg)
    assert p == tmp_path / "cache" / "fake.gguf" and p.read_bytes() == whole
    assert (tmp_path / "cache" / "fake.gguf.sha256").read_text().startswith(
        hashlib.sha256(whole).hexdigest())
    # Done once: with the chunks gone, the cached file is still served.
    for n in (1, 2, 3):
        (fake_site / f"fakechunk_part{n}" / "data" / f"part{n}.bin").unlink()
    assert resolve_weights(cfg) == p


def test_chunk_corruption_and_wrong_digest_are_errors(fake_site, tmp_path):
    chunks = [b"a" * 100, b"b" * 100, b"c" * 100]
    _fake_chunk_packages(fake_site, chunks, corrupt=2)
    with pytest.raises(ConfigError, match="fakechunk-part2 is corrupt"):
        assemble_chunks(_chunk_cfg(None).weights)
    assert not (tmp_path / "cache" / "fake.gguf").exists()


def test_chunk_wrong_expected_digest(fake_site, tmp_path):
    _fake_chunk_packages(fake_site, [b"a", b"b", b"c"])
    with pytest.raises(ConfigError, match="config expects"):
        assemble_chunks(_chunk_cfg("0" * 64).weights)


def test_missing_chunk_package(fake_site):
    _fake_chunk_packages(fake_site, [b"a", b"b"])  # part3 absent
    ok, why = availability(_chunk_cfg(None))
    assert not ok and "fakechunk-part3" in why


def test_ledger_totals_cost_and_jsonl(tmp_path):
    cfg = get_config("gpt-4o-mini")
    led = TokenLedger(tmp_path / "ledger.jsonl", run="r1")
    c1 = Completion("a", 1000, 200, 0, 1.5, "stop", "gpt-4o-mini", "openai")
    c2 = Completion("b", 3000, 100, 2000, 0.5, "stop", "gpt-4o-mini", "openai")
    led.record(c1, "action_selection", task="find a/an egg", config=cfg)
    led.record(c2, "rule_code", task="slice a/an apple", config=cfg)
    tot = led.totals()
    assert tot.calls == 2 and tot.prompt_tokens == 4000 and tot.cached_tokens == 2000
    assert tot.cost == pytest.approx((4000 * 0.15 + 300 * 0.60) / 1e6)
    by_task = led.totals("task")
    assert by_task["find a/an egg"].completion_tokens == 200
    assert led.totals("backend")["openai"].calls == 2
    lines = (tmp_path / "ledger.jsonl").read_text().splitlines()
    assert len(lines) == 2 and json.loads(lines[1])["purpose"] == "rule_code"
    assert TokenLedger.load(tmp_path / "ledger.jsonl").totals().calls == 2
    with pytest.raises(ValueError, match="unknown ledger purpose"):
        led.record(c1, "chatting")
    assert "by_purpose" in led.summary()


def test_record_then_replay_and_loud_miss(tmp_path, scripted_backend):
    rec_path = tmp_path / "rec.jsonl"
    rb = RecordingBackend(scripted_backend(["maybe", "true", "free text"]), rec_path)
    msgs = [Message("system", "s"), Message("user", "is an egg food?")]
    c = rb.complete(msgs, TriState(), GenerationParams())
    assert c.parsed == "true" and c.attempts == 2
    rb.complete([Message("user", "hi")], None, GenerationParams())
    rp = replay_backend(rec_path, model="scripted")
    again = rp.complete(msgs, TriState(), GenerationParams())
    assert again.parsed == "true" and again.attempts == 2 and again.extra["replayed"]
    assert rp.complete([{"role": "user", "content": "hi"}]).text == "free text"
    with pytest.raises(ReplayMiss) as ei:
        rp.complete([Message("user", "never asked")], TriState(), GenerationParams())
    assert ei.value.key in str(ei.value) and "never asked" in str(ei.value)
    with pytest.raises(ReplayMiss):  # params are part of the key
        rp.complete(msgs, TriState(), GenerationParams(seed=1))


def test_a_replay_asks_as_the_recorded_models_config_asks(tmp_path):
    """A run recorded through a model's config replays through its [decide] (how the
    learner asks for an option is part of every request); a recording of another way,
    such as the paper-path fixtures, names it; an id that is no config asks the paper's."""
    from cogagent.learn.decide import PAPERS_WAY

    rec = tmp_path / "rec.jsonl"
    rec.write_text("")
    qwen = get_config("qwen2.5-coder-1.5b").decide
    assert qwen and qwen != PAPERS_WAY
    assert replay_backend(rec, "qwen2.5-coder-1.5b").config.decide == qwen
    assert replay_backend(rec, "qwen2.5-coder-1.5b", PAPERS_WAY).config.decide == PAPERS_WAY
    assert replay_backend(rec, "scripted").config.decide == {}

def test_importing_cogagent_imports_no_heavy_library():
    code = ("import sys, cogagent, cogagent.cli, cogagent.backends; "
            "from cogagent.backends import load_backend, SectionReply; "
            "print([m for m in ('llama_cpp', 'torch', 'openai', 'outlines', 'transformers', "
            "'llguidance') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"


def test_load_backend_unknown_and_replay_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="unknown model id"):
        load_backend("no-such-model")
    with pytest.raises(Exception, match="does not exist"):
        replay_backend(tmp_path / "none.jsonl", model="x")


def test_the_learn_table_names_how_a_model_is_bootstrapped_and_is_checked():
    # the model decides (no decider named: the look-ahead is never a default)
    assert get_config("qwen2.5-coder-1.5b").learn == {"rule_writer": "induce", "critic": False}
    assert get_config("smollm2-135m").learn == {}  # the paper's path: the model decides
    ok = parse_config({"id": "m", "backend": "replay", "learn": {"decider": "model"}}, "m.toml")
    assert ok.learn == {"decider": "model"}
    for bad, says in (({"decider": "oracle"}, "decider must be one of model, lookahead"),
                      ({"critic": "no"}, "critic must be true or false"),
                      ({"rule_writer": "gpt"}, "rule_writer must be llm or induce"),
                      ({"teacher": "x"}, "unknown key(s) ['teacher'] in [learn]"),
                      ("lookahead", "[learn] must be a table")):
        with pytest.raises(ConfigError, match=re.escape(says)):
            parse_config({"id": "m", "backend": "replay", "learn": bad}, "m.toml")
