"""What the memory keeps and returns: one remembered sighting, a query hit, and the input checks.

Why: these are the values callers hold (leaves put a hit on the blackboard); they do not
depend on SQLite, so they live apart from the store.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

#: The evidence tiers, weakest first: a detector track that lasted (its class only), the VLM's
#: own words for what it saw (asked what the object is), a target the VLM verified.
SOURCES = ("yolo", "vlm_named", "vlm_verified")
#: How much a tier counts in recall (``SpatialMemory.recall``): a verified answer beats the VLM's
#: passing words, which beat a detector class that says nothing of colour.
TIER_WEIGHT = {"yolo": 0.25, "vlm_named": 0.6, "vlm_verified": 1.0}


@dataclass(frozen=True)
class MemoryRecord:
    """One remembered sighting.

    Attributes:
        id: row id in the store.
        label: detector class (``"sports ball"``).
        description: the words it was found by (``"red ball"``).
        position: ``(x, y, z)`` in ``frame``, metres.
        stamp: robot-clock seconds when it was seen.
        source: the evidence tier, one of :data:`SOURCES`.
        confidence: in [0, 1].
        stale: True once someone looked there and it was gone.
        frame: the position's frame.
    """

    id: int
    label: str
    description: str
    position: tuple[float, float, float]
    stamp: float
    source: str
    confidence: float
    stale: bool = False
    frame: str = "world"

    @property
    def xy(self) -> tuple[float, float]:
        return self.position[0], self.position[1]

    @property
    def verified(self) -> bool:
        """Whether the VLM verified it: only then is it an answer, else a place to look first."""
        return self.source == "vlm_verified"


@dataclass(frozen=True)
class MemoryHit:
    """An observation found by a text query, with how well it matched."""

    observation: MemoryRecord
    similarity: float
    score: float


def validated(label: str, description: str, position: Sequence[float], stamp: float, source: str,
               confidence: float, frame: str = "world") -> tuple:
    if not isinstance(label, str) or not label.strip():
        raise ValueError("an observation needs a non-empty label")
    if not isinstance(description, str) or not description.strip():
        raise ValueError("an observation needs a non-empty description")
    if source not in SOURCES:
        raise ValueError(f"unknown source {source!r} (known: {', '.join(SOURCES)})")
    try:
        x, y, z = (float(v) for v in position)
    except (TypeError, ValueError):
        raise ValueError(f"position must be (x, y, z), got {position!r}") from None
    if not all(math.isfinite(v) for v in (x, y, z)):
        raise ValueError(f"position must be finite, got {position!r}")
    if not math.isfinite(float(stamp)):
        raise ValueError(f"stamp must be finite, got {stamp!r}")
    if not (0.0 <= float(confidence) <= 1.0):
        raise ValueError(f"confidence must be in [0, 1], got {confidence!r}")
    if not isinstance(frame, str) or not frame.strip():
        raise ValueError("frame must be a non-empty string")
    return label.strip(), description.strip(), (x, y, z), float(stamp), source, float(confidence), frame.strip()
