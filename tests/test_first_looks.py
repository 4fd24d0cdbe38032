"""What a full search looks at first after a memory-first mission's local search.

Two ways memory lost to a blind search: the VLM said "no" twice about the right ball at the
recalled place, from the straight line in, and the rejection's second look came only after the
whole search; and a ball of the target class in view on the way to the (empty) recalled place
was passed by, and the full search, starting far from it, found it last. These tests hold the
pieces that mend both: a second look from another side, the candidates the local search passed
by, and ChooseNextView queueing both when the local search hands over.
"""

from __future__ import annotations

import math

import numpy as np
import py_trees

from behaviours import keys
from behaviours.local_search_first import LocalArea, LocalSearchReport
from behaviours.next_view import ChooseNextView
from behaviours.select_target import PASSED_FRAMES, SelectTarget, note_passed
from perception.exploration import SeenMap
from perception.exploration.explorer import Explorer
from perception.exploration.next_view import sight_clear, view_of
from perception.types import Box, CameraIntrinsics, Detection, Observation, Pose2D, Pose3D, VlmSighting
from perception.vlm.opinions import Opinion, OpinionLedger, Viewpoint, bearing_apart, from_another_side
from tests.seen_rooms import square_room

S = py_trees.common.Status


def _no(x: float, y: float) -> Opinion:
    return Opinion(False, 0.9, "", Viewpoint(x, y, 20.0, math.hypot(x - 2.0, y)))


def _rejected_from_the_west(ledger: OpinionLedger, ball=(2.0, 0.0, 0.1)) -> None:
    """Two "no"s from the straight line in from the west: at 3 m and at 1 m."""
    ledger.add(1, ball, _no(-1.0, 0.0))
    ledger.add(1, ball, _no(1.0, 0.0))
    assert ledger.verdict(1, ball, 2, 2) is False


# ---------------------------------------------------------------- another side


def test_bearings_round_a_point_and_what_counts_as_another_side():
    centre = (2.0, 0.0)
    assert math.isclose(bearing_apart(centre, (1.0, 0.0), (3.0, 0.0)), math.pi)
    assert math.isclose(bearing_apart(centre, (1.0, 0.0), (0.0, 0.0)), 0.0, abs_tol=1e-12)
    assert math.isclose(bearing_apart(centre, (2.0, 1.0), (1.0, 0.0)), math.pi / 2)
    west = [(-1.0, 0.0), (1.0, 0.0)]
    assert not from_another_side(centre, (0.0, 0.5), west)     # 14 degrees off the line in
    assert from_another_side(centre, (2.0, 1.5), west)         # 90 degrees round
    assert from_another_side(centre, (0.0, 0.0), [])           # nothing to differ from


def test_reopen_near_gives_a_second_look_only_to_the_rejections_at_the_place():
    ledger = OpinionLedger()
    _rejected_from_the_west(ledger)
    far = (-3.0, 2.0, 0.1)
    ledger.add(2, far, _no(-3.0, 0.0))
    ledger.add(2, far, _no(-3.0, 1.0))
    assert ledger.reopen_near((2.2, 0.1), 0.7, 2) == [(2.0, 0.0, 0.1)]
    assert ledger.reopen_near((2.2, 0.1), 0.7, 2) == []         # once only
    assert ledger.second_looks() == [(2.0, 0.0, 0.1)]
    assert ledger.reopen_rejected(2) == [far]                   # the rest get theirs after the search


def test_a_second_look_is_taken_only_from_another_side_until_its_first_new_opinion():
    ledger = OpinionLedger()
    ball = (2.0, 0.0, 0.1)
    _rejected_from_the_west(ledger)
    ledger.reopen_rejected(2)
    assert ledger.second_looks(camera_xy=(0.5, 0.1)) == []      # where it was judged from: still held
    assert ledger.second_looks(camera_xy=(2.0, 1.5)) == [ball]  # from the side
    assert ledger.earlier_views(ball) == [(-1.0, 0.0), (1.0, 0.0)]
    ledger.add(1, ball, Opinion(True, 0.9, "", Viewpoint(2.0, 1.5, 20.0, 1.5)))
    assert ledger.second_looks(camera_xy=(0.5, 0.1)) == [ball]  # judged since: the look is under way
    other = OpinionLedger()
    _rejected_from_the_west(other)
    other.reopen_rejected(2)
    other.any_side(ball)                                        # no other side within reach
    assert other.second_looks(camera_xy=(0.5, 0.1)) == [ball]


