"""How text recall ranks what it finds: which descriptions count, recency weighting, hit order.

Why: ``score = similarity * 0.5 ** (age / half_life_s)`` over the descriptions that match
well enough (and whose attributes agree with the query, :mod:`perception.memory.attributes`)
is the memory's one judgement; it is pure arithmetic, testable without a database or an
embedding model.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from perception.memory.records import SOURCES, TIER_WEIGHT, MemoryHit
from perception.params import require_positive_finite


def recency_weight(age_s: float, half_life_s: float) -> float:
    """``0.5 ** (age / half_life)``; an age below zero (a clock reset) counts as zero."""
    return 0.5 ** (max(0.0, age_s) / half_life_s)


def tier_score(source: str, age_s: float, half_life_s: float) -> float:
    """How a sighting ranks in recall across tiers: ``TIER_WEIGHT[source] * recency_weight(age)``."""
    return TIER_WEIGHT[source] * recency_weight(age_s, half_life_s)


def best_descriptions(similarities: np.ndarray, min_similarity: float, margin: Optional[float],
                      max_descriptions: int, allowed: Optional[np.ndarray] = None) -> list[int]:
    """Indices of the descriptions a query looks at, most similar first (ties: the older first).

    Args:
        similarities: the query's similarity to each stored description (not empty).
        min_similarity: descriptions less similar are ignored.
        margin: when given, so are those more than this below the best allowed match.
        max_descriptions: how many at most.
        allowed: one bool per description; the others are never looked at, and the best
            match the margin counts from is the best allowed one
            (:func:`perception.memory.attributes.agreeing`). Default: all.
    """
    candidates = np.arange(similarities.size) if allowed is None else np.flatnonzero(allowed)
    if candidates.size == 0:
        return []
    threshold = min_similarity
    if margin is not None:
        threshold = max(threshold, float(similarities[candidates].max()) - margin)
    order = candidates[np.argsort(-similarities[candidates], kind="stable")][:max_descriptions]
    return [int(i) for i in order if similarities[i] >= threshold]


def best_hits(hits: Sequence[MemoryHit], k: int) -> list[MemoryHit]:
    """The ``k`` best hits, best score first (ties: newer first, then higher id)."""
    return sorted(hits, key=lambda h: (-h.score, -h.observation.stamp, -h.observation.id))[:k]


def check_query(text: str, k: int, half_life_s: float, source: Optional[str]) -> None:
    if not isinstance(text, str) or not text.strip():
        raise ValueError("a memory query needs non-empty text")
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k!r}")
    require_positive_finite("half_life_s", half_life_s)
    if source is not None and source not in SOURCES:
        raise ValueError(f"unknown source {source!r} (known: {', '.join(SOURCES)})")
