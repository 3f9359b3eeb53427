"""transformers + torch backend, on the CPU.

Weights (`[weights]` in the model config):
  * a local model directory (`hf_dir` or `path` naming a directory): `from_pretrained(dir)`;
  * a GGUF file (`path`, or `package` + `file`), loaded through transformers' `gguf_file=`:
    it needs the `gguf` and `accelerate` packages and dequantises every tensor to fp32
    (or `options.dtype`). Which quantisations load is up to gguf-py's dequantisers
    (transformers >= 5 hands them every type gguf-py knows: Q4_0, Q4_1, Q8_0, the K-quants,
    ...); an unsupported one is a ConfigError naming the file and what to use instead.
    Reading a GGUF is slow (gguf-py parses the 49k-token vocabulary in Python, twice), so
    the dequantised model and its tokenizer are saved once as a transformers directory
    under $COGAGENT_CACHE/transformers/ and loaded from there afterwards
    (`options.convert_cache = false` turns that off).

Chat prompt: `chat_format = "template"` renders the tokenizer's Jinja chat template (the
same renderer as the llama.cpp backend, so both see identical prompts); "chatml" and
"gemma" name the format explicitly for weights that carry no template.

Decoding is greedy with a fixed seed by default (sampling uses a torch.Generator seeded from
GenerationParams.seed). The loop is written here, not `model.generate()`, for the same
reasons as the llama.cpp backend: it reports prompt and completion seconds separately, and
it keeps the KV cache of the last sequence so that a prompt sharing a prefix (the system
prompt) re-runs only the rest; `cached_tokens` says how many prompt tokens were reused.

Constraint engine: llguidance, as a logits processor (`GuidanceLogitsProcessor`, the
call signature of a transformers LogitsProcessor, so it also plugs into `generate()`):
its LLMatcher computes the allowed-token bitmask from the constraint's Lark grammar, and
the processor sets every other logit to -inf. Why llguidance and not outlines: outlines
on transformers needs extra dependencies (outlines itself, its `outlines_core`, and for
CFGs llguidance anyway, since outlines' CFG type is llguidance underneath); measured on
these 2 cores llguidance masking costs about 5% of decode speed (SmolLM2 65 vs 68 tok/s
on llama.cpp), and it is already what the llama.cpp backend uses, so both local backends
enforce the same grammar. llguidance's own `llguidance.torch.apply_token_bitmask_inplace`
is not used: it is `torch.compile`d, which on the CPU means an inductor C++ build (a
compiler and seconds of warm-up) on first use; unpacking the mask with numpy costs well
under a millisecond per token on a 49k vocabulary. Every reply is still validated after
generation (`complete_validated`), whatever enforced it.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import inspect
import os
import shutil
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import chat, guidance
from .base import (
    BackendError,
    Completion,
    ConfigError,
    ContextLengthError,
    GenerationParams,
    Message,
    complete_validated,
    shared_length,
)
from .config import ModelConfig, cache_dir, resolve_weights
from .constraints import Constraint

ENGINES = ("llguidance", "none")
_DONE = "cogagent-converted.txt"  # marker written last into a converted-model directory


@contextlib.contextmanager
def _quiet_transformers() -> Iterator[None]:
    """No progress bars or info chatter from transformers while a model loads (the GGUF
    loader's own tqdm bar ignores transformers' switch, so it is silenced directly)."""
    import functools

    from transformers.utils import logging as tlog

    try:
        import transformers.modeling_gguf_pytorch_utils as gguf_utils
    except ImportError:  # pragma: no cover - depends on the transformers version
        gguf_utils = None
    bar = getattr(gguf_utils, "tqdm", None)
    verbosity = tlog.get_verbosity()
    bars = tlog.is_progress_bar_enabled()
    tlog.set_verbosity_error()
    tlog.disable_progress_bar()
    if bar is not None:
        gguf_utils.tqdm = functools.partial(bar, disable=True)  # type: ignore[union-attr]
    try:
        yield
    finally:
        tlog.set_verbosity(verbosity)
        if bars:
            tlog.enable_progress_bar()
        if bar is not None:
            gguf_utils.tqdm = bar  # type: ignore[union-attr]


class GuidanceLogitsProcessor:
    """Masks logits with an llguidance LLMatcher (a transformers LogitsProcessor).

    `__call__(input_ids, scores)` first feeds the matcher the tokens that appeared in
    `input_ids` since the last call (the first `prompt_len` are the prompt), then sets
    the logit of every token the grammar does not allow next to -inf. A token the matcher
    refuses, or a state where it allows nothing, is recorded in `error` (never swallowed)
    and the scores then allow only EOS, so `generate()` would stop too.
    """

    def __init__(self, matcher: Any, n_vocab: int, prompt_len: int, eos: Sequence[int]):
        self.matcher = matcher
        self.n_vocab = n_vocab
        self.seen = prompt_len
        self.eos = list(eos)
        self.bitmask = np.zeros((n_vocab + 31) // 32, dtype=np.int32)
        self.error: str | None = None

    def consume(self, token: int) -> bool:
        if self.error is None and not self.matcher.consume_token(token):
            self.error = f"token {token} refused: {self.matcher.get_error() or 'not allowed'}"
        return self.error is None

    def is_stopped(self) -> bool:
        return bool(self.matcher.is_stopped())

    def allowed(self) -> np.ndarray:
        """Boolean array over the vocabulary: which tokens the grammar allows next."""
        self.matcher.unsafe_compute_mask_ptr(self.bitmask.ctypes.data, self.bitmask.nbytes)
        bits = np.unpackbits(self.bitmask.view(np.uint8), bitorder="little")
        return bits[: self.n_vocab].astype(bool)

    def mask(self, scores: Any) -> Any:
        """`scores` (last dimension: the vocabulary) with disallowed tokens at -inf."""
        import torch

        if self.error is None:
            allowed = self.allowed()
            if not allowed.any():
                self.error = "the grammar allows no token here"
        if self.error is not None:
            allowed = np.zeros(self.n_vocab, dtype=bool)
            allowed[[e for e in self.eos if e < self.n_vocab]] = True
        width = scores.shape[-1]
        keep = torch.zeros(width, dtype=torch.bool)
        n = min(width, self.n_vocab)
        keep[:n] = torch.from_numpy(allowed[:n])
        return scores.masked_fill(~keep, float("-inf"))

    def __call__(self, input_ids: Any, scores: Any) -> Any:
        for t in input_ids[0, self.seen:].tolist():
            self.consume(int(t))
        self.seen = int(input_ids.shape[1])
        return self.mask(scores)


def _sample(logits: Any, params: GenerationParams, gen: Any) -> int:
    import torch

    if params.temperature <= 0:
        return int(torch.argmax(logits))
    p = torch.softmax(logits.double() / params.temperature, dim=-1)
    if params.top_p < 1.0:
        sp, order = torch.sort(p, descending=True)
        cut = int(torch.searchsorted(torch.cumsum(sp, 0), params.top_p)) + 1
        q = torch.zeros_like(p)
        q[order[:cut]] = sp[:cut]
        p = q / q.sum()
    return int(torch.multinomial(p, 1, generator=gen))


class TransformersBackend:
    """A transformers causal LM on the CPU. One instance holds one KV cache (not thread-safe)."""

    name = "transformers"

    def __init__(self, config: ModelConfig):
        self.config = config
        opts = config.options
        self.engine = str(opts.get("constraint_engine", "llguidance"))
        if self.engine not in ENGINES:
            raise BackendError(f"model {config.id!r}: constraint_engine {self.engine!r} is not "
                               f"one of {ENGINES} for the transformers backend")
        import torch
        import transformers  # noqa: F401  (ImportError -> load_backend's install hint)

        torch.set_num_threads(int(opts.get("threads", os.cpu_count() or 2)))
        dtype_name = str(opts.get("dtype", "float32"))
        self.dtype = getattr(torch, dtype_name, None)
        if not isinstance(self.dtype, torch.dtype):
            raise ConfigError(f"model {config.id!r}: options.dtype {dtype_name!r} is not a torch "
                              f"dtype (use float32 or bfloat16) in {config.source}")
        path = resolve_weights(config)
        t0 = time.perf_counter()
        with _quiet_transformers():
            self.tokenizer, self.model, self.loaded_from = self._load(path)
        self.model.eval()
        self.load_seconds = time.perf_counter() - t0
        tok = self.tokenizer
        self.template = opts.get("chat_template") or getattr(tok, "chat_template", None)
        eos: set[int] = set()
        for src in (tok.eos_token_id, getattr(self.model.generation_config, "eos_token_id", None)):
            if isinstance(src, int):
                eos.add(src)
            elif isinstance(src, list | tuple):
                eos.update(int(e) for e in src)
        if not eos:
            raise ConfigError(f"model {config.id!r}: the tokenizer names no EOS token")
        self.eos = eos
        self.eos_text = tok.eos_token or ""
        out_dim = self.model.get_output_embeddings().weight.shape[0]
        self.n_vocab = max(int(out_dim), len(tok))
        fwd = inspect.signature(self.model.forward).parameters
        self._keep_kw = next((k for k in ("logits_to_keep", "num_logits_to_keep") if k in fwd),
                             None)
        # transformers >= 5.2x names the KV cache argument `cache` (`past_key_values` before).
        self._cache_kw = "cache" if "cache" in fwd else "past_key_values"
        self._cache: Any = None
        self._cache_ids: list[int] = []
        self._lltokenizer: Any = None
        self._grammars: dict[str, Any] = {}

    # -- loading --------------------------------------------------------------------
    def _load(self, path: Path) -> tuple[Any, Any, str]:
        if path.is_dir():
            return (*self._from_pretrained(path), str(path))
        if path.suffix.lower() != ".gguf":
            raise ConfigError(f"model {self.config.id!r}: weights {path} are neither a model "
                              f"directory nor a .gguf file ({self.config.source})")
        missing = [m for m in ("gguf", "accelerate") if importlib.util.find_spec(m) is None]
        if missing:
            raise ImportError(f"loading a GGUF through transformers needs {missing}")
        if not self.config.options.get("convert_cache", True):
            return (*self._from_gguf(path), str(path))
        st = path.stat()
        key = hashlib.sha256(f"{path.resolve()}|{st.st_size}|{st.st_mtime_ns}|{self.dtype}"
                             .encode()).hexdigest()[:16]
        target = cache_dir() / "transformers" / f"{self.config.id}-{key}"
        if (target / _DONE).is_file():
            try:
                return (*self._from_pretrained(target), str(target))
            except (OSError, ValueError):  # a damaged cache: convert again
                shutil.rmtree(target, ignore_errors=True)
        tok, model = self._from_gguf(path)
        tmp = target.with_name(target.name + f".tmp-{os.getpid()}")
        try:
            # The weights are plain dequantised tensors now, but transformers still marks the
            # model as "gguf-quantised" and refuses to save it: drop that mark first.
            model.hf_quantizer = None
            if hasattr(model.config, "quantization_config"):
                del model.config.quantization_config
            model.save_pretrained(tmp)
            tok.save_pretrained(tmp)
            (tmp / _DONE).write_text(f"converted from {path} ({st.st_size} bytes)\n")
            shutil.rmtree(target, ignore_errors=True)
            os.replace(tmp, target)
        except OSError:
            pass  # no room for the cache: run from the GGUF load anyway
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        return tok, model, str(path)

    def _from_pretrained(self, d: Path) -> tuple[Any, Any]:
        import transformers

        tok = transformers.AutoTokenizer.from_pretrained(str(d))
        model = transformers.AutoModelForCausalLM.from_pretrained(str(d), dtype=self.dtype)
        return tok, model

    def _from_gguf(self, path: Path) -> tuple[Any, Any]:
        import transformers

        d, f = str(path.parent), path.name
        try:
            tok = transformers.AutoTokenizer.from_pretrained(d, gguf_file=f)
            model = transformers.AutoModelForCausalLM.from_pretrained(d, gguf_file=f,
                                                                      dtype=self.dtype)
        except (NotImplementedError, ValueError, KeyError) as e:
            raise ConfigError(
                f"model {self.config.id!r}: transformers {transformers.__version__} cannot "
                f"load {path} ({type(e).__name__}: {e}): not a GGUF file, or a quantisation "
                f"or architecture that transformers' GGUF loader does not support; use a model "
                f"directory ([weights] hf_dir) or the llama_cpp backend for this file") from None
        return tok, model

    # -- prompt ---------------------------------------------------------------------
    def render(self, messages: Sequence[Message]) -> str:
        return chat.render(self.config.chat_format, messages, self.template, self.config.id,
                           self.eos_text)

    def tokenize(self, messages: Sequence[Message]) -> list[int]:
        return list(self.tokenizer(self.render(messages), add_special_tokens=True)["input_ids"])

    def count_tokens(self, messages: Sequence[Message]) -> int:
        return len(self.tokenize(messages))

    def _check_context(self, n_prompt: int, params: GenerationParams) -> None:
        if n_prompt + params.max_tokens > self.config.context_length:
            raise ContextLengthError(
                f"model {self.config.id!r}: prompt is {n_prompt} tokens + max_tokens "
                f"{params.max_tokens} > context_length {self.config.context_length}; shorten "
                f"the prompt, lower max_tokens, or raise context_length in {self.config.source}")

    # -- constraint -----------------------------------------------------------------
    def _processor(self, constraint: Constraint, prompt_len: int) -> GuidanceLogitsProcessor:
        import llguidance.hf

        if self._lltokenizer is None:
            self._lltokenizer = llguidance.hf.from_tokenizer(
                self.tokenizer, n_vocab=self.n_vocab, eos_token=sorted(self.eos))
        m = guidance.matcher(self._lltokenizer, constraint, self._grammars)
        return GuidanceLogitsProcessor(m, self.n_vocab, prompt_len, sorted(self.eos))

    # -- generation -----------------------------------------------------------------
    def _reuse_prefix(self, tokens: list[int]) -> int:
        """Crop the KV cache to the longest prefix shared with `tokens` (>= 1 token left to
        evaluate); returns its length."""
        n = 0
        for a, b in zip(self._cache_ids, tokens, strict=False):
            if a != b:
                break
            n += 1
        n = min(n, len(tokens) - 1)
        if self._cache is None or n == 0:
            self._cache, self._cache_ids = None, []
            return 0
        drop = len(self._cache_ids) - n
        try:
            if self._cache.get_seq_length() != len(self._cache_ids):
                raise ValueError("cache length out of step")
            if drop:
                self._cache.crop(-drop)  # negative: remove `drop` tokens (transformers 4 and 5)
        except (AttributeError, ValueError, RuntimeError):
            self._cache, self._cache_ids = None, []
            return 0
        self._cache_ids = self._cache_ids[:n]
        return n

    def _forward(self, ids: list[int]) -> Any:
        import torch

        kw: dict[str, Any] = {self._cache_kw: self._cache, "use_cache": True}
        if self._keep_kw:
            kw[self._keep_kw] = 1
        out = self.model(input_ids=torch.tensor([ids], dtype=torch.long), **kw)
        self._cache = getattr(out, self._cache_kw)
        self._cache_ids.extend(ids)
        return out.logits[0, -1].float()

    def generate_once(self, messages: list[Message], constraint: Constraint | None,
                      params: GenerationParams) -> Completion:
        """One generation, no validation (complete() adds that)."""
        import torch

        tokens = self.tokenize(messages)
        self._check_context(len(tokens), params)
        proc = (self._processor(constraint, len(tokens))
                if constraint is not None and self.engine == "llguidance" else None)
        gen = torch.Generator().manual_seed(params.seed)
        out: list[int] = []
        finish = "length"
        t0 = time.perf_counter()
        with torch.inference_mode():
            cached = self._reuse_prefix(tokens)
            try:
                logits = self._forward(tokens[cached:])
            except Exception:
                self._cache, self._cache_ids = None, []
                raise
            t_prompt = time.perf_counter()
            for _ in range(params.max_tokens):
                if proc is not None:
                    logits = proc.mask(logits)
                    if proc.error is not None:
                        finish = "constraint_error"
                        break
                token = _sample(logits, params, gen)
                if proc is not None and not proc.consume(token):
                    finish = "constraint_error"
                    break
                if token in self.eos:
                    finish = "stop"
                    break
                out.append(token)
                if proc is not None and proc.is_stopped():
                    finish = "stop"
                    break
                logits = self._forward([token])
        t_end = time.perf_counter()
        text = self.tokenizer.decode(out, skip_special_tokens=True)
        return Completion(
            text=text, prompt_tokens=len(tokens), completion_tokens=len(out),
            cached_tokens=cached, seconds=t_end - t0, finish_reason=finish,
            model=self.config.id, backend=self.name,
            extra={"prompt_seconds": t_prompt - t0, "completion_seconds": t_end - t_prompt,
                   "engine": self.engine if constraint is not None else "none"})

    def complete(self, messages: Sequence[Message | dict[str, str]],
                 constraint: Constraint | None = None,
                 params: GenerationParams | None = None) -> Completion:
        return complete_validated(self.generate_once, messages, constraint,
                                  params or self.config.generation)

    # -- scoring --------------------------------------------------------------------
    can_score = True
    """score() as on the llama.cpp backend (cogagent.learn.decide)."""

    def score(self, messages: Sequence[Message], prefix: str, candidates: Sequence[str], *,
              reuse: bool = True) -> Completion:
        """Log-probabilities of each candidate as the reply after `prefix`: the shared
        tokens once on the cached KV prefix, then each candidate's own tokens in one
        forward pass on it, the cache cropped back after each (`reuse=False`: every
        candidate from scratch). Same result shape as LlamaCppBackend.score."""
        import torch

        if not candidates:
            raise BackendError("score() needs at least one candidate")
        t0 = time.perf_counter()
        head = self.render(list(messages)) + prefix
        seqs = [list(self.tokenizer(head + c, add_special_tokens=True)["input_ids"])
                for c in candidates]
        common = shared_length(seqs)
        self._check_context(max(len(q) for q in seqs), GenerationParams(max_tokens=1))
        out: list[list[float]] = []
        cached = 0
        with torch.inference_mode():
            if reuse:
                cached = self._reuse_prefix(seqs[0][:common])
                first = torch.log_softmax(self._forward(seqs[0][cached:common]), -1)
            for q in seqs:
                rest = q[common:]
                if not reuse:
                    self._cache, self._cache_ids = None, []
                    first = torch.log_softmax(self._forward(q[:common]), -1)
                lps = [float(first[rest[0]])]
                if len(rest) > 1:
                    res = self.model(input_ids=torch.tensor([rest[:-1]], dtype=torch.long),
                                     **{self._cache_kw: self._cache, "use_cache": True})
                    lp = torch.log_softmax(res.logits[0].float(), -1)
                    lps += [float(lp[i, rest[i + 1]]) for i in range(len(rest) - 1)]
                    self._cache = getattr(res, self._cache_kw)
                    self._cache.crop(-(len(rest) - 1))  # back to the shared part
                out.append(lps)
        return Completion(
            text="", prompt_tokens=common + sum(len(q) - common for q in seqs),
            completion_tokens=0, cached_tokens=cached, seconds=time.perf_counter() - t0,
            finish_reason="score", model=self.config.id, backend=self.name,
            extra={"logprobs": out, "shared_tokens": common})
