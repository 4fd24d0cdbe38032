"""How text recall ranks what it finds: recency weighting and the query checks.

Why: ``score = similarity * 0.5 ** (age / half_life_s)`` is the memory's one judgement; it
is pure arithmetic, testable without a database or an embedding model.
"""

from __future__ import annotations

from typing import Optional

from perception.memory.records import SOURCES
from perception.params import require_positive_finite


def recency_weight(age_s: float, half_life_s: float) -> float:
    """``0.5 ** (age / half_life)``; an age below zero (a clock reset) counts as zero."""
    return 0.5 ** (max(0.0, age_s) / half_life_s)


def check_query(text: str, k: int, half_life_s: float, source: Optional[str]) -> None:
    if not isinstance(text, str) or not text.strip():
        raise ValueError("a memory query needs non-empty text")
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k!r}")
    require_positive_finite("half_life_s", half_life_s)
    if source is not None and source not in SOURCES:
        raise ValueError(f"unknown source {source!r} (known: {', '.join(SOURCES)})")
