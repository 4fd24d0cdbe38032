"""Parameter checks shared by every leaf, model wrapper and command.

Why: a mistyped gain or rate should fail where it is given, with the owner, the name and
the value in one line, not ticks later as a robot that spins or never stops. The same
"must be > 0" test was written out two dozen times with slightly different wording; these
helpers keep one wording and one rule: NaN fails every check (``not nan > 0``), and a
``bool`` is refused as a number (``True > 0`` holds, but ``rate_hz=True`` is a mistake).
"""

from __future__ import annotations

import math
import unicodedata
from numbers import Integral, Real
from typing import Optional


def _label(name: str, owner: Optional[str]) -> str:
    return f"{owner} {name}" if owner else name


def _number(name: str, value: object, owner: Optional[str]) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"{_label(name, owner)} must be a number, got {value!r}")
    try:
        return float(value)
    except OverflowError:  # an int or Fraction beyond a float: as far out as infinity
        return math.inf if value > 0 else -math.inf


def require_number(name: str, value: object, owner: Optional[str] = None) -> float:
    """Returns ``value`` as a float if it is a number (NaN and infinity included; a bool is not).

    Raises:
        ValueError: ``"<owner> <name> must be a number, got <value>"``.
    """
    return _number(name, value, owner)


def require_positive(name: str, value: object, owner: Optional[str] = None) -> float:
    """Returns ``value`` as a float if it is a number > 0 (NaN fails, infinity passes).

    Args:
        name: the parameter's name, as the caller spells it.
        value: what was given.
        owner: the leaf or class it belongs to, for the message (e.g. ``"Detect"``).

    Raises:
        ValueError: ``"<owner> <name> must be > 0, got <value>"``.
    """
    number = _number(name, value, owner)
    if not number > 0:
        raise ValueError(f"{_label(name, owner)} must be > 0, got {value!r}")
    return number


def require_non_negative(name: str, value: object, owner: Optional[str] = None) -> float:
    """Returns ``value`` as a float if it is a number >= 0 (NaN fails, infinity passes).

    Raises:
        ValueError: ``"<owner> <name> must be >= 0, got <value>"``.
    """
    number = _number(name, value, owner)
    if not number >= 0:
        raise ValueError(f"{_label(name, owner)} must be >= 0, got {value!r}")
    return number


def require_finite(name: str, value: object, owner: Optional[str] = None) -> float:
    """Returns ``value`` as a float if it is a finite number.

    Raises:
        ValueError: ``"<owner> <name> must be finite, got <value>"``.
    """
    number = _number(name, value, owner)
    if not math.isfinite(number):
        raise ValueError(f"{_label(name, owner)} must be finite, got {value!r}")
    return number


def require_positive_finite(name: str, value: object, owner: Optional[str] = None) -> float:
    """Returns ``value`` as a float if it is finite and > 0 (a rate, a timeout, a size).

    Raises:
        ValueError: ``"<owner> <name> must be finite and > 0, got <value>"``.
    """
    number = _number(name, value, owner)
    if not (math.isfinite(number) and number > 0):
        raise ValueError(f"{_label(name, owner)} must be finite and > 0, got {value!r}")
    return number


def require_fraction(name: str, value: object, owner: Optional[str] = None) -> float:
    """Returns ``value`` as a float if it is a number in [0, 1] (a score, a probability).

    Raises:
        ValueError: ``"<owner> <name> must be in [0, 1], got <value>"``.
    """
    number = _number(name, value, owner)
    if not 0.0 <= number <= 1.0:
        raise ValueError(f"{_label(name, owner)} must be in [0, 1], got {value!r}")
    return number


def require_count(name: str, value: object, minimum: int = 1, owner: Optional[str] = None) -> int:
    """Returns ``value`` if it is an integer >= ``minimum`` (a count of hits, votes, tokens).

    A float, even a whole one, is refused: ``min_hits=2.0`` is a number given where a count
    was meant, and so is a ``bool``.

    Raises:
        ValueError: ``"<owner> <name> must be an integer >= <minimum>, got <value>"``.
    """
    if isinstance(value, bool) or not isinstance(value, Integral) or value < minimum:
        raise ValueError(f"{_label(name, owner)} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def require_between(name: str, value: object, low: float, high: float, unit: str = "",
                    owner: Optional[str] = None) -> float:
    """Returns ``value`` as a float if it is a number in the closed range ``[low, high]``.

    Why: "> 0" alone lets ``1e9`` m/s and ``1e-300`` s through; a parameter a person sets has
    a range inside which it means something, and outside it is a mistake (NaN and infinity
    are outside every range).

    Args:
        name: the parameter's name, as the caller spells it.
        value: what was given.
        low, high: the range's ends, both included.
        unit: for the message (``"m/s"``).
        owner: the leaf or class it belongs to, for the message.

    Raises:
        ValueError: ``"<owner> <name> must be in [<low>, <high>] <unit>, got <value>"``.
    """
    number = _number(name, value, owner)
    if not low <= number <= high:
        raise ValueError(f"{_label(name, owner)} must be in {span(low, high, unit)}, got {short_repr(value)}")
    return number


def span(low: float, high: float, unit: str = "") -> str:
    """``"[0.3, 1.5] m"``: a closed range as the messages and the documentation write it."""
    return f"[{low:g}, {high:g}]" + (f" {unit}" if unit else "")


def short_repr(value: object) -> str:
    """``value`` as a message quotes it: its repr, at most 40 characters (an int may have thousands of digits)."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


#: Longest mission query, characters: the bound of a scenario file's ``query`` and of the
#: commander's ``description`` (a noun phrase such as "red fire extinguisher", not a paragraph).
MAX_QUERY_CHARS = 200

#: Unicode's bidirectional controls (property Bidi_Control): they reorder what a terminal or a
#: log shows without being seen, so a query could read differently from what the VLM is sent.
_BIDI_CONTROLS = frozenset("\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069")


def require_query(value: object, name: str = "query", max_chars: int = MAX_QUERY_CHARS) -> str:
    """Returns ``value`` unchanged if it is usable as the user's words for a mission.

    Why: the query is pasted into every VLM prompt, stored in spatial memory and printed in
    one-line logs and traces. A tab, a newline, an escape sequence or a NUL would split or
    forge those lines (or be cut at a C boundary), and 100,000 characters would be sent to the
    VLM on every call; neither is a description of an object. Refused are: a non-string,
    text with nothing but white space, text longer than ``max_chars``, and any C0/C1 control
    character, surrogate, line or paragraph separator or bidirectional control. Other format
    characters are kept: the zero-width (non-)joiner is part of words in Persian and in Indic
    scripts.

    Args:
        value: what was given.
        name: the parameter's name, for the message (``"query"``, ``"--query"``, ``"sentence"``).
        max_chars: the longest text accepted.

    Raises:
        ValueError: one line naming ``name``, what is wrong and where (``"query must not contain
            control characters, got U+0007 at index 3"``); the text itself is never echoed whole.
    """
    if not isinstance(value, str):
        raise ValueError(f"{name} must be text, got {type(value).__name__}")
    if not value.strip():
        raise ValueError(f"{name} must not be empty or only white space")
    if len(value) > max_chars:
        raise ValueError(f"{name} must be at most {max_chars} characters, got {len(value)}")
    for index, char in enumerate(value):
        if unicodedata.category(char) in ("Cc", "Cs", "Zl", "Zp") or char in _BIDI_CONTROLS:
            raise ValueError(f"{name} must not contain control characters, got U+{ord(char):04X} at index {index}")
    return value
