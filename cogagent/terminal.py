"""Text from files a user did not write (rule names and descriptions, error messages
quoting a file), from a model, a server or the command line reaches the terminal, where a
raw escape sequence would act (an OSC sequence in a downloaded rule sets the window
title, a right-to-left override reverses what follows) and a server's words may hold a
secret (a 400 whose body echoes the request's Authorization header)."""

from __future__ import annotations

import re

MAX_MESSAGE_CHARS = 2000
"""The most of one error message shown: a value quoted from a huge file, or a server's
body, is cut, not printed whole."""
MAX_SERVER_CHARS = 300
"""The most of a server's own words (an error body) quoted: enough for its reason."""

_SECRET = re.compile(
    r"(?P<keep>(?:proxy-)?authorization[\"']?\s*[:=]\s*[\"']?(?:(?:bearer|basic|token)\s+)?"
    r"|\bbearer\s+|\bbasic\s+(?=[A-Za-z0-9+/]{8,})"
    r"|\b(?:api[_-]?key|access[_-]?token|secret|password|token)[\"']?\s*[:=]\s*[\"']?)"
    r"[^\s\"',;}]+"
    r"|\b(?:sk|pk|rk)-[A-Za-z0-9_-]{8,}"
    r"|\b(?:ghp|gho|ghs|hf|xox[abp])[_-][A-Za-z0-9_-]{10,}"
    r"|\beyJ[A-Za-z0-9_-]{8,}\.[A-Za-z0-9_.-]+",
    re.IGNORECASE)
"""What looks like a credential: an Authorization value, a bearer token, `api_key=...`
and the like, and keys by their well-known prefixes (sk-..., ghp_..., a JWT)."""


def safe(text: object, limit: int | None = None) -> str:
    """`text` on one line, every control character written as its escape (`\\x1b`);
    cut to `limit` characters where given."""
    line = " ".join(str(text).splitlines())
    if limit is not None and len(line) > limit:
        line = f"{line[:limit]}... ({len(line) - limit:,} more characters)"
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in line)


def redact(text: object, secrets: tuple[str, ...] = ()) -> str:
    """A server's words as they may be shown: anything that looks like a key, and each of
    `secrets` (the key the request sent) wherever it appears, replaced by [redacted];
    then cut to MAX_SERVER_CHARS and escaped (`safe`)."""
    out = str(text)
    for s in secrets:
        if s and len(s) >= 4:
            out = out.replace(s, "[redacted]")
    out = _SECRET.sub(lambda m: (m.group("keep") or "") + "[redacted]", out)
    return safe(out, MAX_SERVER_CHARS)