def _open_room() -> SeenMap:
    """An 8 m room, seen everywhere and empty."""
    return square_room(4.0, 10.0)[0]


def test_the_view_for_a_second_look_comes_from_another_side_of_the_candidate():
    seen, here, ball = _open_room(), (0.9, 0.0), (2.0, 0.0)
    nearest = view_of(seen, here, ball)
    assert nearest is not None and bearing_apart(ball, nearest.world_point, here) < math.radians(10)
    west = [(-1.0, 0.0), (1.0, 0.0)]
    side = view_of(seen, here, ball, accept=lambda pose: from_another_side(ball, pose, west))
    assert side is not None and side.face == ball and sight_clear(seen, side.world_point, ball)
    assert all(bearing_apart(ball, side.world_point, w) >= math.radians(45) for w in west)
    assert 0.8 <= math.hypot(side.world_point[0] - ball[0], side.world_point[1] - ball[1]) <= 1.5
    assert view_of(seen, here, ball, accept=lambda pose: False) is None


# ---------------------------------------------------------------- candidates passed by

K = CameraIntrinsics.from_vertical_fov(320, 240, 60.0)
CAMERA = Pose3D(np.zeros(3), np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]))  # looks along +x
LEFT = Box.from_center(80, 120, 20, 20)    # world y > 0, 3 m ahead
RIGHT = Box.from_center(240, 120, 20, 20)  # world y < 0


def _frame(stamp: float, detections, local) -> None:
    writer = py_trees.blackboard.Client(name="test")
    for key in (keys.OBSERVATION, keys.DETECTIONS, keys.REJECTED_POINTS, keys.LOCAL_SEARCH):
        keys.register(writer, key, write=True)
    depth = np.full((240, 320), 3.0, np.float32)
    writer.set(keys.OBSERVATION.name, Observation(stamp, CAMERA, K, np.zeros((240, 320, 3), np.uint8), depth),
               overwrite=True)
    writer.set(keys.DETECTIONS.name, tuple(detections), overwrite=True)
    writer.set(keys.REJECTED_POINTS.name, (), overwrite=True)
    writer.set(keys.LOCAL_SEARCH.name, local, overwrite=True)


def test_note_passed_counts_frames_per_place():
    passed: list[list] = []
    for point in ((1.0, 1.0, 0.1), (1.1, 1.0, 0.1), (-2.0, 0.0, 0.1)):
        note_passed(passed, point, 0.5)
    assert [(round(p[0], 1), n) for p, n in passed] == [(1.1, 2), (-2.0, 1)]


def test_a_local_search_notes_the_candidates_it_passes_by_once_seen_in_a_few_frames():
    leaf = SelectTarget("sports ball")
    leaf.setup()
    area = LocalArea((6.0, -1.0), 0.7)  # the recalled place, far to the right of both balls
    for k in range(PASSED_FRAMES):
        assert keys.peek(keys.PASSED_CANDIDATES) == ()
        _frame(0.1 * (k + 1), [Detection(LEFT, "sports ball", 0.8), Detection(RIGHT, "cup", 0.9)], area)
        leaf.tick_once()
        assert keys.peek(keys.TARGET_TRACK) is None  # away from the place: not taken up
    (point,) = keys.peek(keys.PASSED_CANDIDATES)
    assert point[0] > 2.5 and point[1] > 0.5           # the ball, not the cup
    _frame(1.0, [Detection(LEFT, "sports ball", 0.8)], None)  # the full search takes it up
    leaf.tick_once()
    assert keys.peek(keys.TARGET_TRACK) is not None


# ---------------------------------------------------------------- the full search's first looks


