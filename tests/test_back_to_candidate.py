"""A candidate lost before its verdict is gone back to, and two opinions from one place are one.

The servo held against a crate in front of a ball that had one "yes" lost its track, and the
search went elsewhere for the rest of its budget; two "no"s asked from nearly one place, the
tracked box's side jittering between them, rejected the true ball. These tests hold the
pieces that mend both: the ledger's distinct viewpoints and its unfinished candidates, the
view of a candidate on the seen map, and ChooseNextView/FollowPath going back and facing it.
"""

from __future__ import annotations

import math

import numpy as np
import py_trees
import pytest

from behaviours import keys
from behaviours.follow_path import FACING_RAD, FollowPath
from behaviours.next_view import ChooseNextView
from perception.exploration import SeenMap
from perception.exploration.explorer import Explorer
from perception.exploration.next_view import sight_clear, view_of
from perception.exploration.seen_map import LOGODDS_MAX
from perception.types import Pose2D
from perception.vlm.opinions import Opinion, OpinionLedger, Viewpoint, distinct_viewpoints
from sim.robot import SimRobot
from sim.scenarios.validate import scenario_from_dict
from sim.truth_detector import GroundTruthDetector
from tests.seen_rooms import square_room

S = py_trees.common.Status


# ---------------------------------------------------------------- distinct viewpoints


def test_one_place_is_one_viewpoint_however_the_box_jitters():
    here = Viewpoint(0.0, 0.0, side_px=20.0, range_m=2.0)
    jittered = Viewpoint(0.03, 0.0, side_px=30.0, range_m=1.97)  # box 1.5x, robot 3 cm on
    assert not distinct_viewpoints(here, jittered)
    nearer = Viewpoint(0.5, 0.0, side_px=21.0, range_m=1.5)      # range 1.33x: another view
    assert distinct_viewpoints(here, nearer)
    around = Viewpoint(0.0, 0.8, side_px=20.0, range_m=2.0)      # 0.8 m round at 2 m
    assert distinct_viewpoints(here, around)
    # Without a world point the box's side is all there is to go on.
    unknown = Viewpoint(0.0, 0.0, side_px=20.0), Viewpoint(0.0, 0.0, side_px=30.0)
    assert distinct_viewpoints(*unknown)


def _opinion(match: bool, x: float = 0.0) -> Opinion:
    return Opinion(match, 0.9, "", Viewpoint(x, 0.0, 20.0, 2.0))


def test_the_ledger_lists_undecided_candidates_that_lean_yes():
    ledger = OpinionLedger()
    ledger.add(1, (2.0, 0.0, 0.1), _opinion(True))                          # 1 yes: lost before its verdict
    ledger.add(2, (-2.0, 0.0, 0.1), _opinion(False))                        # 1 no: leans no
    ledger.add(3, (0.0, 2.0, 0.1), _opinion(True))
    ledger.add(3, (0.0, 2.0, 0.1), _opinion(True, x=1.0))                   # 2 yes: confirmed
    ledger.add(4, (0.0, -2.0, 0.1), _opinion(True))
    ledger.add(4, (0.0, -2.0, 0.1), _opinion(False, x=1.0))                 # 1 yes, 1 no: undecided
    ledger.add(5, None, _opinion(True))                                     # nowhere to go back to
    unfinished = ledger.unfinished(votes=2, votes_to_reject=2)
    assert [(point[:2], yes, no) for point, yes, no in unfinished] == [((2.0, 0.0), 1, 0), ((0.0, -2.0), 1, 1)]


# ---------------------------------------------------------------- the view of a candidate


def _room_with_crate() -> SeenMap:
    """An 8 m room seen everywhere, a 0.6 x 1.6 m crate at x 0.5, and a small closed box round
    (-2.5, 2.5) that nothing reaches."""
    seen, x, y, _ = square_room(4.0, 10.0)
    crate = (np.abs(x - 0.5) <= 0.3) & (np.abs(y) <= 0.8)
    box = (np.abs(np.abs(x + 2.5) - 0.6) < 0.1) & (np.abs(y - 2.5) < 0.7) | \
          (np.abs(np.abs(y - 2.5) - 0.6) < 0.1) & (np.abs(x + 2.5) < 0.7)
    for solid in (crate, box):
        seen.logodds[solid] = LOGODDS_MAX
    return seen


