"""The one grammar of a number written as text: command-line values, CSV cells, disturbance
specs and realism settings all read numbers through :func:`parse_float` and :func:`parse_int`.

A float is an ASCII decimal, ``[+-]digits[.digits][e[+-]digits]`` (or ``inf``, ``infinity``,
``nan``, which the callers' range checks then accept or refuse); an integer is
``[+-]digits``. No underscores (``1_0``), no hex (``0x10``), no digits of other scripts
(the Arabic-Indic ``١``, which Python's ``float`` reads as 1), no inner spaces. Surrounding
ASCII blanks are ignored.
"""

from __future__ import annotations

import re

from ..exceptions import InvalidArgumentError

__all__ = ["parse_float", "parse_int", "FLOAT_GRAMMAR", "INT_GRAMMAR", "MAX_DIGITS"]

#: a float as text (matched whole, ASCII only)
FLOAT_GRAMMAR = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
                           r"|[+-]?(?:inf|infinity|nan)", re.IGNORECASE | re.ASCII)
#: an integer as text (matched whole, ASCII only)
INT_GRAMMAR = re.compile(r"[+-]?[0-9]+", re.ASCII)
#: the longest number accepted as text [characters]
MAX_DIGITS = 400
_BLANKS = " \t\r\n\f\v"


def _text(text: object, kind: str) -> str:
    if not isinstance(text, str):
        raise InvalidArgumentError(f"expected {kind} as text, got {text!r}")
    s = text.strip(_BLANKS)
    if len(s) > MAX_DIGITS:
        raise InvalidArgumentError(f"expected {kind}, got {len(s)} characters (at most "
                                   f"{MAX_DIGITS})")
    return s


def parse_float(text: str) -> float:
    """``text`` as a float, by the one grammar (see the module's docstring).

    Args:
        text: the text, e.g. ``"2.5e-3"``.

    Returns:
        The float (``inf`` or ``nan`` when written so, or when the decimal overflows: the
        caller checks the range).

    Raises:
        InvalidArgumentError: (a ``ValueError``) text outside the grammar; the message quotes
            it.
    """
    s = _text(text, "an ASCII decimal number")
    if not FLOAT_GRAMMAR.fullmatch(s):
        raise InvalidArgumentError(f"expected an ASCII decimal number (no underscores, hex "
                                   f"or other digits), got {text!r}")
    return float(s)


def parse_int(text: str) -> int:
    """``text`` as an integer, by the one grammar: ASCII digits with an optional sign.

    Raises:
        InvalidArgumentError: (a ``ValueError``) text outside the grammar; the message quotes
            it.
    """
    s = _text(text, "an ASCII integer")
    if not INT_GRAMMAR.fullmatch(s):
        raise InvalidArgumentError(f"expected an ASCII integer (digits 0-9, no underscores), "
                                   f"got {text!r}")
    return int(s)