class _StandingRobot:
    def __init__(self, x: float, y: float) -> None:
        self._pose = Pose2D(x, y, 0.0)

    def pose(self) -> Pose2D:
        return self._pose


def _hand_over(rejected=(), passed=()) -> None:
    writer = py_trees.blackboard.Client(name="local")
    for key in (keys.MEMORY_LOCAL_SEARCH, keys.PASSED_CANDIDATES, keys.REJECTED_POINTS, keys.EMPTY_SIGHTINGS):
        keys.register(writer, key, write=True)
    writer.set(keys.MEMORY_LOCAL_SEARCH.name, LocalSearchReport("not there", 9.0, LocalArea((2.0, 0.0), 0.7)),
               overwrite=True)
    writer.set(keys.PASSED_CANDIDATES.name, tuple(passed), overwrite=True)
    writer.set(keys.REJECTED_POINTS.name, tuple(rejected), overwrite=True)
    writer.set(keys.EMPTY_SIGHTINGS.name, (), overwrite=True)


def test_after_a_hand_over_the_search_looks_again_at_the_recalled_place_from_the_side_then_at_what_it_passed():
    seen = _open_room()
    seen.seen_this_pass[:] = False  # something left to explore
    ledger = OpinionLedger()
    ball = (2.0, 0.0, 0.1)
    _rejected_from_the_west(ledger)
    far, near = (-3.0, 3.0, 0.1), (-1.0, -2.5, 0.1)
    leaf = ChooseNextView(_StandingRobot(1.0, 0.0), Explorer(seen), ledger=ledger)
    leaf.setup()
    _hand_over(rejected=[ball], passed=[far, near, (2.3, 0.2, 0.1)])  # the last lies in the area: not passed
    faces = []
    for _ in range(4):
        leaf.tick_once()
        assert leaf.status == S.SUCCESS
        goal = keys.peek(keys.NEXT_VIEW)
        faces.append(goal.face)
        if len(faces) == 1:
            assert "another side" in leaf.feedback_message
            assert from_another_side(ball, goal.world_point, ledger.earlier_views(ball))
    assert faces[:3] == [ball[:2], near[:2], far[:2]] and faces[3] is None  # then the search's own views
    assert ledger.second_looks(camera_xy=(1.0, 0.0)) == []  # still held against from the line in


def test_without_a_hand_over_or_after_a_local_success_there_are_no_first_looks():
    seen = _open_room()
    seen.seen_this_pass[:] = False
    ledger = OpinionLedger()
    _rejected_from_the_west(ledger)
    leaf = ChooseNextView(_StandingRobot(1.0, 0.0), Explorer(seen), ledger=ledger)
    leaf.setup()
    writer = py_trees.blackboard.Client(name="local")
    for key in (keys.MEMORY_LOCAL_SEARCH, keys.PASSED_CANDIDATES):
        keys.register(writer, key, write=True)
    writer.set(keys.PASSED_CANDIDATES.name, ((-3.0, 3.0, 0.1),), overwrite=True)
    for report in (None, LocalSearchReport("found elsewhere", 4.0, LocalArea((2.0, 0.0), 0.7))):
        writer.set(keys.MEMORY_LOCAL_SEARCH.name, report, overwrite=True)
        leaf.tick_once()
        assert keys.peek(keys.NEXT_VIEW).face is None
    assert ledger.second_looks() == []  # the rejection keeps waiting for the search's end


# ---------------------------------------------------------------- second looks halfway through the budget


class _ClockedRobot(_StandingRobot):
    def __init__(self, x: float, y: float) -> None:
        super().__init__(x, y)
        self.t = 100.0

    def now(self) -> float:
        return self.t


def _rejected_elsewhere() -> None:
    writer = py_trees.blackboard.Client(name="verify")
    for key in (keys.REJECTED_POINTS, keys.EMPTY_SIGHTINGS, keys.MEMORY_LOCAL_SEARCH, keys.PASSED_CANDIDATES):
        keys.register(writer, key, write=True)
    writer.set(keys.REJECTED_POINTS.name, ((2.0, 0.0, 0.1),), overwrite=True)
    writer.set(keys.EMPTY_SIGHTINGS.name, (), overwrite=True)


