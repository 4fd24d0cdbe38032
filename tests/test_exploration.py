"""Exploration from what the robot has seen: the seen map, the next view, the way there, the end.

The map is checked on real rendered frames of a constructed world (a crate hides a cell from
the start; a pose with a line of sight shows it), the planner on constructed grids, and the
whole search on a mission that must end "searched everything" having seen the whole room.
"""

from __future__ import annotations

import math

import numpy as np
import py_trees
import pytest

from behaviours import keys
from perception.exploration import ExplorePlan, SeenMap, choose_next_view, view_scan
from perception.exploration.next_view import traversable, view_gains
from perception.types import Observation
from sim.robot import SimRobot
from sim.scenarios.validate import scenario_from_dict
from trees.driver import run_tree
from trees.missions import find_object
from sim.truth_detector import GroundTruthDetector
from tests.seen_rooms import square_room

#: A crate (x 0.5, 0.6 m by 1.6 m, taller than the camera) between the start (-2.5, 0) and the
#: cell at (2.0, 0); nothing else in an 8 m room.
CRATE_WORLD = {"name": "crate_hides", "arena": {"width": 8, "depth": 8}, "robot": {"x": -2.5, "y": 0.0, "yaw_deg": 0.0},
               "objects": [{"name": "goal", "class": "sports ball", "color": "red", "x": 2.0, "y": 0.0}],
               "obstacles": [{"name": "crate0", "x": 0.5, "y": 0.0, "size": [0.6, 1.6, 0.9]}],
               "goal": "goal", "query": "red ball"}
HIDDEN = (1.8, 0.0)  # just in front of the ball, behind the crate as seen from the start


def _scan_from(robot: SimRobot, seen: SeenMap, x: float, y: float, turns: int = 24) -> None:
    """Puts a full turn of frames taken at ``(x, y)`` on the map."""
    for k in range(turns):
        robot.teleport(x, y, 2.0 * math.pi * k / turns)
        robot.step(0.1)
        seen.integrate(view_scan(robot.observe()))
    seen.mark_free_disc(x, y, 0.3)


@pytest.fixture(scope="module")
def crate_robot():
    with SimRobot(scenario_from_dict(CRATE_WORLD), seed=0) as robot:
        yield robot


def test_a_cell_behind_a_crate_is_unseen_until_a_pose_with_a_line_of_sight(crate_robot):
    seen = SeenMap(seen_range_m=5.0)
    _scan_from(crate_robot, seen, -2.5, 0.0)
    assert seen.is_seen(-1.0, 0.0) and seen.is_seen(-1.5, 1.5)  # open floor in front and beside
    assert not seen.is_seen(*HIDDEN)                              # the crate's shadow
    occupied = seen.occupied
    cx, cy = seen.cells(np.array([0.2]), np.array([0.0]))        # the crate's near face
    assert occupied[cx[0] - 1:cx[0] + 2, cy[0]].any()
    _scan_from(crate_robot, seen, 0.5, 2.4)                       # beside the crate: a line of sight
    assert seen.is_seen(*HIDDEN)


def test_the_next_view_reveals_the_occluded_region_first(crate_robot):
    seen = SeenMap(seen_range_m=3.0)
    _scan_from(crate_robot, seen, -2.5, 0.0)
    goal = choose_next_view(seen, (-2.5, 0.0), ExplorePlan(), visited=[(-2.5, 0.0)])
    assert goal is not None
    gx, gy = goal.world_point
    # Within the seen range of the hidden cell, with a line of sight round the crate's end.
    assert math.hypot(gx - HIDDEN[0], gy - HIDDEN[1]) < 3.0
    assert abs(gy) > 0.8 + 0.3 or gx > 0.8 + 0.3
    # The way there goes round the crate: no leg passes through its footprint.
    points = [(-2.5, 0.0), *goal.waypoints]
    for (ax, ay), (bx, by) in zip(points[:-1], points[1:]):
        for t in np.linspace(0.0, 1.0, 50):
            x, y = ax + t * (bx - ax), ay + t * (by - ay)
            outside = math.hypot(max(abs(x - 0.5) - 0.3, 0.0), max(abs(y) - 0.8, 0.0))
            assert outside >= 0.25, (x, y)  # the robot's half-width, less a cell
    _scan_from(crate_robot, seen, gx, gy)
    assert seen.is_seen(*HIDDEN)


def _room_map(seen_everything: bool) -> SeenMap:
    """A 6 m room on a fresh map: walls occupied, the floor free, seen or not."""
    return square_room(3.0, 8.0, seen_floor=seen_everything)[0]


def test_nothing_to_reveal_in_a_room_seen_everywhere():
    assert choose_next_view(_room_map(True), (0.0, 0.0)) is None


def test_an_unseen_room_has_views_and_walls_hide_what_is_behind_them():
    seen = _room_map(False)
    goal = choose_next_view(seen, (0.0, 0.0), visited=[(0.0, 0.0)])
    assert goal is not None and goal.gain_m2 > 5.0
    # Outside the walls nothing counts: a view just inside a wall shows only the room.
    gains = view_gains(seen, np.array([2.5]), np.array([0.0]))
    assert gains[0] < math.pi * 3.0 ** 2 * 0.75


