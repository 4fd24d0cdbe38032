"""Spatial memory (perception.memory): storage, queries, recency, staleness, bad files, migration."""

from __future__ import annotations

import hashlib
import math
import sqlite3

import pytest

from perception import memory as memory_module
from perception.memory import (APPLICATION_ID, SCHEMA_VERSION, MemoryFileError, SpatialMemory, migrate,
                               recency_weight)
from perception.text_similarity import LexicalEmbedder


@pytest.fixture
def lexical():
    return LexicalEmbedder()


@pytest.fixture
def store(tmp_path, lexical):
    with SpatialMemory(tmp_path / "memory.db", embedder=lexical) as memory:
        yield memory


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_observations_survive_reopening_in_wal_mode(tmp_path, lexical):
    path = tmp_path / "sub" / "memory.db"
    with SpatialMemory(path, embedder=lexical) as memory:
        first = memory.remember("sports ball", "red ball", (1.0, 2.0, 0.15), 12.5, "vlm_verified", 0.9)
        memory.remember("cup", "white cup", (-1.0, 0.5, 0.05), 13.0, "yolo", 0.6)
    with SpatialMemory(path, embedder=lexical) as memory:
        assert len(memory) == 2
        again = memory.get(first.id)
        assert again == first
        assert again.frame == "world" and not again.stale
        assert memory._db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert memory._db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
        assert memory.integrity_check() == "ok"


@pytest.mark.parametrize("row, message", [
    (("sports ball", " ", (0, 0, 0), 0.0, "yolo", 0.5), "description"),
    (("", "red ball", (0, 0, 0), 0.0, "yolo", 0.5), "label"),
    (("sports ball", "red ball", (0, math.nan, 0), 0.0, "yolo", 0.5), "finite"),
    (("sports ball", "red ball", (0, 0), 0.0, "yolo", 0.5), "position"),
    (("sports ball", "red ball", (0, 0, 0), math.inf, "yolo", 0.5), "stamp"),
    (("sports ball", "red ball", (0, 0, 0), 0.0, "guess", 0.5), "source"),
    (("sports ball", "red ball", (0, 0, 0), 0.0, "yolo", 1.5), "confidence"),
])
def test_invalid_observations_are_refused_and_nothing_is_written(store, row, message):
    store.remember("sports ball", "blue ball", (0, 0, 0), 0.0, "yolo", 0.5)
    with pytest.raises(ValueError, match=message):
        store.remember(*row)
    with pytest.raises(ValueError):  # a bad row in a batch rolls back the whole batch
        store.remember_many([("cup", "cup", (1, 1, 0), 1.0, "yolo", 0.5), row])
    assert [o.description for o in store.all()] == ["blue ball"]


def test_query_near_finds_what_is_within_the_radius_across_cells(store):
    inside = store.remember("cup", "cup", (-0.1, -0.1, 0), 0.0, "yolo", 0.5)      # another grid cell
    nearest = store.remember("cup", "cup", (0.05, 0.0, 0), 0.0, "yolo", 0.5)
    store.remember("cup", "cup", (0.0, 1.2, 0), 0.0, "yolo", 0.5)                 # outside 1 m
    gone = store.remember("sports ball", "red ball", (0.3, 0.3, 0), 0.0, "vlm_verified", 0.9)
    store.mark_stale(gone.id, 5.0)
    assert [o.id for o in store.query_near(0.0, 0.0, 1.0)] == [nearest.id, inside.id]
    assert gone.id in [o.id for o in store.query_near(0.0, 0.0, 1.0, include_stale=True)]
    assert [o.id for o in store.query_near(0.0, 0.0, 1.0, label="sports ball", include_stale=True)] == [gone.id]
    with pytest.raises(ValueError, match="radius"):
        store.query_near(0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        store.query_near(math.nan, 0.0, 1.0)


def test_text_query_is_recency_weighted(store):
    old_exact = store.remember("sports ball", "red ball", (1, 0, 0), 0.0, "vlm_verified", 0.9)
    new_partial = store.remember("sports ball", "ball", (2, 0, 0), 100.0, "yolo", 0.9)
    # lexical similarity: "red ball" vs "red ball" 1.0, vs "ball" 0.71
    short_memory = store.query_text("red ball", now=100.0, half_life_s=10.0)
    long_memory = store.query_text("red ball", now=100.0, half_life_s=1e6)
    assert short_memory[0].observation.id == new_partial.id
    assert long_memory[0].observation.id == old_exact.id
    assert long_memory[0].similarity == pytest.approx(1.0)
    assert short_memory[1].score == pytest.approx(1.0 * recency_weight(100.0, 10.0))
    newer_exact = store.remember("sports ball", "red ball", (3, 0, 0), 50.0, "vlm_verified", 0.9)
    assert store.query_text("red ball", now=100.0, half_life_s=1e6, k=1)[0].observation.id == newer_exact.id
    assert store.query_text("red ball", now=100.0, source="yolo")[0].observation.id == new_partial.id
    assert store.query_text("green bottle", now=100.0) == []
    with pytest.raises(ValueError, match="non-empty"):
        store.query_text("  ", now=0.0)


def test_latest_verified_ignores_yolo_sightings_stale_ones_and_other_colours(store):
    assert store.latest_verified("red ball") is None
    verified = store.remember("sports ball", "red ball", (1, 1, 0), 10.0, "vlm_verified", 0.8)
    store.remember("sports ball", "red ball", (4, 4, 0), 20.0, "yolo", 0.9)          # unverified: never recalled
    store.remember("sports ball", "blue ball", (5, 5, 0), 30.0, "vlm_verified", 0.9)  # newer, other colour
    assert store.latest_verified("red ball").observation.id == verified.id
    newer = store.remember("sports ball", "red ball", (2, 2, 0), 40.0, "vlm_verified", 0.8)
    assert store.latest_verified("the red ball").observation.id == newer.id
    store.mark_stale(newer.id, 50.0)
    assert store.latest_verified("red ball").observation.id == verified.id
    assert store.latest_verified("red ball", label="cup") is None
    assert store.get(newer.id).stale
    with pytest.raises(KeyError):
        store.mark_stale(9999, 1.0)


def test_recency_weight_halves_per_half_life_and_ignores_clock_resets():
    assert recency_weight(0.0, 60.0) == 1.0
    assert recency_weight(60.0, 60.0) == pytest.approx(0.5)
    assert recency_weight(-5.0, 60.0) == 1.0


def test_lexical_fallback_matches_words_not_meaning(store):
    store.remember("sports ball", "red ball", (1, 1, 0), 10.0, "vlm_verified", 0.8)
    assert store.similarities("The red balls!")["red ball"] == pytest.approx(1.0)
    assert store.similarities("blue ball")["red ball"] == pytest.approx(0.5)
    assert store.latest_verified("crimson sphere") is None  # the documented limit of the fallback


def test_a_file_written_with_another_embedder_is_re_embedded(tmp_path):
    path = tmp_path / "memory.db"
    with SpatialMemory(path, embedder=LexicalEmbedder(dim=64)) as memory:
        memory.remember("sports ball", "red ball", (1, 1, 0), 10.0, "vlm_verified", 0.8)
    with SpatialMemory(path, embedder=LexicalEmbedder(dim=256)) as memory:
        assert memory.latest_verified("red ball") is not None
        assert memory._matrix.shape == (1, 256)


# ---------------------------------------------------------------- bad files


def test_a_file_that_is_not_sqlite_is_refused_and_left_untouched(tmp_path, lexical):
    path = tmp_path / "memory.db"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 8)
    before = _digest(path)
    with pytest.raises(MemoryFileError, match="not a treehound memory file"):
        SpatialMemory(path, embedder=lexical)
    assert _digest(path) == before
    assert not (tmp_path / "memory.db-wal").exists()


