"""Everything seen is remembered with its evidence tier, and recall ranks by tier, recency and attributes.

What is asserted: schema 3 keeps a schema-2 file's rows and takes the new tier; recall
prefers a verified sighting to the VLM's passing words and those to a bare detector class,
unless the better one is much older; a detector track is ruled out where the VLM named
something else; a detector-only or named hit is never ``verified``; the places memory knows
hold something else are listed; NoteSightings writes a detector track once it lasted (not a
flicker) and the VLM's words once per candidate; a detector-only recall never verifies.
"""

from __future__ import annotations

import sqlite3

import numpy as np
import py_trees
import pytest

from behaviours import keys
from behaviours.note_sightings import NoteSightings
from behaviours.recall import Recall
from perception.memory import SCHEMA_VERSION, SpatialMemory, migrate
from perception.text_similarity import LexicalEmbedder
from perception.types import Box, CameraIntrinsics, Detection, NamedSighting, Observation, Pose3D

HOUR = 3600.0


@pytest.fixture
def store(tmp_path):
    with SpatialMemory(tmp_path / "memory.db", embedder=LexicalEmbedder()) as memory:
        yield memory


def test_a_schema_2_file_is_migrated_keeping_its_rows_and_takes_the_named_tier(tmp_path):
    path = tmp_path / "memory.db"
    db = sqlite3.connect(path, isolation_level=None)
    migrate(db, 0, 2)
    db.execute("INSERT INTO descriptions (id, text) VALUES (1, 'red ball')")
    db.execute("INSERT INTO observations (id, description_id, label, x, y, z, cell_x, cell_y, stamp, source, "
               "confidence, stale, stale_stamp, frame) VALUES (7, 1, 'sports ball', 1.5, -2.0, 0.1, 1, -2, 7.0, "
               "'vlm_verified', 0.9, 1, 8.0, 'map')")
    with pytest.raises(sqlite3.IntegrityError):  # schema 2 knows two tiers only
        db.execute("INSERT INTO observations (description_id, label, x, y, z, cell_x, cell_y, stamp, source, "
                   "confidence) VALUES (1, 'sports ball', 0, 0, 0, 0, 0, 1.0, 'vlm_named', 0.5)")
    db.close()
    with SpatialMemory(path, embedder=LexicalEmbedder()) as memory:
        assert memory._db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 3
        (old,) = memory.all()
        assert (old.id, old.stale, old.frame, old.position) == (7, True, "map", (1.5, -2.0, 0.1))
        named = memory.remember("sports ball", "blue sports ball", (3.0, 0.0, 0.1), 9.0, "vlm_named", 0.8)
        assert memory.get(named.id).source == "vlm_named" and memory.integrity_check() == "ok"


def test_recall_prefers_the_surer_tier_at_one_age(store):
    store.remember("sports ball", "sports ball", (1, 0, 0), 100.0, "yolo", 0.9)
    store.remember("sports ball", "red sports ball", (2, 0, 0), 100.0, "vlm_named", 0.8)
    verified = store.remember("sports ball", "red ball", (3, 0, 0), 100.0, "vlm_verified", 0.8)
    hit = store.recall("red ball", now=100.0, label="sports ball")
    assert hit.observation.id == verified.id and hit.observation.verified


def test_recall_takes_much_newer_words_over_an_old_verification(store):
    store.remember("sports ball", "red ball", (3, 0, 0), 0.0, "vlm_verified", 0.8)
    named = store.remember("sports ball", "red sports ball", (5, 5, 0), 3 * HOUR, "vlm_named", 0.8)
    hit = store.recall("red ball", now=3 * HOUR, label="sports ball")
    # 1.0 * 0.5 ** 3 = 0.125 against 0.6 * 1: the VLM's words of now are the better place to look
    assert hit.observation.id == named.id and not hit.observation.verified


