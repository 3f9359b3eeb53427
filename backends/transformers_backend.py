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

Decoding is `local.LocalBackend`'s loop, shared with the llama.cpp backend (greedy by
default; the KV cache of the last sequence kept, so a prompt sharing a prefix re-runs only
the rest), not `model.generate()`.

Constraint engine: llguidance, whose LLMatcher masks the logits (`guidance.Guide`), the
grammar the llama.cpp backend enforces too. `GuidanceLogitsProcessor` is that mask as a
transformers LogitsProcessor, so it also plugs into `generate()`. Why llguidance and not
outlines: outlines on transformers needs extra dependencies (outlines itself, its
`outlines_core`, and for CFGs llguidance anyway, since outlines' CFG type is llguidance
underneath); measured on these 2 cores llguidance masking costs about 5% of decode speed
(SmolLM2 65 vs 68 tok/s on llama.cpp). Every reply is still validated after generation
(`complete_validated`), whatever enforced it.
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

from .base import ConfigError
from .config import ModelConfig, cache_dir, resolve_weights
from .constraints import Constraint
from .guidance import Guide
from .local import KeptState, LocalBackend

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


class GuidanceLogitsProcessor(Guide):
    """The guide as a transformers LogitsProcessor, so `generate()` obeys it too.

    `__call__(input_ids, scores)` first feeds the matcher the tokens that appeared in
    `input_ids` since the last call (the first `prompt_len` are the prompt), then masks
    the scores; after an error they allow only EOS, so `generate()` stops.
    """

    def __init__(self, matcher: Any, n_vocab: int, prompt_len: int, eos: Sequence[int]):
        super().__init__(matcher, n_vocab)
        self.seen = prompt_len
        self.eos = [e for e in eos if e < n_vocab]

    def __call__(self, input_ids: Any, scores: Any) -> Any:
        import torch

        for t in input_ids[0, self.seen:].tolist():
            self.consume(int(t))
        self.seen = int(input_ids.shape[1])
        row = scores[0].float().numpy()
        masked = self.mask(row) if self.error is None else np.full_like(row, -np.inf)
        if self.error is not None:
            masked[self.eos] = row[self.eos]
        return torch.from_numpy(masked).to(scores.dtype)[None]


class TransformersBackend(LocalBackend):
    """A transformers causal LM on the CPU. One instance holds one KV cache (not thread-safe)."""

    name = "transformers"

    def __init__(self, config: ModelConfig):
        super().__init__(config)
        opts = config.options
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

    # -- the hooks of LocalBackend -------------------------------------------------------
    def encode(self, text: str) -> list[int]:
        return list(self.tokenizer(text, add_special_tokens=True)["input_ids"])

    def decode(self, tokens: list[int]) -> str:
        return self.tokenizer.decode(tokens, skip_special_tokens=True)

    def _inference(self) -> contextlib.AbstractContextManager[Any]:
        import torch

        return torch.inference_mode()

    def _cached_ids(self) -> Sequence[int]:
        return self._cache_ids

    def _keep(self, n: int) -> int:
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

    def _save_state(self) -> Any:
        """A deep copy of the cache object (tensors included)."""
        import copy

        return copy.deepcopy(self._cache) if self._cache is not None else None

    def _load_state(self, state: KeptState) -> bool:
        self._cache, self._cache_ids = state.data, list(state.tokens)
        return True

    def _run(self, tokens: list[int], last_only: bool) -> Any:
        """The model on `tokens` over the cache; the cache is dropped if it fails."""
        import torch

        kw: dict[str, Any] = {self._cache_kw: self._cache, "use_cache": True}
        if last_only and self._keep_kw:
            kw[self._keep_kw] = 1
        try:
            return self.model(input_ids=torch.tensor([tokens], dtype=torch.long), **kw)
        except Exception:
            self._cache, self._cache_ids = None, []
            raise

    def _eval(self, tokens: list[int]) -> np.ndarray:
        out = self._run(tokens, last_only=True)
        self._cache = getattr(out, self._cache_kw)
        self._cache_ids.extend(tokens)
        return out.logits[0, -1].float().numpy()

    def _rest_logits(self, common: int, tokens: list[int]) -> np.ndarray:
        out = self._run(tokens, last_only=False)
        self._cache = getattr(out, self._cache_kw)
        self._cache.crop(-len(tokens))  # back to the shared part
        return out.logits[0].float().numpy()

    def _llg_tokenizer(self) -> Any:
        import llguidance.hf

        return llguidance.hf.from_tokenizer(self.tokenizer, n_vocab=self.n_vocab,
                                            eos_token=sorted(self.eos))

    def _processor(self, constraint: Constraint, prompt_len: int) -> GuidanceLogitsProcessor:
        """A LogitsProcessor for `model.generate()` (the backend's own loop needs none)."""
        return GuidanceLogitsProcessor(self._matcher(constraint), self.n_vocab, prompt_len,
                                       sorted(self.eos))
