"""Echoed user values and file names in messages: cut to one short line. Standard library only:
the command line formats its errors with these before any heavy import (rcvsim.cli)."""

from __future__ import annotations

from typing import Any

# Echoed user values and file names are cut here so every message stays one short line.
SHOWN_CHARS_MAX = 60
PATH_CHARS_MAX = 160
MESSAGE_CHARS_MAX = 300     # a whole error message on a terminal or in a sweep row


def shown(value: Any) -> str:
    """repr(value), cut to SHOWN_CHARS_MAX characters (with an ellipsis)."""
    try:
        text = repr(value)
    except ValueError:   # an integer beyond Python's 4300-digit str() limit
        text = f"<an integer of {value.bit_length()} bits>" if isinstance(value, int) else "<unprintable>"
    return cut(text)


def unshown_value(text: str) -> str:
    """What a message says of a value read from a user's file instead of quoting it (a file's
    contents are not echoed: the path may name a file the message's reader should not see)."""
    return "an empty value" if not text.strip() else f"a value of {len(text)} characters, not shown"


def cut(text: str, *, limit: int = SHOWN_CHARS_MAX) -> str:
    """text cut to `limit` characters (with an ellipsis), line breaks escaped."""
    text = text if len(text) <= limit else text[:limit] + "…"
    return text.replace("\r", "\\r").replace("\n", "\\n")


def one_line(text: str, *, limit: int = MESSAGE_CHARS_MAX) -> str:
    """text with every run of whitespace (line breaks too) as one space, cut to `limit`
    characters (the last one an ellipsis)."""
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:limit - 1] + "…"