def test_a_detector_track_is_a_place_to_look_unless_the_vlm_named_another_colour_there(store):
    blue_track = store.remember("sports ball", "sports ball", (1, 1, 0), 50.0, "yolo", 0.9)
    store.remember("sports ball", "blue sports ball", (1.1, 1.0, 0.1), 40.0, "vlm_named", 0.9)
    other_track = store.remember("sports ball", "sports ball", (4, 4, 0), 30.0, "yolo", 0.7)
    hit = store.recall("red ball", now=60.0, label="sports ball")
    assert hit.observation.id == other_track.id and not hit.observation.verified
    assert store.recall("blue ball", now=60.0, label="sports ball").observation.description == "blue sports ball"
    assert store.recall("red ball", now=60.0, label="cup") is None  # no track of that class
    assert store.recall("red ball", now=60.0) is None  # no class: the detector tier is not asked
    assert blue_track.id != other_track.id
    assert store.latest_verified("red ball") is None and store.latest_verified("blue ball") is None


def test_known_others_are_the_places_named_as_something_else_only(store):
    store.remember("sports ball", "purple sports ball", (3, 0, 0), 10.0, "vlm_named", 0.9)
    store.remember("sports ball", "red sports ball", (0, 3, 0), 10.0, "vlm_named", 0.9)   # the query: not other
    store.remember("sports ball", "purple sports ball", (5, 5, 0), 10.0, "vlm_named", 0.9)
    store.remember("sports ball", "red ball", (5.1, 5.0, 0), 11.0, "vlm_verified", 0.9)     # also called red
    store.remember("cup", "white cup", (-3, 0, 0), 10.0, "vlm_named", 0.9)                  # another class
    assert [o.position for o in store.known_others("red ball", "sports ball")] == [(3.0, 0.0, 0.0)]


# -------------------------------------------------------------------- NoteSightings

class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t


def _observation(stamp: float) -> Observation:
    intrinsics = CameraIntrinsics(width=64, height=48, fx=50.0, fy=50.0, cx=32.0, cy=24.0)
    return Observation(stamp=stamp, camera_pose=Pose3D(np.zeros(3), np.eye(3)), intrinsics=intrinsics,
                       rgb=np.zeros((48, 64, 3), np.uint8), depth=np.full((48, 64), 2.0, dtype=np.float32))


def _board():
    client = py_trees.blackboard.Client(name="test")
    for key in (keys.OBSERVATION, keys.DETECTIONS, keys.DETECTOR_CALLS, keys.VLM_NAMED):
        client.register_key(key=key.name, access=py_trees.common.Access.WRITE)
    client.set(keys.VLM_NAMED.name, (), overwrite=True)
    return client


def _frames(note, board, clock, detections, count, start=0, dt=0.1):
    for i in range(count):
        clock.t = (start + i) * dt
        board.set(keys.OBSERVATION.name, _observation(clock.t), overwrite=True)
        board.set(keys.DETECTIONS.name, tuple(detections), overwrite=True)
        board.set(keys.DETECTOR_CALLS.name, start + i + 1, overwrite=True)
        note.tick_once()


def test_a_track_that_lasted_is_remembered_once_and_a_flicker_never(store):
    clock, board = Clock(), _board()
    note = NoteSightings(store, clock, label="sports ball", min_hits=5, min_span_s=0.5)
    note.setup()
    ball = Detection(Box(28.0, 20.0, 36.0, 28.0), "sports ball", 0.9)
    cup = Detection(Box(2.0, 20.0, 8.0, 26.0), "cup", 0.8)
    _frames(note, board, clock, [ball, cup], 3)
    _frames(note, board, clock, [ball], 2, start=3)  # the cup flickered for 0.2 s: never a track
    assert note.status == py_trees.common.Status.RUNNING
    assert store.all() == []  # five frames of the ball, but over 0.4 s only
    _frames(note, board, clock, [ball], 20, start=5)
    records = store.all()
    assert [(r.source, r.label, r.description) for r in records] == [("yolo", "sports ball", "sports ball")]
    assert not records[0].verified and abs(records[0].position[2]) < 5.0
    assert keys.peek(keys.MEMORY_NOTED) == tuple(records)


