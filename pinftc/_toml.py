"""A small TOML emitter for the files pinftc writes (``best.toml``): strings, keys, comments.

No TOML writer is a dependency, and text pinftc did not choose (a scenario's name, a path,
the command line) must never become TOML syntax: every string is written escaped, so a
name holding a newline and ``[controllers.x]`` is one string value or one comment line,
never a table. Each function's output parses back (``tomllib``) to exactly its input.
"""

from __future__ import annotations

import re

from pinftc.errors import ParameterError

__all__ = ["toml_comment", "toml_key", "toml_string"]

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_SHORT = {"\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r", '"': '\\"', "\\": "\\\\"}


def _hidden(ch: str) -> bool:
    """Characters escaped even where TOML allows them: controls and line/paragraph breaks."""
    code = ord(ch)
    return code < 0x20 or 0x7F <= code <= 0x9F or code in (0x2028, 0x2029)


def _surrogate(ch: str) -> bool:
    return 0xD800 <= ord(ch) <= 0xDFFF


def toml_string(text: str) -> str:
    r"""``text`` as a TOML basic string (``"..."``), every special character escaped.

    Quotes, backslashes, control characters (C0, DEL, C1) and U+2028/U+2029 are escaped
    (``\n``, ``\u0085``...); other Unicode is written as is.

    Raises:
        ParameterError: ``text`` is not a ``str``, or holds a lone surrogate (e.g. an
            undecodable byte of a file name), which no TOML string can hold.
    """
    if not isinstance(text, str):
        raise ParameterError("TOML string", text, "a str")
    out = []
    for ch in text:
        if ch in _SHORT:
            out.append(_SHORT[ch])
        elif _surrogate(ch):
            raise ParameterError(
                "TOML string", text, "text without lone surrogates (undecodable bytes)"
            )
        elif _hidden(ch):
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_key(name: str) -> str:
    """``name`` as a TOML key: bare when it is ``[A-Za-z0-9_-]+``, else a quoted string."""
    if isinstance(name, str) and _BARE_KEY.fullmatch(name):
        return name
    return toml_string(name)


def toml_comment(text: str) -> str:
    r"""``text`` as one TOML comment line (``# ...``), without the newline.

    Characters a comment may not hold, or that would end or hide the line (controls, line
    breaks, lone surrogates), are shown as ``\uXXXX``, and backslashes as ``\\``, so the
    comment reads back as the text with those escapes and nothing after it is TOML.
    """
    shown = []
    for ch in str(text):
        if ch == "\\":
            shown.append("\\\\")
        elif ch == "\t":
            shown.append(ch)
        elif _hidden(ch) or _surrogate(ch):
            shown.append(f"\\u{ord(ch):04X}")
        else:
            shown.append(ch)
    return "# " + "".join(shown)
