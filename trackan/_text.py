"""Text that came from a log is untrusted: one rule for printing or embedding it.

A topic name, a message type, a warning or a metadata value can hold anything a recorder (or a
hostile user) put there: terminal escape sequences, newlines that forge extra output lines,
bidirectional overrides that reorder what a reader sees, or megabytes of one name. `clean`
makes such a text safe to show on a terminal or in a page:

* control characters (C0, DEL, C1), line and paragraph separators and the bidirectional
  overrides/isolates are replaced by visible escapes (``\\x1b``, ``\\n``, ``\\u202e``), so the
  text stays one line and shows what was there;
* a text longer than ``limit`` characters is cut and says how long it was:
  ``abc… (6,291,456 characters)``.

HTML escaping is separate (`html.escape` after `clean`); JSON output escapes control
characters itself and only needs the cut (`cut`).
"""

from __future__ import annotations

import re

__all__ = ["TEXT_LIMIT", "clean", "cut"]

#: Characters of one text shown at most (a topic name, a warning, a path, an error message).
TEXT_LIMIT = 1000

_UNSAFE = re.compile("[\x00-\x1f\x7f-\x9f\u061c\u200e\u200f\u2028\u2029\u202a-\u202e"
                     "\u2066-\u2069]")
_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _escape(m: re.Match[str]) -> str:
    ch = m.group()
    if ch in _NAMED:
        return _NAMED[ch]
    code = ord(ch)
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


def cut(text: str, limit: int = TEXT_LIMIT) -> str:
    """``text`` cut to ``limit`` characters, with its full length said when cut."""
    if len(text) <= limit:
        return text
    return f"{text[:limit]}… ({len(text):,} characters)"


def clean(text: object, limit: int = TEXT_LIMIT) -> str:
    """``str(text)`` safe for one line of a terminal or a page (module docstring)."""
    s = str(text)
    n = len(s)
    if n > limit:  # cut first: a 6 MB name is not scanned, and its escapes do not count
        s = s[:limit]
    s = _UNSAFE.sub(_escape, s)
    return f"{s}… ({n:,} characters)" if n > limit else s
