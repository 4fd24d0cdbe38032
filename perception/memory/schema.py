"""The memory file's schema: its SQL, its version and the migrations between versions.

Why a module of its own: the schema is the contract with every file already on disk. A
change here is a new entry in :data:`MIGRATIONS` (never an edit of an old one), and
:func:`migrate` brings an older file forward in place, one step per transaction.
"""

from __future__ import annotations

import sqlite3

#: ``PRAGMA application_id`` of a treehound memory file ("THMM").
APPLICATION_ID = 0x54484D4D
SCHEMA_VERSION = 3

#: One list of statements per schema version; version ``i + 1`` is reached by ``MIGRATIONS[i]``.
MIGRATIONS: tuple[tuple[str, ...], ...] = (
    (  # 1: descriptions with their embeddings, observations on a 1 m grid
        "CREATE TABLE descriptions (id INTEGER PRIMARY KEY, text TEXT NOT NULL UNIQUE)",
        "CREATE TABLE embeddings (description_id INTEGER NOT NULL REFERENCES descriptions(id), "
        "model TEXT NOT NULL, vector BLOB NOT NULL, PRIMARY KEY (description_id, model))",
        "CREATE TABLE observations (id INTEGER PRIMARY KEY, description_id INTEGER NOT NULL "
        "REFERENCES descriptions(id), label TEXT NOT NULL, x REAL NOT NULL, y REAL NOT NULL, z REAL NOT NULL, "
        "cell_x INTEGER NOT NULL, cell_y INTEGER NOT NULL, stamp REAL NOT NULL, "
        "source TEXT NOT NULL CHECK (source IN ('yolo', 'vlm_verified')), "
        "confidence REAL NOT NULL CHECK (confidence >= 0 AND confidence <= 1), "
        "stale INTEGER NOT NULL DEFAULT 0, stale_stamp REAL)",
        "CREATE INDEX observations_by_description ON observations (description_id, stale, stamp)",
        "CREATE INDEX observations_by_cell ON observations (cell_x, cell_y)",
    ),
    (  # 2: the frame a position is in ("world" in simulation, "map" on a robot with SLAM)
        "ALTER TABLE observations ADD COLUMN frame TEXT NOT NULL DEFAULT 'world'",
    ),
    (  # 3: a third evidence tier, "vlm_named" (the VLM's own words for what it saw); SQLite
       # cannot change a CHECK in place, so the table is rebuilt with its rows and ids
        "CREATE TABLE observations_v3 (id INTEGER PRIMARY KEY, description_id INTEGER NOT NULL "
        "REFERENCES descriptions(id), label TEXT NOT NULL, x REAL NOT NULL, y REAL NOT NULL, z REAL NOT NULL, "
        "cell_x INTEGER NOT NULL, cell_y INTEGER NOT NULL, stamp REAL NOT NULL, "
        "source TEXT NOT NULL CHECK (source IN ('yolo', 'vlm_named', 'vlm_verified')), "
        "confidence REAL NOT NULL CHECK (confidence >= 0 AND confidence <= 1), "
        "stale INTEGER NOT NULL DEFAULT 0, stale_stamp REAL, frame TEXT NOT NULL DEFAULT 'world')",
        "INSERT INTO observations_v3 (id, description_id, label, x, y, z, cell_x, cell_y, stamp, source, "
        "confidence, stale, stale_stamp, frame) SELECT id, description_id, label, x, y, z, cell_x, cell_y, stamp, "
        "source, confidence, stale, stale_stamp, frame FROM observations",
        "DROP TABLE observations",
        "ALTER TABLE observations_v3 RENAME TO observations",
        "CREATE INDEX observations_by_description ON observations (description_id, stale, stamp)",
        "CREATE INDEX observations_by_cell ON observations (cell_x, cell_y)",
        "CREATE INDEX observations_by_label ON observations (label, source, stale, stamp)",
    ),
)
assert len(MIGRATIONS) == SCHEMA_VERSION


def migrate(db: sqlite3.Connection, from_version: int, to_version: int) -> None:
    """Brings a database from one schema version to another, one step per transaction.

    Args:
        db: an autocommit connection.
        from_version: its ``user_version`` now.
        to_version: the version wanted (at most :data:`SCHEMA_VERSION`).
    """
    for version in range(from_version, to_version):
        db.execute("BEGIN IMMEDIATE")
        try:
            for statement in MIGRATIONS[version]:
                db.execute(statement)
            db.execute(f"PRAGMA application_id={APPLICATION_ID}")
            db.execute(f"PRAGMA user_version={version + 1}")
            db.execute("COMMIT")
        except BaseException:
            db.execute("ROLLBACK")
            raise