def test_the_vlms_words_for_a_candidate_are_remembered_once_per_place(store):
    clock, board = Clock(), _board()
    note = NoteSightings(store, clock, label="sports ball")
    note.setup()
    blue = NamedSighting("blue sports ball", (2.0, 1.0, 0.1), 3.0, 0.9)
    again = NamedSighting("blue sports ball", (2.1, 1.0, 0.1), 5.0, 0.8)   # another viewpoint, same ball
    green = NamedSighting("green sports ball", (-2.0, 1.0, 0.1), 6.0, 0.7)
    board.set(keys.VLM_NAMED.name, (blue, again), overwrite=True)
    note.tick_once()
    board.set(keys.VLM_NAMED.name, (blue, again, green), overwrite=True)
    note.tick_once()
    note.tick_once()
    named = [(r.source, r.description, r.stamp) for r in store.all()]
    assert named == [("vlm_named", "blue sports ball", 3.0), ("vlm_named", "green sports ball", 6.0)]


def test_the_same_words_from_two_viewpoints_are_two_records_from_one_viewpoint_one(store):
    clock, board = Clock(), _board()
    note = NoteSightings(store, clock, label="sports ball")
    note.setup()
    first = NamedSighting("purple sports ball", (2.0, 1.0, 0.1), 3.0, 0.9, viewpoint=(0.0, 0.0))
    asked_again = NamedSighting("purple sports ball", (2.0, 1.1, 0.1), 4.0, 0.9, viewpoint=(0.2, 0.0))
    closer = NamedSighting("purple sports ball", (2.1, 1.0, 0.1), 6.0, 0.8, viewpoint=(1.0, 0.5))
    board.set(keys.VLM_NAMED.name, (first, asked_again, closer), overwrite=True)
    note.tick_once()
    assert [r.stamp for r in store.all()] == [3.0, 6.0]
    assert len(store.known_others("red ball", "sports ball", min_views=2)) == 1
    assert store.known_others("purple ball", "sports ball", min_views=2) == []


def test_a_recalled_detector_only_sighting_is_a_place_to_look_never_an_answer(store):
    store.remember("sports ball", "sports ball", (1.0, 1.0, 0.1), 10.0, "yolo", 0.9)
    recall = Recall(store, "red ball", label="sports ball", robot=Clock())
    recall.setup()
    recall.tick_once()
    hit = keys.peek(keys.MEMORY_HIT)
    assert recall.status == py_trees.common.Status.SUCCESS and hit.observation.source == "yolo"
    assert not hit.observation.verified and "(yolo)" in recall.feedback_message
    assert keys.peek(keys.GOAL_POINT) == (1.0, 1.0)


def test_a_place_is_what_its_surest_latest_sighting_says_it_is(store):
    # The model called the blue ball green once, then blue; then it was verified blue.
    store.remember("sports ball", "green sports ball", (1.38, -2.62, 0.1), 13.0, "vlm_named", 0.8)
    store.remember("sports ball", "blue sports ball", (1.38, -2.62, 0.1), 18.0, "vlm_named", 0.8)
    store.remember("sports ball", "blue ball", (1.38, -2.63, 0.15), 33.0, "vlm_verified", 0.9)
    green_track = store.remember("sports ball", "sports ball", (3.77, -2.11, 0.1), 7.0, "yolo", 0.8)
    hit = store.recall("green ball", now=40.0, label="sports ball")
    assert hit.observation.id == green_track.id  # not the blue ball's place, whatever was said there once
    (blue,) = store.known_others("green ball", "sports ball")
    assert blue.description == "blue ball" and blue.verified
    assert store.known_others("blue ball", "sports ball") == []
