"""Parameter checks shared by every leaf, model wrapper and command.

Why: a mistyped gain or rate should fail where it is given, with the owner, the name and
the value in one line, not ticks later as a robot that spins or never stops. The same
"must be > 0" test was written out two dozen times with slightly different wording; these
helpers keep one wording and one rule: NaN fails every check (``not nan > 0``), and a
``bool`` is refused as a number (``True > 0`` holds, but ``rate_hz=True`` is a mistake).
"""

from __future__ import annotations

import math
from numbers import Integral, Real
from typing import Optional


def _label(name: str, owner: Optional[str]) -> str:
    return f"{owner} {name}" if owner else name


def _number(name: str, value: object, owner: Optional[str]) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"{_label(name, owner)} must be a number, got {value!r}")
    return float(value)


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