def _outside_crate(x: float, y: float) -> float:
    return math.hypot(max(abs(x - 0.5) - 0.3, 0.0), max(abs(y) - 0.8, 0.0))


def test_the_view_of_a_candidate_behind_a_crate_sees_past_it_and_goes_round_it():
    seen = _room_with_crate()
    start, ball = (-2.5, 0.0), (1.7, 0.0)
    goal = view_of(seen, start, ball)
    assert goal is not None and goal.face == ball
    gx, gy = goal.world_point
    assert 0.8 <= math.hypot(gx - ball[0], gy - ball[1]) <= 1.5
    assert sight_clear(seen, goal.world_point, ball)
    for t in np.linspace(0.0, 1.0, 60):  # the line of sight passes the crate
        assert _outside_crate(gx + t * (ball[0] - gx), gy + t * (ball[1] - gy)) > 0.0
    points = [start, *goal.waypoints]
    for (ax, ay), (bx, by) in zip(points[:-1], points[1:]):
        for t in np.linspace(0.0, 1.0, 50):
            assert _outside_crate(ax + t * (bx - ax), ay + t * (by - ay)) >= 0.25
    assert not sight_clear(seen, start, ball)  # from the start the crate is in the way
    assert view_of(seen, start, (-2.5, 2.5)) is None  # inside the closed box: no pose reaches it


# ---------------------------------------------------------------- the leaves


class _StandingRobot:
    def __init__(self, x: float, y: float) -> None:
        self._pose = Pose2D(x, y, 0.0)

    def pose(self) -> Pose2D:
        return self._pose


def test_choose_next_view_goes_back_to_a_lost_candidate_twice_then_searches():
    seen = _room_with_crate()
    seen.seen_this_pass[:] = False  # something left to explore
    ledger = OpinionLedger()
    ledger.add(1, (1.7, 0.0, 0.1), _opinion(True))
    leaf = ChooseNextView(_StandingRobot(-2.5, 0.0), Explorer(seen), ledger=ledger, max_returns=2)
    leaf.setup()
    faces = []
    for _ in range(3):
        leaf.tick_once()
        assert leaf.status == S.SUCCESS
        faces.append(keys.peek(keys.NEXT_VIEW).face)
    assert faces[:2] == [(1.7, 0.0), (1.7, 0.0)] and faces[2] is None
    assert "back to the candidate" not in leaf.feedback_message
    with pytest.raises(ValueError, match="max_returns"):
        ChooseNextView(_StandingRobot(0.0, 0.0), Explorer(seen), ledger=ledger, max_returns=-1)


#: The crate world: a crate between the start and a red ball close behind it.
CRATE_WORLD = {"name": "crate_hides", "arena": {"width": 8, "depth": 8}, "robot": {"x": -2.5, "y": 0.0, "yaw_deg": 0.0},
               "objects": [{"name": "goal", "class": "sports ball", "color": "red", "x": 1.7, "y": 0.0}],
               "obstacles": [{"name": "crate0", "x": 0.5, "y": 0.0, "size": [0.6, 1.6, 0.9]}],
               "goal": "goal", "query": "red ball"}


def test_the_robot_drives_back_round_the_crate_and_faces_the_candidate():
    with SimRobot(scenario_from_dict(CRATE_WORLD), seed=0) as robot:
        explorer = Explorer(SeenMap(seen_range_m=3.0))
        for k in range(24):  # a look round from the start, and one from beside the crate
            for x, y in ((-2.5, 0.0), (0.5, 2.2)):
                robot.teleport(x, y, 2.0 * math.pi * k / 24)
                robot.step(0.1)
                explorer.add_frame(robot.observe(), (x, y))
        robot.teleport(-2.5, 0.0, math.pi)  # back at the start, facing away
        robot.step(0.1)
        ledger = OpinionLedger()
        ledger.add(1, (1.7, 0.0, 0.1), _opinion(True))
        leg = py_trees.composites.Sequence(name="BackToIt", memory=True, children=[
            ChooseNextView(robot, explorer, ledger=ledger), FollowPath(robot, explorer)])
        leg.setup_with_descendants()
        for _ in range(900):
            leg.tick_once()
            robot.step(0.1)
            if leg.status != S.RUNNING:
                break
        assert leg.status == S.SUCCESS
        pose = robot.pose()
        assert math.hypot(pose.x - 1.7, pose.y) <= 1.5 + 0.35
        assert abs(pose.bearing_to(1.7, 0.0)) <= FACING_RAD + 0.05
        seen = GroundTruthDetector(robot, miss_rate=0.0).detect_observation(robot.observe())
        assert [d.object_id for d in seen] == ["goal"]  # in the frame: the detector takes it up again


