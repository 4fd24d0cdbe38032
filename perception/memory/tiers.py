"""Recall across evidence tiers, and the places known to hold something else.

Why a module of its own: which remembered sighting a mission goes to first is a judgement
over three tiers (``perception.memory.records.SOURCES``: a detector track, the VLM's words,
a verified target), their age and the attributes of their words; it reads the store's rows
but is not how they are stored. :class:`TieredRecall` is a base of
:class:`perception.memory.store.SpatialMemory`, whose connection and description cache it uses.
"""

from __future__ import annotations

from typing import Optional

from perception.memory.attributes import attribute_conflict
from perception.memory.ranking import check_query, tier_score
from perception.memory.records import SOURCES, MemoryHit, MemoryRecord
from perception.memory.rows import OBS_COLUMNS, reads, row_to_observation
from perception.geometry import near_any
from perception.params import require_count, require_positive_finite


class TieredRecall:
    """:meth:`recall` and :meth:`known_others`, on the store's rows (a base of ``SpatialMemory``)."""

    @reads
    def recall(self, query: str, now: float, label: Optional[str] = None, min_similarity: Optional[float] = None,
               margin: float = 0.05, half_life_s: float = 3600.0, same_place_m: float = 0.5) -> Optional[MemoryHit]:
        """The best place to look for ``query``, from any evidence tier, or None.

        Each tier offers its latest sighting (not stale) that agrees with the words — verified
        ones among the descriptions within ``margin`` of the best match (as
        :meth:`latest_verified`), the VLM's names among all that agree, the detector's tracks of
        class ``label`` (a class says nothing against the words) — and whose place is not known
        to hold something else: where the surest, then latest, named or verified sighting
        within ``same_place_m`` disagrees with the words (that ball was named green once, and
        later verified blue: it is the blue ball), the sighting is passed over. The hit whose
        ``TIER_WEIGHT * 0.5 ** (age / half_life_s)`` is highest wins (ties: the higher tier): a
        verified sighting beats the VLM's passing words, which beat a bare detector class,
        unless they are much older. Only a verified hit is an answer; the others are places to
        look first (``MemoryRecord.verified``), and the mission verifies there.

        Args:
            query: the user's words.
            now: robot-clock seconds (ages are ``now - stamp``).
            label: the detector class (None: the detector tier is not asked).
            min_similarity: the least text similarity that counts (default: the embedder's).
            margin: see :meth:`latest_verified`.
            half_life_s: a sighting this old counts half.
            same_place_m: sightings this near (planar) are of one place.

        Returns:
            A :class:`MemoryHit` whose ``score`` is the ranking's, or None.
        """
        check_query(query, 1, half_life_s, None)
        require_positive_finite("same_place_m", same_place_m)
        offers: list[MemoryHit] = []
        # The VLM's words are its own phrasing ("red sports ball" for "red ball"): any that agree
        # count, not only those within the margin of the user's own words.
        for source, source_margin in (("vlm_verified", margin), ("vlm_named", None)):
            for hit in self._agreeing_of_source(query, source, min_similarity, source_margin, label):
                if self._place_agrees(hit.observation, query, same_place_m):
                    offers.append(hit)
                    break
        if label is not None:
            sql = (f"SELECT {OBS_COLUMNS} FROM observations o JOIN descriptions d ON d.id = o.description_id "
                   "WHERE o.label = ? AND o.source = 'yolo' AND o.stale = 0 ORDER BY o.stamp DESC, o.id DESC LIMIT 64")
            for row in self._db.execute(sql, (label,)).fetchall():
                track = row_to_observation(row)
                if self._place_agrees(track, query, same_place_m):
                    offers.append(MemoryHit(track, 0.0, 0.0))
                    break
        if not offers:
            return None
        ranked = [MemoryHit(h.observation, h.similarity, tier_score(h.observation.source, now - h.observation.stamp,
                                                                    half_life_s)) for h in offers]
        return max(ranked, key=lambda h: (h.score, SOURCES.index(h.observation.source), h.observation.stamp))

    def _authority(self, x: float, y: float, same_place_m: float) -> Optional[MemoryRecord]:
        """The surest, then latest, not-stale named or verified sighting within ``same_place_m``."""
        words = [o for o in self.query_near(x, y, same_place_m) if o.source != "yolo"]
        return max(words, key=lambda o: (SOURCES.index(o.source), o.stamp, o.id), default=None)

    def _place_agrees(self, record: MemoryRecord, query: str, same_place_m: float) -> bool:
        authority = self._authority(record.position[0], record.position[1], same_place_m)
        return authority is None or not attribute_conflict(authority.description, query)

    @reads
    def known_others(self, query: str, label: str, same_place_m: float = 0.5,
                     min_views: int = 1) -> list[MemoryRecord]:
        """Places where the VLM named or verified something of class ``label`` that is not ``query``.

        A place is one where the surest, then latest, not-stale ``vlm_named`` or
        ``vlm_verified`` sighting (the rule of :meth:`recall`) has words that disagree with the
        query (``attribute_conflict``: "purple sports ball" for "red ball"); a ball the model
        named purple once and that was verified red later is the red ball. What memory says is
        evidence against, not a verdict: the object may have been put down where another was,
        and the VLM's passing words may be wrong.

        Args:
            query: the user's words.
            label: the detector class.
            same_place_m: sightings this near (planar) are of one place.
            min_views: the place counts only where this many not-stale named sightings there
                disagree with the query (``behaviours.note_sightings`` writes the same words
                again only from another viewpoint), or a verified one says what it holds: 2 is
                the firm doubt of a candidate named something else from two views, 1 any.

        Returns:
            The sighting that says what each place holds, newest place first.
        """
        check_query(query, 1, 1.0, None)
        require_positive_finite("same_place_m", same_place_m)
        require_count("min_views", min_views, 1)
        sql = (f"SELECT {OBS_COLUMNS} FROM observations o JOIN descriptions d ON d.id = o.description_id "
               "WHERE o.label = ? AND o.source IN ('vlm_named', 'vlm_verified') AND o.stale = 0 "
               "ORDER BY o.stamp DESC, o.id DESC")
        places: list[MemoryRecord] = []
        for record in (row_to_observation(r) for r in self._db.execute(sql, (label,)).fetchall()):
            if near_any(record.position, [p.position for p in places], same_place_m):
                continue
            authority = self._authority(record.position[0], record.position[1], same_place_m)
            if authority is None or not attribute_conflict(authority.description, query):
                continue
            if authority.source != "vlm_verified" and min_views > 1:
                named = self.query_near(authority.position[0], authority.position[1], same_place_m, label=label,
                                        source="vlm_named")
                against = [o for o in named if attribute_conflict(o.description, query)]
                if len(against) < min_views:
                    continue
            places.append(authority)
        return places
