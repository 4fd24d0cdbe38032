"""The memory leaves: Recall, MarkStale, Remember (blackboard in, memory out). Driving to the
recalled point is ``DriveTo``'s (tests/test_drive_to.py)."""

from __future__ import annotations

import py_trees
import pytest

from behaviours import keys
from behaviours.recall import MarkStale, Recall
from behaviours.remember import Remember
from perception.memory import SpatialMemory
from perception.text_similarity import LexicalEmbedder
from perception.types import Verdict

S = py_trees.common.Status


class Clock:
    """Just the robot's clock, for leaves that only stamp what they write."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def now(self) -> float:
        return self.t


@pytest.fixture
def store(tmp_path):
    with SpatialMemory(tmp_path / "memory.db", embedder=LexicalEmbedder()) as memory:
        yield memory


def _tick(behaviour):
    behaviour.setup()
    behaviour.tick_once()
    return behaviour.status


def _board(**values):
    client = py_trees.blackboard.Client(name="test")
    for key, value in values.items():
        name = "/" + key
        client.register_key(key=name, access=py_trees.common.Access.WRITE)
        client.set(name, value, overwrite=True)
    return client


def test_recall_writes_the_goal_point_or_fails(store):
    recall = Recall(store, "red ball", label="sports ball")
    assert _tick(recall) == S.FAILURE
    assert py_trees.blackboard.Blackboard.storage[keys.GOAL_POINT.name] is None
    seen = store.remember("sports ball", "red ball", (1.5, -2.0, 0.15), 5.0, "vlm_verified", 0.9)
    recall = Recall(store, "the red ball", label="sports ball")
    assert _tick(recall) == S.SUCCESS
    assert py_trees.blackboard.Blackboard.storage[keys.GOAL_POINT.name] == (1.5, -2.0)
    assert py_trees.blackboard.Blackboard.storage[keys.MEMORY_HIT.name].observation.id == seen.id
    assert _tick(Recall(store, "red ball", label="cup")) == S.FAILURE


def test_mark_stale_marks_the_recalled_sighting_unless_something_else_is_there(store):
    seen = store.remember("sports ball", "red ball", (1.5, -2.0, 0.15), 5.0, "vlm_verified", 0.9)
    assert _tick(Recall(store, "red ball")) == S.SUCCESS
    _board(rejected_points=((1.6, -2.1, 0.15),))   # the VLM refused something right there
    keep = MarkStale(store, Clock(9.0))
    assert _tick(keep) == S.SUCCESS and keep.marked == [] and not store.get(seen.id).stale
    _board(rejected_points=((4.0, 4.0, 0.15),))
    mark = MarkStale(store, Clock(9.0))
    assert _tick(mark) == S.SUCCESS and mark.marked == [seen.id]
    assert store.get(seen.id).stale
    py_trees.blackboard.Blackboard.storage[keys.MEMORY_HIT.name] = None
    assert _tick(MarkStale(store, Clock(10.0))) == S.SUCCESS  # nothing recalled: nothing to do


def test_remember_stores_only_what_was_verified(store):
    remember = Remember(store, Clock(42.0), "red ball", "sports ball")
    _board(verdict=None, verified_points=())
    assert _tick(remember) == S.FAILURE and len(store) == 0
    _board(verdict=Verdict(match=True, confidence=0.85, reason="", track_id=3, stamp=41.0,
                           world_point=(2.0, 1.0, 0.15)), verified_points=((2.0, 1.0, 0.15),))
    remember = Remember(store, Clock(42.0), "red ball", "sports ball")
    assert _tick(remember) == S.SUCCESS
    (observation,) = store.all()
    assert observation.position == (2.0, 1.0, 0.15) and observation.stamp == 42.0
    assert observation.source == "vlm_verified" and observation.confidence == pytest.approx(0.85)


def test_a_store_that_refuses_writes_never_crashes_the_tick(tmp_path):
    memory = SpatialMemory(tmp_path / "memory.db", embedder=LexicalEmbedder())
    seen = memory.remember("sports ball", "red ball", (1.0, 1.0, 0.15), 5.0, "vlm_verified", 0.9)
    assert _tick(Recall(memory, "red ball")) == S.SUCCESS
    memory.close()  # from here on every write fails
    _board(rejected_points=(), verdict=Verdict(match=True, confidence=0.9, reason="", track_id=1, stamp=6.0,
                                               world_point=(1.0, 1.0, 0.15)), verified_points=())
    mark = MarkStale(memory, Clock(9.0))
    assert _tick(mark) == S.SUCCESS and mark.marked == [] and "could not mark" in mark.feedback_message
    remember = Remember(memory, Clock(9.0), "red ball", "sports ball")
    assert _tick(remember) == S.SUCCESS and remember.stored == [] and "not remembered" in remember.feedback_message
    with SpatialMemory(tmp_path / "memory.db", embedder=LexicalEmbedder()) as reopened:
        assert [o.id for o in reopened.all()] == [seen.id] and not reopened.get(seen.id).stale


def test_an_unreadable_store_makes_recall_fail_so_the_mission_searches(tmp_path):
    memory = SpatialMemory(tmp_path / "memory.db", embedder=LexicalEmbedder())
    memory.remember("sports ball", "red ball", (1.0, 1.0, 0.15), 5.0, "vlm_verified", 0.9)
    memory.close()
    recall = Recall(memory, "red ball")
    assert _tick(recall) == S.FAILURE and "memory unreadable" in recall.feedback_message
    assert py_trees.blackboard.Blackboard.storage[keys.GOAL_POINT.name] is None


def test_at_recalled_place_holds_only_for_a_track_in_the_local_search_area():
    from behaviours.at_recalled_place import AtRecalledPlace
    from behaviours.local_search_first import LocalArea
    from perception.types import Box, TargetTrack

    board = py_trees.blackboard.Client(name="test")
    for key in (keys.LOCAL_SEARCH, keys.TARGET_TRACK):
        board.register_key(key.name, access=py_trees.common.Access.WRITE)

    def status(local, world_point, tracked=True):
        track = TargetTrack(label="sports ball", box=Box(10, 10, 40, 40), stamp=0.0, last_seen=0.0, hits=5,
                            image_size=(320, 240), track_id=1, world_point=world_point) if tracked else None
        board.set(keys.LOCAL_SEARCH.name, local, overwrite=True)
        board.set(keys.TARGET_TRACK.name, track, overwrite=True)
        return _tick(AtRecalledPlace())

    area = LocalArea((2.0, 1.0), 0.8)
    assert status(area, (2.5, 1.3, 0.1)) == S.SUCCESS  # 0.58 m from the recalled point
    assert status(area, (3.0, 1.0, 0.1)) == S.FAILURE  # a candidate 1 m off is another one
    assert status(area, None) == S.FAILURE  # no world point: nothing says where it is
    assert status(area, None, tracked=False) == S.FAILURE
    assert status(None, (2.0, 1.0, 0.1)) == S.FAILURE  # the full search: no recalled place


def test_asked_ahead_leaves_the_candidate_to_ask_ahead_until_the_robot_is_near_with_no_opinion():
    from behaviours.asked_ahead import AskedAhead
    from behaviours.local_search_first import LocalArea
    from perception.types import Box, Pose2D, TargetTrack
    from perception.vlm.opinions import Opinion, OpinionLedger, Viewpoint

    class Standing:
        def __init__(self) -> None:
            self.at = Pose2D(0.0, 1.0, 0.0)

        def pose(self) -> Pose2D:
            return self.at

    board = py_trees.blackboard.Client(name="test")
    for key in (keys.LOCAL_SEARCH, keys.TARGET_TRACK, keys.ASKING_AHEAD):
        board.register_key(key.name, access=py_trees.common.Access.WRITE)
    ball = (2.0, 1.0, 0.1)
    board.set(keys.LOCAL_SEARCH.name, LocalArea((2.0, 1.0), 0.8), overwrite=True)
    board.set(keys.TARGET_TRACK.name, TargetTrack(label="sports ball", box=Box(10, 10, 40, 40), stamp=0.0,
                                                  last_seen=0.0, hits=5, image_size=(320, 240), track_id=1,
                                                  world_point=ball), overwrite=True)
    robot, ledger = Standing(), OpinionLedger()
    leaf = AskedAhead(robot, ledger)
    assert _tick(leaf) == S.SUCCESS                        # 2 m away: AskAhead asks
    robot.at = Pose2D(0.8, 1.0, 0.0)
    board.set(keys.ASKING_AHEAD.name, 1, overwrite=True)
    assert _tick(leaf) == S.SUCCESS                        # 1.2 m, its question still out: wait for it
    board.set(keys.ASKING_AHEAD.name, None, overwrite=True)
    assert _tick(leaf) == S.FAILURE and "stop and ask" in leaf.feedback_message  # answered unusable: ask
    ledger.add(1, ball, Opinion(True, 0.9, "", Viewpoint(0.0, 1.0, 20.0, 2.0)))
    assert _tick(leaf) == S.SUCCESS                        # an opinion came: the approach goes on
    board.set(keys.LOCAL_SEARCH.name, None, overwrite=True)
    assert _tick(leaf) == S.FAILURE                        # the full search: asked standing, as ever
