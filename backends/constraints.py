"""Declarative reply shapes, compiled to what each backend can enforce.

One Constraint object per reply kind. Each one knows how to render itself as
  * a Lark grammar in llguidance's dialect (llama.cpp / transformers logits masking),
  * a GBNF grammar (llama.cpp's native sampler, the llama.cpp server's `grammar` field),
  * a strict JSON schema where one fits (OpenAI structured outputs) plus the mapping
    from the JSON reply back to the canonical text form,
and how to validate and parse the canonical text. Validation runs after every
generation whatever enforced it, because enforcement can fail silently.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from ..grammar_text import gbnf_literal, lark_literal, section_text_term


class Constraint:
    """Base class; subclasses fill in the compilers and the parser."""

    kind: str = "constraint"

    def key(self) -> dict[str, Any]:
        """Stable description used in replay keys and logs."""
        raise NotImplementedError

    def describe(self) -> str:
        return self.kind

    def lark(self) -> str:
        raise NotImplementedError

    def gbnf(self) -> str:
        raise NotImplementedError

    def json_schema(self) -> dict[str, Any] | None:
        """Strict JSON schema for structured outputs, or None when none expresses it."""
        return None

    def from_json(self, obj: Any) -> str:
        """Canonical text of a reply given as JSON matching json_schema()."""
        raise NotImplementedError

    def format_hint(self) -> str:
        """Plain-language layout of the reply, for prompts and retry messages."""
        return self.describe()

    def parse(self, text: str) -> Any:
        """Parsed reply; raises ValueError with a readable reason when it does not fit."""
        raise NotImplementedError

    def validate(self, text: str) -> str | None:
        """The parse error, or None when the reply satisfies the constraint."""
        try:
            self.parse(text)
        except ValueError as e:
            return str(e)
        return None


def _check_options(options: Sequence[str]) -> list[str]:
    opts = [str(o) for o in options]
    if not opts:
        raise ValueError("a constraint needs at least one option")
    if len(set(opts)) != len(opts):
        dup = sorted({o for o in opts if opts.count(o) > 1})
        raise ValueError(f"duplicate options: {dup}")
    for o in opts:
        if not o or "\n" in o or "\r" in o:
            raise ValueError(f"options must be non-empty single lines, got {o!r}")
    return opts


@dataclass(frozen=True)
class SectionParse:
    """A parsed SectionReply: section name -> text (option section holds the option)."""

    sections: dict[str, str]
    option: str


class SectionReply(Constraint):
    """`[Name]\\n<text>` sections in order, closed by `[End]`; one section holds an option.

    Free-text sections are bounded to N characters, end with a newline before the next
    header, and may not contain square brackets (that is what lets a section end
    unambiguously at the next header) nor open with "(" (prompts describe each section in
    parentheses, and a small model copying that description instead of answering would
    otherwise pass). The closing newline matters to small models: when a section ran to
    its bound and the next header was forced mid-sentence, Qwen2.5-Coder-1.5B lost its
    place and wrote each section's answer under the next header. The option section
    holds exactly one of `options`, verbatim, in double quotes, on one line. Options may
    contain any characters but newlines: they are matched as literals, not re-parsed.
    With `option_section=None` every section is free text.
    """

    kind = "section_reply"
    END = "[End]"

    def __init__(self, sections: Sequence[tuple[str, int]], option_section: str | None = None,
                 options: Sequence[str] = ()):
        self.sections = [(str(n), int(m)) for n, m in sections]
        names = [n for n, _ in self.sections]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate section names: {names}")
        for n, m in self.sections:
            if not n or any(c in n for c in "[]\n"):
                raise ValueError(f"section name {n!r} may not be empty or hold [ ] or newline")
            if m < 1:
                raise ValueError(f"section {n!r} needs a positive length bound, got {m}")
        if option_section is not None and option_section not in names:
            raise ValueError(f"option_section {option_section!r} is not one of {names}")
        self.option_section = option_section
        # A reply with no option section (the rule-description step) is all free text.
        self.options = _check_options(options) if option_section is not None else []
        # Longest first, so that an option that is a prefix of another never wins early.
        self._by_length = sorted(self.options, key=len, reverse=True)

    def key(self) -> dict[str, Any]:
        return {"kind": self.kind, "sections": [list(s) for s in self.sections],
                "option_section": self.option_section, "options": self.options}

    def describe(self) -> str:
        return f"SectionReply({[n for n, _ in self.sections]}, {len(self.options)} options)"

    @staticmethod
    def header(name: str) -> str:
        return f"[{name}]\n"

    def format_hint(self) -> str:
        parts = []
        for n, m in self.sections:
            parts.append(self.header(n))
            if n == self.option_section:
                parts.append('"<exactly one of the options, copied verbatim>"\n')
            else:
                parts.append(f"<text, at most {m} characters, no square brackets>\n")
        parts.append(self.END)
        return "".join(parts)

    # -- compilers -------------------------------------------------------------------
    def lark(self) -> str:
        return self._grammar("lark")

    def gbnf(self) -> str:
        return self._grammar("gbnf")

    def _grammar(self, form: str) -> str:
        """The same rules in Lark (llguidance) or GBNF (llama.cpp), which name and define
        a rule differently."""
        literal = lark_literal if form == "lark" else gbnf_literal
        start, option, text, defined = (("start", "OPTION", "TEXT", ":") if form == "lark"
                                        else ("root", "option", "text", " ::="))
        body, terms = [], []
        for i, (n, m) in enumerate(self.sections):
            body.append(literal(self.header(n)))
            if n == self.option_section:
                body.append(option)
            else:
                body.append(f"{text}{i}")
                terms.append(section_text_term(f"{text}{i}", m, form))
        body.append(literal(self.END))
        opts = " | ".join(literal(f'"{o}"\n') for o in self.options)
        head = [f"{start}{defined} {' '.join(body)}"] + (
            [f"{option}{defined} {opts}"] if self.options else [])
        return "\n".join([*head, *terms]) + "\n"

    def json_schema(self) -> dict[str, Any]:
        props: dict[str, Any] = {}
        for n, _m in self.sections:
            if n == self.option_section:
                props[n] = {"type": "string", "enum": list(self.options)}
            else:
                props[n] = {"type": "string"}
        return {"type": "object", "properties": props,
                "required": [n for n, _ in self.sections], "additionalProperties": False}

    def from_json(self, obj: Any) -> str:
        if not isinstance(obj, dict):
            raise ValueError(f"expected a JSON object, got {type(obj).__name__}")
        parts = []
        for n, _m in self.sections:
            v = str(obj.get(n, ""))
            parts.append(self.header(n))
            parts.append(f'"{v}"\n' if n == self.option_section else v.strip() + "\n")
        parts.append(self.END)
        return "".join(parts)

    # -- parser ----------------------------------------------------------------------
    def parse(self, text: str) -> SectionParse:
        s = text.lstrip()
        pos = 0
        out: dict[str, str] = {}
        option = ""
        for i, (n, m) in enumerate(self.sections):
            h = self.header(n)
            if not s.startswith(h, pos):
                got = s[pos:pos + 40]
                raise ValueError(f"expected section header {h.strip()!r} at offset {pos}, "
                                 f"found {got!r}")
            pos += len(h)
            nxt = (self.header(self.sections[i + 1][0]) if i + 1 < len(self.sections)
                   else self.END)
            if n == self.option_section:
                for o in self._by_length:
                    lit = f'"{o}"\n'
                    if s.startswith(lit, pos) and s.startswith(nxt, pos + len(lit)):
                        option = o
                        out[n] = o
                        pos += len(lit)
                        break
                else:
                    line = s[pos:].split("\n", 1)[0]
                    raise ValueError(f"section [{n}] must hold exactly one legal option in "
                                     f"double quotes followed by {nxt.strip()!r}; got {line!r}")
            else:
                end = s.find("[", pos)
                if end < 0:
                    raise ValueError(f"section [{n}] is not followed by {nxt.strip()!r}")
                body = s[pos:end]
                if "]" in body:
                    raise ValueError(f"section [{n}] contains ']'")
                if not s.startswith(nxt, end):
                    raise ValueError(f"section [{n}] must be followed by {nxt.strip()!r}, "
                                     f"found {s[end:end + 40]!r}")
                if not body.strip():
                    raise ValueError(f"section [{n}] is empty")
                if not body.endswith("\n"):
                    raise ValueError(f"section [{n}] must end with a newline before "
                                     f"{nxt.strip()!r}")
                if body.startswith("("):
                    raise ValueError(f"section [{n}] opens with '(': a copied format hint, "
                                     "not an answer")
                if len(body) - 1 > m:
                    raise ValueError(f"section [{n}] has {len(body) - 1} characters, "
                                     f"limit {m}")
                out[n] = body.strip()
                pos = end
        if s[pos:].strip() != self.END:
            raise ValueError(f"reply must end with {self.END!r}, found {s[pos:pos + 40]!r}")
        return SectionParse(out, option)


class Choice(Constraint):
    """The reply is exactly one of `options` (surrounding whitespace ignored)."""

    kind = "choice"

    def __init__(self, options: Sequence[str]):
        self.options = _check_options(options)

    def key(self) -> dict[str, Any]:
        return {"kind": self.kind, "options": self.options}

    def describe(self) -> str:
        return f"{type(self).__name__}({len(self.options)} options)"

    def format_hint(self) -> str:
        return "exactly one of: " + "; ".join(self.options)

    def lark(self) -> str:
        return "start: CHOICE\nCHOICE: " + " | ".join(lark_literal(o) for o in self.options) + "\n"

    def gbnf(self) -> str:
        return "root ::= " + " | ".join(gbnf_literal(o) for o in self.options) + "\n"

    def json_schema(self) -> dict[str, Any]:
        return {"type": "object",
                "properties": {"answer": {"type": "string", "enum": list(self.options)}},
                "required": ["answer"], "additionalProperties": False}

    def from_json(self, obj: Any) -> str:
        if not isinstance(obj, dict) or "answer" not in obj:
            raise ValueError(f"expected {{'answer': ...}}, got {obj!r}")
        return str(obj["answer"])

    def parse(self, text: str) -> str:
        t = text.strip()
        if t not in self.options:
            shown = self.options if len(self.options) <= 8 else self.options[:8] + ["..."]
            raise ValueError(f"reply {t[:80]!r} is not one of {shown}")
        return t


class TriState(Choice):
    """The reply is `true`, `false` or `unknown`: unknown is not false."""

    kind = "tristate"

    def __init__(self) -> None:
        super().__init__(["true", "false", "unknown"])

    def key(self) -> dict[str, Any]:
        return {"kind": self.kind}

    @staticmethod
    def as_bool(answer: str) -> bool | None:
        """'true' -> True, 'false' -> False, 'unknown' -> None."""
        return {"true": True, "false": False, "unknown": None}[answer]


class Grammar(Constraint):
    """An arbitrary grammar supplied by the caller in both forms, plus its validator.

    The engine generates the rule-language grammar from the live vocabulary; the backend
    only enforces it. `validate` returns an error message or None; parse returns the text.
    """

    kind = "grammar"

    def __init__(self, name: str, lark: str, gbnf: str,
                 validate: Callable[[str], str | None]):
        self.name = name
        self._lark = lark
        self._gbnf = gbnf
        self._validate = validate

    def key(self) -> dict[str, Any]:
        digest = hashlib.sha256((self._lark + "\0" + self._gbnf).encode()).hexdigest()[:16]
        return {"kind": self.kind, "name": self.name, "sha256": digest}

    def describe(self) -> str:
        return f"Grammar({self.name})"

    def lark(self) -> str:
        return self._lark

    def gbnf(self) -> str:
        return self._gbnf

    def validate(self, text: str) -> str | None:
        try:
            return self._validate(text)
        except Exception as e:  # a validator bug must not pass a reply through
            return f"validator raised {type(e).__name__}: {e}"

    def parse(self, text: str) -> str:
        err = self.validate(text)
        if err is not None:
            raise ValueError(err)
        return text



def constraint_key(constraint: Constraint | None) -> dict[str, Any] | None:
    return None if constraint is None else constraint.key()