def test_the_robot_cannot_stand_by_a_wall():
    seen = _room_map(True)
    free = traversable(seen, 0.3)
    ix, iy = seen.cells(np.array([2.85, 0.0]), np.array([0.0, 0.0]))
    assert not free[ix[0], iy[0]] and free[ix[1], iy[1]]


def test_the_map_grows_with_what_is_seen_and_refuses_bad_settings():
    seen = SeenMap(initial_size_m=4.0, max_size_m=12.0)
    seen.mark_free_disc(0.0, 0.0, 0.3)
    assert seen.shape == (40, 40)
    seen.mark_free_disc(5.0, 0.0, 0.3)
    x_min, _, x_max, _ = seen.bounds()
    assert x_max > 5.3 and x_min <= -2.0 and seen.shape[0] * seen.resolution <= 12.0 + 1e-9
    for bad in ({"resolution_m": 0.0}, {"seen_range_m": float("nan")}, {"initial_size_m": 20.0, "max_size_m": 10.0}):
        with pytest.raises(ValueError):
            SeenMap(**bad)


def test_a_monocular_frame_sees_the_floor_but_marks_nothing_occupied(crate_robot):
    crate_robot.teleport(-2.5, 0.0, 0.0)
    crate_robot.step(0.1)
    frame = crate_robot.observe()
    flat = Observation(frame.stamp, frame.camera_pose, frame.intrinsics, frame.rgb, None)
    scan = view_scan(flat)
    assert not scan.has_depth and np.isinf(scan.hit_m).all()
    seen = SeenMap()
    seen.integrate(scan)
    assert seen.is_seen(-1.0, 0.0) and not seen.occupied.any()


class _OnlyTheRobot:
    """The four methods of ``robot_api.Robot`` and nothing else: no scenario, no arena, no teleport."""

    def __init__(self, robot: SimRobot) -> None:
        self._robot = robot

    def now(self):
        return self._robot.now()

    def observe(self):
        return self._robot.observe()

    def command(self, twist):
        self._robot.command(twist)

    def pose(self):
        return self._robot.pose()

    def step(self, dt):  # the driver advances a simulated robot (a real one runs on its own clock)
        self._robot.step(dt)

    def velocity(self):
        return self._robot.velocity()


def _explore_room(world: dict, budget_s: float = 170.0):
    with SimRobot(scenario_from_dict(world), seed=0) as sim:
        robot = _OnlyTheRobot(sim)
        detector = GroundTruthDetector(sim, seed=0)
        mission = find_object(robot, detector, target_class="sports ball", budget_s=budget_s)
        names = {node.name for node in mission.root.iterate()}
        result = run_tree(mission, robot, time_limit_s=budget_s + 10.0)
        return result, names, keys.peek(keys.SEEN_MAP), mission.report(), sim.pose()


@pytest.fixture(scope="module")
def empty_room():
    """A 5 m x 6 m room with a crate and no ball: the search must see it all and say so."""
    world = {"name": "empty_room", "arena": {"width": 5, "depth": 6},
             "robot": {"x": -1.5, "y": -2.0, "yaw_deg": 90.0},
             "objects": [{"name": "cup", "class": "cup", "color": "white", "x": 1.5, "y": 2.2}],
             "obstacles": [{"name": "crate0", "x": 0.4, "y": 0.6, "size": [0.8, 1.2, 0.9]}],
             "goal": None, "query": None}
    return world, _explore_room(world)


def test_exploration_needs_no_vantage_points_and_no_arena(empty_room):
    _, (result, names, _, _, _) = empty_room
    assert {"ChooseNextView", "FollowPath", "MapSeen"} <= names
    assert "NextVantage" not in names


def test_exploration_covers_a_reachable_room_and_ends_searched_everything(empty_room):
    world, (result, _, seen, report, _) = empty_room
    assert result.status == py_trees.common.Status.FAILURE and not result.timed_out
    assert report["search_result"] == "searched everything"
    assert report["exploration"]["views"] >= 2
    assert report["exploration"]["passes"] == 2  # it looked everywhere twice, the second time from nearer
    # Every floor cell of the room (not under the crate) has been seen.
    xs = np.arange(-2.5 + 0.15, 2.5 - 0.1, 0.1)
    ys = np.arange(-3.0 + 0.15, 3.0 - 0.1, 0.1)
    floor = [(x, y) for x in xs for y in ys if not (abs(x - 0.4) < 0.45 and abs(y - 0.6) < 0.65)]
    share = sum(seen.is_seen(x, y) for x, y in floor) / len(floor)
    assert share >= 0.95, share


def test_a_search_looks_again_from_nearer_before_it_has_searched_everything():
    from perception.exploration.explorer import Explorer

    explorer = Explorer(_room_map(True))
    goal = explorer.next_view((0.0, 0.0))
    # The first pass has nothing left to show: the second begins, with a shorter seen range.
    assert goal is not None and explorer.passes == 2 and not explorer.searched_everything
    assert explorer.map.seen_range_m == pytest.approx(3.0 * explorer.plan.closer)
    assert explorer.map.seen_area_m2() > 30.0 and not explorer.map.seen_this_pass[explorer.map.free].all()  # kept
    explorer.map.seen_this_pass[:] = True
    assert explorer.next_view(goal.world_point) is None and explorer.searched_everything
    assert explorer.report().passes == 2 and explorer.report().views == 2
