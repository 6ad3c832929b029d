"""Text from a log, made safe to print: a hostile log's episode id, task or topic name
must not clear the screen, set the terminal's title or plant a hyperlink."""

from __future__ import annotations

import re

# C0 and C1 controls, DEL, and the bidirectional overrides that reorder what is shown.
_UNSAFE = re.compile("[\x00-\x1f\x7f-\x9f\u061c\u200e\u200f\u202a-\u202e\u2066-\u2069]")


def printable(value: object) -> str:
    """`str(value)` with every control character as a visible escape (``\\x1b``, ``\\n``…):
    one line, nothing a terminal acts on."""
    return _UNSAFE.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), str(value))


def for_console(value: object) -> str:
    """`printable`, with rich's markup escaped too (for text a rich console prints)."""
    from rich.markup import escape
    return escape(printable(value))
