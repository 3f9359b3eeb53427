"""Text from files a user did not write (rule names and descriptions, error messages
quoting a file) reaches the terminal, where a raw escape sequence would act (an OSC
sequence in a downloaded rule sets the window title)."""

from __future__ import annotations


def safe(text: object) -> str:
    """`text` on one line, every control character written as its escape (`\\x1b`)."""
    line = " ".join(str(text).splitlines())
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in line)
