"""Spatial memory: what was seen where, kept in one SQLite file across missions.

Why: a robot that verified the red ball ten minutes ago should go back to where it was
instead of searching blindly. The memory is an embedded SQLite database (one file, WAL
mode, no server), so it survives the process and a crash: every observation whose write
returned is in the file, and a reopened file passes ``PRAGMA integrity_check``.

What is kept per observation: a label (the detector class), a description (the user's
words, e.g. "red ball", the VLM's, or for a bare detector track its class), a world
position and its frame, the robot-clock stamp, the source — the evidence tier: ``yolo`` (a
detector track that lasted), ``vlm_named`` (the VLM's own words when asked what it saw),
``vlm_verified`` (a target the VLM verified) — a confidence, and a stale flag ("looked
there, it was gone"). Descriptions are stored once each with their text embedding
(``perception.text_similarity``), so a text query compares the query against the distinct
descriptions, not against every observation.

Queries:

* :meth:`SpatialMemory.query_text` — best matches for words, recency-weighted:
  ``score = similarity * 0.5 ** (age / half_life_s)``, over the descriptions whose kind,
  colour and size agree with the words (:mod:`~perception.memory.attributes`: a stored
  "red ball" never answers "blue ball", whatever the embedding says).
* :meth:`SpatialMemory.query_near` — what is within ``r`` metres of a point (a grid index
  of 1 m cells; no SQLite extension needed).
* :meth:`SpatialMemory.latest_verified` — the latest VLM-verified, not-stale sighting of a
  description: among the descriptions within ``margin`` of the best match.
* :meth:`SpatialMemory.recall` — the best place to look, from any tier: each tier's best
  sighting, ranked by ``TIER_WEIGHT[tier] * 0.5 ** (age / half_life_s)``; a detector track
  is ruled out where the VLM named something else at its place. Only a verified hit is an
  answer; the others are places to look first.

The file is checked before anything is written: a file that is not SQLite, a SQLite file
of another application, or one written by a newer schema than this code knows raises
:class:`MemoryFileError` and is left untouched. Older schemas are migrated in place, one
step at a time (:data:`MIGRATIONS`).

Several processes may share one file (two robots' processes, a mission beside a query
tool). SQLite serialises their writes (``BEGIN IMMEDIATE``, with a busy timeout); a
description another process inserted first is found, not inserted twice; and the cached
descriptions and their embeddings are refreshed whenever ``PRAGMA data_version`` says
another connection committed, so text recall and :meth:`SpatialMemory.latest_verified` see
every write any process made before the query began.

A write the database refuses raises :class:`MemoryWriteError` and is also recorded in
:attr:`SpatialMemory.write_errors` (and logged as a warning), so a caller that carries on
(a mission that found its object anyway) can still report what was lost.

Times are the robot's clock (sim seconds in simulation); this package never reads a clock.

The package, one concept per module: :mod:`~perception.memory.schema` (SQL, versions,
migrations), :mod:`~perception.memory.files` (the checks before a file is opened, and the
errors), :mod:`~perception.memory.records` (:class:`MemoryRecord`, :class:`MemoryHit`),
:mod:`~perception.memory.attributes` (kind, colour and size must agree),
:mod:`~perception.memory.ranking` (recency and tier weighting), :mod:`~perception.memory.rows`
(rows as records), :mod:`~perception.memory.tiers` (recall across tiers) and
:mod:`~perception.memory.store` (:class:`SpatialMemory`). Import from ``perception.memory``.
"""

from __future__ import annotations

from perception.memory.attributes import agreeing, attribute_conflict
from perception.memory.files import SQLITE_MAGIC, MemoryFileError, MemoryWriteError, check_memory_file
from perception.memory.ranking import check_query, recency_weight, tier_score
from perception.memory.records import SOURCES, TIER_WEIGHT, MemoryHit, MemoryRecord, validated
from perception.memory.schema import APPLICATION_ID, MIGRATIONS, SCHEMA_VERSION, migrate
from perception.memory.store import BUSY_TIMEOUT_S, CELL_M, SpatialMemory

__all__ = [
    "APPLICATION_ID", "BUSY_TIMEOUT_S", "CELL_M", "MIGRATIONS", "SCHEMA_VERSION", "SOURCES", "SQLITE_MAGIC",
    "TIER_WEIGHT", "MemoryFileError", "MemoryHit", "MemoryRecord", "MemoryWriteError", "SpatialMemory",
    "agreeing", "attribute_conflict", "check_memory_file", "check_query", "migrate", "recency_weight", "tier_score",
    "validated",
]
