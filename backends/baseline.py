"""No-model baselines: backends that answer without weights, for ablations.

A learner figure means something only beside the same run with no model: where a
baseline nearly matches, the code did the work, not the model. Each baseline is a
backend like any other (a model id: `baseline-uniform`, `baseline-random`,
`baseline-first`, `baseline-overlap`), so `bootstrap`, `eval` and the benchmarks run it
where they run a model. `[options] rule` says how it answers:

* uniform: every candidate scores the same (ties go to the first the constraint lists);
* random: a seeded draw, the same for the same prompt (`[generation] seed`);
* first: the candidate named earliest in the last user message (the first listed);
* overlap: the candidate sharing most words with the rest of the last user message
  (lines naming the candidate itself left out, so a list of options counts nothing);
  a yes/no question scores yes by how many of its words the rest of the message has.

They write no free text: a free-text section is one word, and a grammar they cannot
fill (a rule, a goal condition, a critique) gets an empty reply, which fails its
validation, so the learner records that the model wrote nothing.
"""

from __future__ import annotations

import hashlib
import math
import random
import re
from collections.abc import Sequence

from .base import Backend, Completion, GenerationParams, Message
from .constraints import Choice, Constraint, SectionReply

RULES = ("uniform", "random", "first", "overlap")
FILLER = "baseline"
"""What a baseline writes in a free-text section."""
_WORD = re.compile(r"[a-z0-9]+")


def _words(text: str) -> set[str]:
    return set(_WORD.findall(text.lower().replace("_", " ")))


def _last_user(messages: Sequence[Message]) -> str:
    return next((m.content for m in reversed(messages) if m.role == "user"), "")


class BaselineBackend(Backend):
    name = "baseline"

    def __init__(self, config):
        super().__init__(config)
        self.rule = str(config.options.get("rule", ""))
        if self.rule not in RULES:
            from .base import ConfigError

            raise ConfigError(f"{config.source}: [options] rule must be one of "
                              f"{', '.join(RULES)}, got {self.rule!r}")

    # ------------------------------------------------------------------ scores
    def _values(self, messages: Sequence[Message], candidates: Sequence[str]) -> list[float]:
        """One number per candidate, higher is better (a log-probability's scale)."""
        text = _last_user(messages)
        if self.rule == "uniform":
            return [0.0] * len(candidates)
        if self.rule == "random":
            seed = hashlib.sha256(repr((self.config.generation.seed, text,
                                        list(candidates))).encode()).digest()
            rng = random.Random(seed)
            return [math.log(rng.random() or 1e-9) for _ in candidates]
        if self.rule == "first":
            low = text.lower()
            pos = [low.find(c.lower()) for c in candidates]
            return [-(p if p >= 0 else len(low) + i) for i, p in enumerate(pos)]
        if [c.lower() for c in candidates] == ["yes", "no"]:
            return self._yes_no(text)
        return [self._overlap(c, text) for c in candidates]

    @staticmethod
    def _overlap(candidate: str, text: str) -> float:
        words = _words(candidate)
        rest = _words("\n".join(ln for ln in text.splitlines()
                                if candidate.lower() not in ln.lower()))
        return math.log((len(words & rest) + 0.5) / (len(words) + 1))

    @staticmethod
    def _yes_no(text: str) -> list[float]:
        lines = text.splitlines()
        asked = next((i for i in range(len(lines) - 1, -1, -1) if "?" in lines[i]), None)
        if asked is None:
            return [0.0, 0.0]
        question = _words(lines[asked]) - _words("is the task achieved when answer yes or no")
        rest = _words("\n".join(lines[:asked]))
        share = (len(question & rest) + 0.5) / (len(question) + 1)
        return [math.log(share), math.log(1 - share + 1e-9)]

    def _best(self, messages: Sequence[Message], options: Sequence[str]) -> str:
        values = self._values(messages, options)
        return options[max(range(len(options)), key=lambda i: (values[i], -i))]

    # -------------------------------------------------------------- protocol
    def generate_once(self, messages: list[Message], constraint: Constraint | None,
                      params: GenerationParams) -> Completion:
        if isinstance(constraint, Choice):
            text = self._best(messages, constraint.options)
        elif isinstance(constraint, SectionReply):
            text = "".join(
                SectionReply.header(n) + (f'"{self._best(messages, constraint.options)}"\n'
                                          if n == constraint.option_section else
                                          FILLER + "\n")
                for n, _m in constraint.sections) + SectionReply.END
        else:
            text = ""  # nothing to say where the reply must be written
        return Completion(text, 0, 0, 0, 0.0, "stop", self.config.id, self.name)

    def score(self, messages: Sequence[Message], prefix: str,
              candidates: Sequence[str]) -> Completion:
        return Completion("", 0, 0, 0, 0.0, "stop", self.config.id, self.name,
                          extra={"logprobs": [[v] for v in self._values(messages,
                                                                        candidates)]})


__all__ = ["BaselineBackend", "RULES"]