def test_halfway_through_its_budget_the_search_gives_the_rejected_their_second_look_though_not_done():
    # 1103 (moved, a dev world): the true ball called grey from both views was rejected at 27 s,
    # the first pass went on exploring till 153 s, and its second look came 9 s before the end.
    seen = _open_room()
    seen.seen_this_pass[:] = False  # much left to explore: the first pass is far from done
    ledger = OpinionLedger()
    ball = (2.0, 0.0, 0.1)
    _rejected_from_the_west(ledger)
    _rejected_elsewhere()
    robot = _ClockedRobot(1.0, 0.0)
    leaf = ChooseNextView(robot, Explorer(seen), ledger=ledger, budget_s=100.0)
    leaf.setup()
    leaf.new_run()                    # the run starts at t = 100
    robot.t = 149.0
    leaf.tick_once()
    assert keys.peek(keys.NEXT_VIEW).face is None and ledger.second_looks() == []  # 49 s in: explore on
    robot.t = 150.0
    leaf.tick_once()
    goal = keys.peek(keys.NEXT_VIEW)
    assert goal.face == ball[:2] and "half the budget gone" in leaf.feedback_message
    assert from_another_side(ball, goal.world_point, ledger.earlier_views(ball))
    assert ledger.verdict(1, ball, 2, 2) is None  # reopened: one more "no" rejects it, as ever
    robot.t = 151.0
    leaf.tick_once()
    assert keys.peek(keys.NEXT_VIEW).face is None  # once: then the first pass goes on


def test_without_a_budget_the_second_looks_wait_for_the_first_pass():
    seen = _open_room()
    seen.seen_this_pass[:] = False
    ledger = OpinionLedger()
    _rejected_from_the_west(ledger)
    _rejected_elsewhere()
    robot = _ClockedRobot(1.0, 0.0)
    leaf = ChooseNextView(robot, Explorer(seen), ledger=ledger)
    leaf.setup()
    robot.t = 1e6
    leaf.tick_once()
    assert keys.peek(keys.NEXT_VIEW).face is None and ledger.second_looks() == []


# ---------------------------------------------------------------- doubts deferred to the second looks


def _doubts(doubted, deferred: bool, sighting=None, soft=()) -> None:
    writer = py_trees.blackboard.Client(name="doubts")
    for key in (keys.DOUBTED_PLACES, keys.FIRM_DOUBTS, keys.DOUBTS_DEFERRED, keys.VLM_SIGHTING):
        keys.register(writer, key, write=True)
    writer.set(keys.DOUBTED_PLACES.name, tuple(doubted) + tuple(soft), overwrite=True)
    writer.set(keys.FIRM_DOUBTS.name, tuple(doubted), overwrite=True)
    writer.set(keys.DOUBTS_DEFERRED.name, deferred, overwrite=True)
    writer.set(keys.VLM_SIGHTING.name, sighting, overwrite=True)


def test_while_doubts_are_deferred_a_doubted_candidate_alone_in_view_is_noted_not_taken_up():
    # 1507 (moved, a dev world): the purple and blue balls episode 1 had named were judged again,
    # two questions each, before the yellow one was looked for: 48 s where blind took 10.5 s.
    leaf = SelectTarget("sports ball")
    leaf.setup()
    ball = leaf._point_of(Detection(LEFT, "sports ball", 0.8), Observation(0.0, CAMERA, K, None,
                                                                           np.full((240, 320), 3.0, np.float32)))
    _doubts([ball], deferred=True)
    for k in range(PASSED_FRAMES):
        _frame(0.1 * (k + 1), [Detection(LEFT, "sports ball", 0.8)], None)
        leaf.tick_once()
        assert keys.peek(keys.TARGET_TRACK) is None
    (noted,) = keys.peek(keys.DEFERRED_CANDIDATES)
    assert math.dist(noted[:2], ball[:2]) < 0.1
    assert keys.peek(keys.PASSED_CANDIDATES) == ()  # passed by for the doubt, not by a local search
    _frame(0.5, [Detection(LEFT, "sports ball", 0.8), Detection(RIGHT, "sports ball", 0.5)], None)
    leaf.tick_once()
    assert keys.peek(keys.TARGET_TRACK).box.center[0] > 160  # any other candidate is taken up


