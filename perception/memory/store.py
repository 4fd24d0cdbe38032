"""The SQLite store of the spatial memory (:class:`SpatialMemory`); see :mod:`perception.memory`.

Why: opening, caching descriptions and their embeddings, writing in transactions and
answering queries is the part that talks to SQLite; the schema, the file checks, the
records and the ranking it uses live in their own modules.
"""

from __future__ import annotations

import logging
import math
import sqlite3
from pathlib import Path
from typing import Iterable, Optional, Sequence, Union

import numpy as np

from perception.memory.attributes import agreeing
from perception.memory.files import MemoryFileError, MemoryWriteError, check_memory_file
from perception.memory.ranking import best_descriptions, best_hits, check_query, recency_weight
from perception.memory.records import MemoryHit, MemoryRecord, validated
from perception.memory.rows import CELL_M, OBS_COLUMNS as _OBS_COLUMNS, cell as _cell, reads as _reads
from perception.memory.rows import row_to_observation as _row_to_observation
from perception.memory.schema import APPLICATION_ID, SCHEMA_VERSION, migrate
from perception.memory.tiers import TieredRecall
from perception.params import require_positive_finite
from perception.text_similarity import TextEmbedder, default_embedder

#: Seconds a write waits for another process's write transaction before giving up.
BUSY_TIMEOUT_S = 10.0

_log = logging.getLogger(__name__)

__all__ = ["BUSY_TIMEOUT_S", "CELL_M", "SpatialMemory"]