# ---------------------------------------------------------------- a second look after a rejection


def test_a_reopened_rejection_needs_more_yes_than_no_and_one_more_no_rejects_it_again():
    ledger = OpinionLedger()
    ball = (2.0, 0.0, 0.1)
    ledger.add(1, ball, _opinion(False))
    ledger.add(1, ball, _opinion(False, x=1.0))
    assert ledger.verdict(1, ball, 2, 2) is False and ledger.second_looks() == []
    assert ledger.reopen_rejected(2) == [ball]
    assert ledger.reopen_rejected(2) == []           # once only
    assert ledger.verdict(1, ball, 2, 2) is None and ledger.second_looks() == [ball]
    for k, expected in ((2, None), (3, None), (4, True)):  # three "yes" outvote two "no"
        ledger.add(1, ball, _opinion(True, x=float(k)))
        assert ledger.verdict(1, ball, 2, 2) is expected
    again = OpinionLedger()
    again.add(1, ball, _opinion(False))
    again.add(1, ball, _opinion(False, x=1.0))
    again.reopen_rejected(2)
    again.add(1, ball, _opinion(False, x=2.0))           # one more "no": rejected for good
    assert again.verdict(1, ball, 2, 2) is False and again.second_looks() == []


def test_a_candidate_set_aside_undecided_or_still_open_is_not_reopened():
    ledger = OpinionLedger()
    for k in range(6):  # six opinions, three each way: set aside, not rejected by its "no"s
        ledger.add(1, (2.0, 0.0, 0.1), _opinion(k % 2 == 0, x=float(k)))
    ledger.add(2, (-2.0, 0.0, 0.1), _opinion(False))  # one "no": still open
    assert ledger.reopen_rejected(2) == []


def test_the_places_held_against_candidates_leave_out_the_ones_looked_at_again():
    ledger = OpinionLedger()
    rejected, other = (2.0, 0.0, 0.1), (-2.0, 1.0, 0.1)
    for point in (rejected, other):
        ledger.add(None, point, _opinion(False))
        ledger.add(None, point, _opinion(False, x=1.0))
    blackboard = py_trees.blackboard.Client(name="reader")
    for key in keys.JUDGED_PLACES:
        blackboard.register_key(key=key.name, access=py_trees.common.Access.WRITE)
    blackboard.set(keys.REJECTED_POINTS.name, (rejected, other))
    blackboard.set(keys.EMPTY_SIGHTINGS.name, ())
    assert keys.read_judged_places(blackboard, ledger) == (rejected, other)
    ledger.add(None, other, _opinion(False, x=2.0))  # more "no"s than it took to reject it: not reopened
    ledger.reopen_rejected(2)
    assert keys.read_judged_places(blackboard, ledger) == (other,)
    assert keys.read_judged_places(blackboard) == (rejected, other)  # without the ledger, as before


def test_when_the_first_pass_ends_a_rejected_candidate_gets_one_view_then_the_search_goes_on():
    seen = _room_with_crate()  # seen everywhere: the first pass has nothing left to show
    ledger = OpinionLedger()
    ledger.add(1, (1.7, 0.0, 0.1), _opinion(False))
    ledger.add(1, (1.7, 0.0, 0.1), _opinion(False, x=1.0))
    explorer = Explorer(seen)
    leaf = ChooseNextView(_StandingRobot(-2.5, 0.0), explorer, ledger=ledger)
    leaf.setup()
    leaf.tick_once()
    assert leaf.status == S.SUCCESS and explorer.passes == 2
    assert keys.peek(keys.NEXT_VIEW).face == (1.7, 0.0) and "second look" in leaf.feedback_message
    leaf.tick_once()  # then the second pass
    assert leaf.status == S.SUCCESS and keys.peek(keys.NEXT_VIEW).face is None
