"""Writing grammar text, in Lark (llguidance) and GBNF (llama.cpp): literals and the
bounded free-text section. Below both the backends' constraints and the rule language's
grammar, so that neither layer depends on the other for them."""

from __future__ import annotations

import json


def lark_literal(s: str) -> str:
    """A Lark/llguidance string literal (JSON escaping is what llguidance accepts)."""
    return json.dumps(s, ensure_ascii=False)


def gbnf_literal(s: str) -> str:
    """A GBNF string literal: escape backslash, quote and control characters."""
    out = []
    for ch in s:
        if ch == "\\":
            out.append("\\\\")
        elif ch == '"':
            out.append('\\"')
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\r":
            out.append("\\r")
        elif ch == "\t":
            out.append("\\t")
        elif ord(ch) < 0x20:
            out.append(f"\\x{ord(ch):02x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def section_text_term(name: str, bound: int, form: str) -> str:
    """The grammar rule of one bounded free-text section, `form` "lark" or "gbnf": 1 to
    `bound` characters, no square brackets, not opening with whitespace or "(", closed by
    a newline (see SectionReply). Shared by SectionReply, the rule-reply grammar and the
    critic's grammar."""
    if form == "lark":
        return f"{name}: /[^\\[\\]\\s(][^\\[\\]]{{0,{bound - 1}}}\\n/"
    return f"{name} ::= [^\\[\\] \\t\\n\\r(] [^\\[\\]]{{0,{bound - 1}}} \"\\n\""