class SpatialMemory(TieredRecall):
    """The SQLite spatial memory (see the module docstring).

    Args:
        path: the database file (created, with its folder, when missing).
        embedder: text embedder (default :func:`perception.text_similarity.default_embedder`).
        durable: ``synchronous=FULL`` (a returned write survives power loss, not just a
            process crash); False uses ``NORMAL`` (survives a crash, faster bulk writes).

    Raises:
        MemoryFileError: the file is not SQLite, is another application's database, is
            corrupt, or has a newer schema version than :data:`SCHEMA_VERSION`.
    """

    def __init__(self, path: Union[str, Path], embedder: Optional[TextEmbedder] = None,
                 durable: bool = True) -> None:
        self.path = Path(path)
        #: Messages of the writes the database refused, oldest first (see the module docstring).
        self.write_errors: list[str] = []
        check_memory_file(self.path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as error:  # a file where a folder should be, no permission, ...
            raise MemoryFileError(f"cannot create the folder of memory file {self.path}: "
                                  f"{error.strerror or error}") from None
        try:
            self._db = sqlite3.connect(str(self.path), isolation_level=None, timeout=BUSY_TIMEOUT_S)
        except sqlite3.Error as error:
            raise MemoryFileError(f"cannot open memory file {self.path}: {error}") from None
        try:
            self._check_and_migrate()
            self._db.execute(f"PRAGMA synchronous={'FULL' if durable else 'NORMAL'}")
            self._db.execute("PRAGMA foreign_keys=ON")
            # The model loads only once the file is known to be good: a bad file fails fast.
            self.embedder = embedder if embedder is not None else default_embedder()
            self._load_descriptions()
        except MemoryFileError:
            self._db.close()
            raise
        except sqlite3.DatabaseError as error:
            self._db.close()
            raise MemoryFileError(f"{self.path} is corrupt ({error}); it was left untouched") from None

    # ------------------------------------------------------------------ opening

    def _check_and_migrate(self) -> None:
        db = self._db
        app_id = db.execute("PRAGMA application_id").fetchone()[0]
        version = db.execute("PRAGMA user_version").fetchone()[0]
        tables = [r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")]
        if app_id != APPLICATION_ID and (app_id != 0 or tables):
            raise MemoryFileError(f"{self.path} is a SQLite database of another application "
                                  f"(application_id {app_id:#x}); it was left untouched")
        if version > SCHEMA_VERSION:
            raise MemoryFileError(f"{self.path} has memory schema version {version}, newer than this treehound "
                                  f"knows ({SCHEMA_VERSION}); upgrade treehound to read it. It was left untouched")
        if tables:
            check = db.execute("PRAGMA quick_check").fetchone()[0]
            if check != "ok":
                raise MemoryFileError(f"{self.path} is corrupt ({check}); it was left untouched")
        if db.execute("PRAGMA journal_mode").fetchone()[0].lower() != "wal":
            db.execute("PRAGMA journal_mode=WAL")
        migrate(db, version, SCHEMA_VERSION)

    def _load_descriptions(self) -> None:
        self._description_ids: list[int] = []
        self._texts: list[str] = []
        self._id_of_text: dict[str, int] = {}
        self._matrix = np.zeros((0, self.embedder.dim), dtype=np.float32)
        self._data_version = self._current_data_version()
        self._add_unseen_descriptions()

    def _current_data_version(self) -> int:
        return int(self._db.execute("PRAGMA data_version").fetchone()[0])

    def _refresh(self) -> None:
        """Picks up descriptions other connections (other processes) committed since the last look.

        ``PRAGMA data_version`` changes exactly when another connection commits, so the usual
        case (nobody else wrote) costs one pragma.
        """
        version = self._current_data_version()
        if version != self._data_version:
            self._data_version = version
            self._add_unseen_descriptions()

    def _add_unseen_descriptions(self) -> None:
        known = set(self._description_ids)
        rows = [(i, t) for i, t in self._db.execute("SELECT id, text FROM descriptions ORDER BY id") if i not in known]
        if not rows:
            return
        wanted = [i for i, _ in rows]
        stored = dict(self._db.execute(
            f"SELECT description_id, vector FROM embeddings WHERE model = ? AND description_id IN "
            f"({', '.join('?' * len(wanted))})", [self.embedder.name] + wanted).fetchall()) if len(wanted) < 900 \
            else dict(self._db.execute("SELECT description_id, vector FROM embeddings WHERE model = ?",
                                       (self.embedder.name,)).fetchall())
        missing = [(i, t) for i, t in rows if i not in stored or len(stored[i]) != 4 * self.embedder.dim]
        if missing:  # descriptions written with another embedder: embed them once, keep the vectors
            vectors = self.embedder.encode([t for _, t in missing])
            try:
                with self._transaction():
                    self._db.executemany("INSERT OR REPLACE INTO embeddings VALUES (?, ?, ?)",
                                         [(i, self.embedder.name, v.astype(np.float32).tobytes())
                                          for (i, _), v in zip(missing, vectors)])
            except sqlite3.OperationalError as error:  # read-only file: the vectors live in this process only
                _log.warning("memory %s: could not store embeddings (%s); kept in this process only",
                             self.path, error)
            stored.update({i: v.astype(np.float32).tobytes() for (i, _), v in zip(missing, vectors)})
        self._add_to_cache([(i, t, np.frombuffer(stored[i], dtype=np.float32)) for i, t in rows])

    def _add_to_cache(self, entries: Sequence[tuple[int, str, np.ndarray]]) -> None:
        known = set(self._description_ids)
        fresh = [(i, t, v) for i, t, v in entries if i not in known]
        if not fresh:
            return
        self._description_ids.extend(i for i, _, _ in fresh)
        self._texts.extend(t for _, t, _ in fresh)
        self._id_of_text.update({t: i for i, t, _ in fresh})
        self._matrix = np.vstack([self._matrix] + [v[None, :] for _, _, v in fresh])

    def _write_failed(self, error: sqlite3.Error) -> MemoryWriteError:
        message = f"could not write to {self.path}: {error}"
        self.write_errors.append(message)
        _log.warning("memory: %s", message)
        return MemoryWriteError(message)

    def _transaction(self):
        return _Transaction(self._db)

    def close(self) -> None:
        """Closes the database (the WAL is checkpointed into the main file)."""
        self._db.close()

    def __enter__(self) -> "SpatialMemory":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ writing

    def _description_id(self, text: str, vectors: dict[str, np.ndarray],
                        added: dict[str, tuple[int, str, np.ndarray]]) -> int:
        found = self._id_of_text.get(text)
        if found is None and text in added:
            found = added[text][0]
        if found is not None:
            return found
        vector = vectors[text]
        # Another process may have inserted the same words since this one last looked: inside
        # this write transaction the table is stable, so insert-if-absent then read the id.
        self._db.execute("INSERT OR IGNORE INTO descriptions (text) VALUES (?)", (text,))
        new_id = int(self._db.execute("SELECT id FROM descriptions WHERE text = ?", (text,)).fetchone()[0])
        self._db.execute("INSERT OR IGNORE INTO embeddings VALUES (?, ?, ?)",
                         (new_id, self.embedder.name, vector.tobytes()))
        added[text] = (new_id, text, vector)
        return new_id

    def remember(self, label: str, description: str, position: Sequence[float], stamp: float, source: str,
                 confidence: float, frame: str = "world") -> MemoryRecord:
        """Stores one observation; when this returns, it is in the file.

        Args:
            label: detector class.
            description: the words it was found by (stripped; lower case is kept as given).
            position: ``(x, y, z)`` metres in ``frame``.
            stamp: robot-clock seconds.
            source: the evidence tier, one of ``perception.memory.SOURCES``.
            confidence: in [0, 1].
            frame: the position's frame.

        Returns:
            The stored :class:`MemoryRecord`.

        Raises:
            ValueError: empty text, a non-finite position or stamp, an unknown source, or a
                confidence outside [0, 1].
            MemoryWriteError: the database refused the write (nothing was kept).
        """
        return self.remember_many([(label, description, position, stamp, source, confidence, frame)])[0]

    def remember_many(self, rows: Iterable[tuple]) -> list[MemoryRecord]:
        """Stores many observations in one transaction (rows as :meth:`remember`'s arguments)."""
        checked = [validated(*row) for row in rows]
        try:
            self._refresh()
        except sqlite3.Error as error:
            raise self._write_failed(error) from error
        new_texts = list(dict.fromkeys(row[1] for row in checked if row[1] not in self._id_of_text))
        vectors = dict(zip(new_texts, self.embedder.encode(new_texts).astype(np.float32))) if new_texts else {}
        added: dict[str, tuple[int, str, np.ndarray]] = {}
        stored = []
        try:
            with self._transaction():
                for label, text, (x, y, z), stamp, source, confidence, frame in checked:
                    description_id = self._description_id(text, vectors, added)
                    cursor = self._db.execute(
                        "INSERT INTO observations (description_id, label, x, y, z, cell_x, cell_y, stamp, source, "
                        "confidence, frame) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                        (description_id, label, x, y, z, _cell(x), _cell(y), stamp, source, confidence, frame))
                    stored.append(MemoryRecord(id=int(cursor.lastrowid), label=label, description=text,
                                              position=(x, y, z), stamp=stamp, source=source,
                                              confidence=confidence, frame=frame))
        except sqlite3.Error as error:  # rolled back: nothing of it was kept, the cache is unchanged
            raise self._write_failed(error) from error
        self._add_to_cache(list(added.values()))
        return stored

    def mark_stale(self, observation_id: int, stamp: float) -> None:
        """Marks an observation stale ("looked there, it is gone"); it stays in the file.

        Raises:
            KeyError: no such observation.
            MemoryWriteError: the database refused the write.
        """
        try:
            with self._transaction():
                cursor = self._db.execute("UPDATE observations SET stale = 1, stale_stamp = ? WHERE id = ?",
                                          (float(stamp), int(observation_id)))
                if cursor.rowcount == 0:
                    raise KeyError(f"no observation with id {observation_id}")
        except sqlite3.Error as error:
            raise self._write_failed(error) from error

    # ------------------------------------------------------------------ reading

    def __len__(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM observations").fetchone()[0])

    @_reads
    def latest_stamp(self) -> float:
        """The newest stamp in the store (0 when it is empty)."""
        value = self._db.execute("SELECT MAX(stamp) FROM observations").fetchone()[0]
        return 0.0 if value is None else float(value)

    @_reads
    def get(self, observation_id: int) -> MemoryRecord:
        """The observation with this id (KeyError when there is none)."""
        row = self._db.execute(f"SELECT {_OBS_COLUMNS} FROM observations o JOIN descriptions d "
                               "ON d.id = o.description_id WHERE o.id = ?", (int(observation_id),)).fetchone()
        if row is None:
            raise KeyError(f"no observation with id {observation_id}")
        return _row_to_observation(row)

    @_reads
    def all(self) -> list[MemoryRecord]:
        """Every observation, oldest first."""
        rows = self._db.execute(f"SELECT {_OBS_COLUMNS} FROM observations o JOIN descriptions d "
                                "ON d.id = o.description_id ORDER BY o.id").fetchall()
        return [_row_to_observation(r) for r in rows]

    @_reads
    def similarities(self, text: str) -> dict[str, float]:
        """The embedder's similarity of ``text`` to every stored description (recall also needs their
        kind, colour and size to agree: :mod:`perception.memory.attributes`)."""
        sims = self._similarity_vector(text)
        return {t: float(s) for t, s in zip(self._texts, sims)}

    def _similarity_vector(self, text: str) -> np.ndarray:
        self._refresh()
        if not self._texts:
            return np.zeros(0, dtype=np.float32)
        query = self.embedder.encode([text.strip()])[0]
        return self._matrix @ query

    def _candidates(self, text: str, min_similarity: Optional[float], margin: Optional[float],
                    max_descriptions: int) -> list[tuple[int, float]]:
        sims = self._similarity_vector(text)
        if sims.size == 0:
            return []
        threshold = self.embedder.default_min_similarity if min_similarity is None else min_similarity
        allowed = agreeing(text, self._texts)  # kind, colour and size first: "blue ball" never gets "red ball"
        return [(self._description_ids[i], float(sims[i]))
                for i in best_descriptions(sims, threshold, margin, max_descriptions, allowed)]

    def _latest_of(self, description_id: int, limit: int, source: Optional[str], label: Optional[str],
                   include_stale: bool) -> list[MemoryRecord]:
        sql = (f"SELECT {_OBS_COLUMNS} FROM observations o JOIN descriptions d ON d.id = o.description_id "
               "WHERE o.description_id = ?")
        where, params = _filters(include_stale, source, label)
        sql += where + " ORDER BY o.stamp DESC, o.id DESC LIMIT ?"
        params = [description_id] + params
        params.append(limit)
        return [_row_to_observation(r) for r in self._db.execute(sql, params)]

    @_reads
    def query_text(self, text: str, now: float, k: int = 5, min_similarity: Optional[float] = None,
                   half_life_s: float = 3600.0, source: Optional[str] = None, label: Optional[str] = None,
                   include_stale: bool = False, max_descriptions: int = 32) -> list[MemoryHit]:
        """The ``k`` best observations for ``text``, by similarity times recency, among the
        descriptions whose kind, colour and size agree with it (:mod:`perception.memory.attributes`).

        Args:
            text: the words to look for.
            now: robot-clock seconds (ages are ``now - stamp``).
            k: how many hits at most.
            min_similarity: descriptions less similar are ignored (default: the embedder's).
            half_life_s: an observation this old counts half.
            source: only this source.
            label: only this detector class.
            include_stale: also observations marked stale.
            max_descriptions: how many of the best-matching descriptions are looked at.

        Returns:
            Hits, best first (ties: newer first, then higher id).
        """
        check_query(text, k, half_life_s, source)
        hits = []
        for description_id, similarity in self._candidates(text, min_similarity, None, max_descriptions):
            for observation in self._latest_of(description_id, k, source, label, include_stale):
                score = similarity * recency_weight(now - observation.stamp, half_life_s)
                hits.append(MemoryHit(observation, similarity, score))
        return best_hits(hits, k)

    def _agreeing_of_source(self, query: str, source: str, min_similarity: Optional[float], margin: Optional[float],
                            label: Optional[str], limit: int = 16) -> list[MemoryHit]:
        """Not-stale sightings of one tier whose words agree with the query, newest first
        (``limit`` per description)."""
        hits = [MemoryHit(o, similarity, similarity)
                for description_id, similarity in self._candidates(query, min_similarity, margin, 32)
                for o in self._latest_of(description_id, limit, source, label, False)]
        return sorted(hits, key=lambda h: (-h.observation.stamp, -h.observation.id))

    @_reads
    def latest_verified(self, description: str, min_similarity: Optional[float] = None, margin: float = 0.05,
                        label: Optional[str] = None) -> Optional[MemoryHit]:
        """The latest VLM-verified, not-stale sighting of a description, or None.

        Only descriptions whose kind, colour and size agree with the words count, and of those
        only the ones within ``margin`` of the best of them, so "red ball" returns no "blue ball"
        however close the embeddings put the two, and no newer sighting of a looser match.

        Args:
            description: the words.
            min_similarity: the least similarity that counts (default: the embedder's).
            margin: how far below the best match a description may be.
            label: only this detector class.
        """
        check_query(description, 1, 1.0, None)
        hits = self._agreeing_of_source(description, "vlm_verified", min_similarity, margin, label, limit=1)
        return hits[0] if hits else None

    @_reads
    def query_near(self, x: float, y: float, radius_m: float, include_stale: bool = False,
                   label: Optional[str] = None, source: Optional[str] = None) -> list[MemoryRecord]:
        """Observations within ``radius_m`` (planar) of ``(x, y)``, nearest first.

        Raises:
            ValueError: a non-finite point or a radius that is not > 0.
        """
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"point must be finite, got ({x!r}, {y!r})")
        require_positive_finite("radius_m", radius_m)
        sql = (f"SELECT {_OBS_COLUMNS} FROM observations o JOIN descriptions d ON d.id = o.description_id "
               "WHERE o.cell_x BETWEEN ? AND ? AND o.cell_y BETWEEN ? AND ? "
               "AND (o.x - ?) * (o.x - ?) + (o.y - ?) * (o.y - ?) <= ?")
        where, extra = _filters(include_stale, source, label)
        params = [_cell(x - radius_m), _cell(x + radius_m), _cell(y - radius_m), _cell(y + radius_m),
                  x, x, y, y, radius_m * radius_m] + extra
        found = [_row_to_observation(r) for r in self._db.execute(sql + where, params)]
        found.sort(key=lambda o: (math.hypot(o.position[0] - x, o.position[1] - y), o.id))
        return found

    def integrity_check(self) -> str:
        """``PRAGMA integrity_check``: ``"ok"`` for a sound file."""
        return str(self._db.execute("PRAGMA integrity_check").fetchone()[0])


def _filters(include_stale: bool, source: Optional[str], label: Optional[str]) -> tuple[str, list]:
    """The optional ``AND`` clauses of an observation query, with their parameters."""
    where, params = "", []
    if not include_stale:
        where += " AND o.stale = 0"
    if source is not None:
        where += " AND o.source = ?"
        params.append(source)
    if label is not None:
        where += " AND o.label = ?"
        params.append(label)
    return where, params


class _Transaction:
    """``BEGIN IMMEDIATE`` ... ``COMMIT`` (rollback on error) on an autocommit connection."""

    def __init__(self, db: sqlite3.Connection) -> None:
        self.db = db

    def __enter__(self) -> None:
        self.db.execute("BEGIN IMMEDIATE")

    def __exit__(self, exc_type, exc, tb) -> None:
        self.db.execute("COMMIT" if exc_type is None else "ROLLBACK")