def test_a_doubted_candidate_is_taken_up_where_the_vlm_now_sees_the_target_or_once_doubts_are_released():
    for deferred, sighted in ((True, True), (False, False)):
        leaf = SelectTarget("sports ball", prefer_sighting=True)
        leaf.setup()
        ball = leaf._point_of(Detection(LEFT, "sports ball", 0.8), Observation(0.0, CAMERA, K, None,
                                                                               np.full((240, 320), 3.0, np.float32)))
        sighting = VlmSighting("yellow ball", LEFT, 0.0, world_point=ball) if sighted else None
        _doubts([ball], deferred=deferred, sighting=sighting)
        _frame(0.1, [Detection(LEFT, "sports ball", 0.8)], None)
        leaf.tick_once()
        assert keys.peek(keys.TARGET_TRACK) is not None, (deferred, sighted)


def test_a_candidate_doubted_on_one_passing_word_is_not_deferred():
    # The goal misnamed once from afar in an earlier mission: one word is not firm evidence.
    leaf = SelectTarget("sports ball")
    leaf.setup()
    ball = leaf._point_of(Detection(LEFT, "sports ball", 0.8), Observation(0.0, CAMERA, K, None,
                                                                           np.full((240, 320), 3.0, np.float32)))
    _doubts([], deferred=True, soft=[ball])
    _frame(0.1, [Detection(LEFT, "sports ball", 0.8)], None)
    leaf.tick_once()
    assert keys.peek(keys.TARGET_TRACK) is not None and keys.peek(keys.DEFERRED_CANDIDATES) == ()


def _deferred(points) -> None:
    writer = py_trees.blackboard.Client(name="select")
    keys.register(writer, keys.DEFERRED_CANDIDATES, write=True)
    writer.set(keys.DEFERRED_CANDIDATES.name, tuple(points), overwrite=True)


def test_halfway_through_its_budget_the_search_releases_the_doubts_and_looks_at_the_candidates_it_passed_by():
    seen = _open_room()
    seen.seen_this_pass[:] = False
    _rejected_elsewhere()
    robot = _ClockedRobot(1.0, 0.0)
    leaf = ChooseNextView(robot, Explorer(seen), ledger=OpinionLedger(), budget_s=100.0)
    leaf.setup()
    assert keys.peek(keys.DOUBTS_DEFERRED) is False  # no run yet: nothing deferred
    leaf.new_run()
    far, near, judged = (-3.0, 3.0, 0.1), (-1.0, -2.5, 0.1), (2.0, 0.0, 0.1)
    _deferred([far, judged, near])
    robot.t = 149.0
    leaf.tick_once()
    assert keys.peek(keys.DOUBTS_DEFERRED) is True and keys.peek(keys.NEXT_VIEW).face is None
    faces = []
    for t in (150.0, 151.0, 152.0):
        robot.t = t
        leaf.tick_once()
        faces.append(keys.peek(keys.NEXT_VIEW).face)
    assert keys.peek(keys.DOUBTS_DEFERRED) is False
    assert faces == [near[:2], far[:2], None]  # nearest first, the rejected place not again, then explore
    leaf.new_run()
    assert keys.peek(keys.DOUBTS_DEFERRED) is True  # each run defers afresh


def test_with_nothing_left_to_see_the_search_looks_at_the_deferred_before_giving_up():
    seen = _open_room()  # seen everywhere: no view would show anything new
    _rejected_elsewhere()
    leaf = ChooseNextView(_ClockedRobot(1.0, 0.0), Explorer(seen))
    leaf.setup()
    leaf.new_run()
    _deferred([(-1.0, -2.5, 0.1)])
    leaf.tick_once()
    assert leaf.status == S.SUCCESS and keys.peek(keys.NEXT_VIEW).face == (-1.0, -2.5)
    assert keys.peek(keys.DOUBTS_DEFERRED) is False
