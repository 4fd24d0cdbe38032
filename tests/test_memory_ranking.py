"""The memory's ranking as pure functions: which descriptions a query looks at, and hit order."""

from __future__ import annotations

import numpy as np

from perception.memory import MemoryHit, MemoryRecord
from perception.memory.ranking import best_descriptions, best_hits


def _hit(id_: int, stamp: float, score: float) -> MemoryHit:
    record = MemoryRecord(id=id_, label="sports ball", description="red ball", position=(0.0, 0.0, 0.0),
                          stamp=stamp, source="vlm_verified", confidence=0.9)
    return MemoryHit(record, similarity=score, score=score)


def test_descriptions_below_the_threshold_are_left_out_best_first():
    sims = np.array([0.2, 0.9, 0.5, 0.9], dtype=np.float32)
    assert best_descriptions(sims, 0.4, None, 10) == [1, 3, 2]  # the tie keeps the older description first
    assert best_descriptions(sims, 0.4, None, 2) == [1, 3]


def test_a_margin_keeps_only_descriptions_near_the_best_match():
    sims = np.array([0.80, 0.78, 0.70], dtype=np.float32)
    assert best_descriptions(sims, 0.1, 0.05, 10) == [0, 1]
    assert best_descriptions(sims, 0.79, 0.5, 10) == [0]  # the threshold still holds under a wide margin


def test_hits_by_score_then_newer_then_higher_id():
    hits = [_hit(1, 10.0, 0.5), _hit(2, 20.0, 0.9), _hit(3, 20.0, 0.5), _hit(4, 20.0, 0.5)]
    assert [h.observation.id for h in best_hits(hits, 3)] == [2, 4, 3]
