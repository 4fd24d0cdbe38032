"""Recall across evidence tiers, and the places known to hold something else.

Why a module of its own: which remembered sighting a mission goes to first is a judgement
over three tiers (``perception.memory.records.SOURCES``: a detector track, the VLM's words,
a verified target), their age and the attributes of their words; it reads the store's rows
but is not how they are stored. :class:`TieredRecall` is a base of
:class:`perception.memory.store.SpatialMemory`, whose connection and description cache it uses.
"""

from __future__ import annotations

import math
from typing import Optional

from perception.memory.attributes import attribute_conflict
from perception.memory.ranking import check_query, tier_score
from perception.memory.records import SOURCES, MemoryHit
from perception.memory.rows import OBS_COLUMNS, reads, row_to_observation
from perception.params import require_positive_finite


class TieredRecall:
    """:meth:`recall` and :meth:`known_others`, on the store's rows (a base of ``SpatialMemory``)."""

    @reads
    def recall(self, query: str, now: float, label: Optional[str] = None, min_similarity: Optional[float] = None,
               margin: float = 0.05, half_life_s: float = 3600.0, same_place_m: float = 0.5) -> Optional[MemoryHit]:
        """The best place to look for ``query``, from any evidence tier, or None.

        Each tier offers its best sighting (not stale): a verified one as :meth:`latest_verified`
        picks it (the latest among the descriptions that agree with the words, within ``margin``
        of the best match), the latest the VLM named in words that agree, and of the detector's
        tracks of class ``label`` the latest, unless the VLM named or verified something that
        disagrees with the words within ``same_place_m`` of it (that ball is known to be another
        colour). The hit
        whose ``TIER_WEIGHT * 0.5 ** (age / half_life_s)`` is highest wins (ties: the higher
        tier): a verified sighting beats the VLM's passing words, which beat a bare detector
        class, unless they are much older. Only a verified hit is an answer; the others are
        places to look first (``MemoryRecord.verified``), and the mission verifies there.

        Args:
            query: the user's words.
            now: robot-clock seconds (ages are ``now - stamp``).
            label: the detector class (None: the detector tier is not asked).
            min_similarity: the least text similarity that counts (default: the embedder's).
            margin: see :meth:`latest_verified`.
            half_life_s: a sighting this old counts half.
            same_place_m: how near a sighting that disagrees must be to rule out a detector track.

        Returns:
            A :class:`MemoryHit` whose ``score`` is the ranking's, or None.
        """
        check_query(query, 1, half_life_s, None)
        require_positive_finite("same_place_m", same_place_m)
        offers: list[MemoryHit] = []
        # The VLM's words are its own phrasing ("red sports ball" for "red ball"): any that agree
        # count, not only those within the margin of the user's own words.
        for source, source_margin in (("vlm_verified", margin), ("vlm_named", None)):
            hit = self._latest_of_source(query, source, min_similarity, source_margin, label)
            if hit is not None:
                offers.append(hit)
        if label is not None:
            track = self._latest_track_not_ruled_out(query, label, same_place_m)
            if track is not None:
                offers.append(track)
        if not offers:
            return None
        ranked = [MemoryHit(h.observation, h.similarity, tier_score(h.observation.source, now - h.observation.stamp,
                                                                    half_life_s)) for h in offers]
        return max(ranked, key=lambda h: (h.score, SOURCES.index(h.observation.source), h.observation.stamp))

    @reads
    def known_others(self, query: str, label: str, same_place_m: float = 0.5) -> list[tuple[float, float, float]]:
        """Places where the VLM named or verified something of class ``label`` that is not ``query``.

        Each is the latest not-stale ``vlm_named`` or ``vlm_verified`` sighting of its place
        whose words disagree with the query (``attribute_conflict``: "purple sports ball" for
        "red ball"), unless another such sighting within ``same_place_m`` agrees with it (the
        model named that ball red once, purple once: it is not known to be another). A search
        looks there last, not never: the object may have been put down where another was.

        Returns:
            World points, newest first.
        """
        check_query(query, 1, 1.0, None)
        require_positive_finite("same_place_m", same_place_m)
        sql = (f"SELECT {OBS_COLUMNS} FROM observations o JOIN descriptions d ON d.id = o.description_id "
               "WHERE o.label = ? AND o.source IN ('vlm_named', 'vlm_verified') AND o.stale = 0 "
               "ORDER BY o.stamp DESC, o.id DESC")
        named = [row_to_observation(r) for r in self._db.execute(sql, (label,)).fetchall()]
        places: list[tuple[float, float, float]] = []
        for record in named:
            near = [o for o in named if math.hypot(o.position[0] - record.position[0],
                                                   o.position[1] - record.position[1]) <= same_place_m]
            if any(not attribute_conflict(o.description, query) for o in near):
                continue
            if not any(math.hypot(p[0] - record.position[0], p[1] - record.position[1]) <= same_place_m
                       for p in places):
                places.append(record.position)
        return places

    def _latest_track_not_ruled_out(self, query: str, label: str, same_place_m: float) -> Optional[MemoryHit]:
        sql = (f"SELECT {OBS_COLUMNS} FROM observations o JOIN descriptions d ON d.id = o.description_id "
               "WHERE o.label = ? AND o.source = 'yolo' AND o.stale = 0 ORDER BY o.stamp DESC, o.id DESC LIMIT 64")
        for row in self._db.execute(sql, (label,)).fetchall():
            track = row_to_observation(row)
            near = self.query_near(track.position[0], track.position[1], same_place_m)
            if any(o.source != "yolo" and attribute_conflict(o.description, query) for o in near):
                continue
            return MemoryHit(track, 0.0, 0.0)
        return None