def test_another_applications_sqlite_file_is_refused_and_left_untouched(tmp_path, lexical):
    path = tmp_path / "memory.db"
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE users (name TEXT)")
    db.execute("INSERT INTO users VALUES ('ada')")
    db.commit()
    db.close()
    before = _digest(path)
    with pytest.raises(MemoryFileError, match="another application"):
        SpatialMemory(path, embedder=lexical)
    assert _digest(path) == before


def test_a_newer_schema_is_refused(tmp_path, lexical):
    path = tmp_path / "memory.db"
    with SpatialMemory(path, embedder=lexical) as memory:
        memory.remember("cup", "cup", (0, 0, 0), 0.0, "yolo", 0.5)
    db = sqlite3.connect(path)
    db.execute(f"PRAGMA user_version={SCHEMA_VERSION + 1}")
    db.commit()
    db.close()
    before = _digest(path)
    with pytest.raises(MemoryFileError, match="newer than this treehound"):
        SpatialMemory(path, embedder=lexical)
    assert _digest(path) == before


def test_a_corrupt_database_is_refused_and_left_untouched(tmp_path, lexical):
    path = tmp_path / "memory.db"
    with SpatialMemory(path, embedder=lexical) as memory:
        memory.remember_many([("cup", f"cup {i}", (i, 0, 0), float(i), "yolo", 0.5) for i in range(300)])
    data = bytearray(path.read_bytes())
    assert len(data) > 3 * 4096
    data[2 * 4096:3 * 4096] = b"\xff" * 4096  # a page of garbage behind a valid header
    path.write_bytes(bytes(data))
    before = _digest(path)
    with pytest.raises(MemoryFileError, match="corrupt|malformed"):
        SpatialMemory(path, embedder=lexical)
    assert _digest(path) == before


def test_a_directory_at_the_memory_path_is_refused(tmp_path, lexical):
    with pytest.raises(MemoryFileError, match="directory"):
        SpatialMemory(tmp_path, embedder=lexical)


def test_an_older_schema_is_migrated_in_place_keeping_its_data(tmp_path, lexical):
    path = tmp_path / "memory.db"
    db = sqlite3.connect(path, isolation_level=None)
    migrate(db, 0, 1)  # a file as schema 1 wrote it
    db.execute("INSERT INTO descriptions (id, text) VALUES (1, 'red ball')")
    db.execute("INSERT INTO observations (description_id, label, x, y, z, cell_x, cell_y, stamp, source, confidence) "
               "VALUES (1, 'sports ball', 1.5, -2.0, 0.1, 1, -2, 7.0, 'vlm_verified', 0.9)")
    db.close()
    with SpatialMemory(path, embedder=lexical) as memory:
        assert memory._db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
        assert memory._db.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID
        (observation,) = memory.all()
        assert observation.position == (1.5, -2.0, 0.1) and observation.frame == "world"
        assert memory.latest_verified("red ball").observation.id == observation.id  # embedded on open
        assert memory.query_near(1.5, -2.0, 0.5)[0].id == observation.id


def test_every_schema_step_is_declared():
    assert len(memory_module.MIGRATIONS) == SCHEMA_VERSION
