"""DriveTo, the one leaf that drives to a point: goal from the blackboard, stop short, face it,
detour round crates, give up on time; and the vantage bookkeeping around it."""

from __future__ import annotations

import math

import py_trees
import pytest

from behaviours import keys
from behaviours.drive_to import DriveTo, goal_point
from behaviours.vantage import NextVantage, VantageBook, VantageGoal, VantageVisited
from perception.control import drive_to_point
from perception.obstacles import DetourState
from perception.types import Pose2D, Twist, VlmSighting
from sim.robot import SimRobot
from sim.scenarios import get_scenario
from trees.driver import run_tree

S = py_trees.common.Status


def _writer(key: keys.Key):
    board = py_trees.blackboard.Client(name=f"test-{key.name}")
    board.register_key(key=key.name, access=py_trees.common.Access.WRITE)
    return board


def _go_to_point(robot, **params) -> DriveTo:
    """DriveTo as the memory mission builds it (trees.memory.go_there)."""
    settings = dict(stop_distance_m=1.5, facing_rad=math.radians(6), goal_clear_radius_m=0.6, timeout_s=40.0)
    settings.update(params)
    return DriveTo(robot, keys.GOAL_POINT, name="GoToPoint", **settings)


def _drive(scenario_name: str, goal, **params):
    with SimRobot(get_scenario(scenario_name), seed=0) as robot:
        leaf = _go_to_point(robot, **params)
        board = _writer(keys.GOAL_POINT)

        class WithGoal(py_trees.behaviour.Behaviour):
            def update(self):
                board.set(keys.GOAL_POINT.name, goal, overwrite=True)
                return S.SUCCESS

        root = py_trees.composites.Sequence(name="root", memory=True, children=[WithGoal(name="SetGoal"), leaf])
        result = run_tree(root, robot, time_limit_s=60.0)
        return result, robot.pose(), robot.velocity(), robot


def test_stops_short_facing_the_point_around_a_crate():
    # ball_behind_obstacle: a 1 m x 2 m crate at the origin between the start (-3, 0) and the goal.
    result, pose, velocity, _ = _drive("ball_behind_obstacle", (2.6, 0.3), stop_distance_m=1.0, timeout_s=50.0)
    assert result.status == S.SUCCESS, result.trace[-1]
    assert 1.0 - 0.02 <= pose.distance_to(2.6, 0.3) <= 1.0 + 0.08
    assert abs(math.degrees(pose.bearing_to(2.6, 0.3))) <= 6.0
    assert abs(velocity.vx) < 0.05 and abs(velocity.wz) < 0.1
    assert pose.x > 0.5  # it went round the crate, not through it


def test_gives_up_on_its_timeout_and_stops():
    result, _, _, robot = _drive("ball_far", (3.5, 3.5), timeout_s=2.0)
    assert result.status == S.FAILURE
    assert robot.last_command.is_zero()


class FlatRobot:
    """A robot double: a pose, a clock and a command log (no camera: clearance is scripted)."""

    def __init__(self) -> None:
        self.t = 0.0
        self.at = Pose2D(0.0, 0.0, 0.0)
        self.commands: list[Twist] = []

    def now(self) -> float:
        return self.t

    def pose(self) -> Pose2D:
        return self.at

    def observe(self):  # pragma: no cover - clearance is scripted in these tests
        raise AssertionError("no camera here")

    def command(self, twist: Twist) -> None:
        self.commands.append(twist)


def _scripted(leaf: DriveTo, clearance: list[float]) -> None:
    leaf.drive.detour.clearance = lambda robot, **kwargs: (clearance[0], 1.0)


def _tick(leaf) -> S:
    leaf.tick_once()
    return leaf.status


def test_a_new_run_forgets_the_last_runs_obstacle():
    # Regression: the sighting leg kept its detour state between runs, so a run that began
    # with the way clear still "detoured" blindly, straight ahead, for the old obstacle.
    robot = FlatRobot()
    board = _writer(keys.VLM_SIGHTING)
    board.set(keys.VLM_SIGHTING.name, VlmSighting(description="red ball", box=None, stamp=0.0, world_point=(3.0, 0.5, 0.1)), overwrite=True)
    leaf = DriveTo(robot, keys.VLM_SIGHTING, stop_distance_m=0.75, facing_rad=math.radians(8), max_speed=0.4,
                   clearance_m=0.45, goal_clear_radius_m=0.5, turn_in_place_when_close=False, name="GoToSighting")
    clearance = [0.2]
    _scripted(leaf, clearance)
    assert _tick(leaf) == S.RUNNING and "turning away" in leaf.feedback_message
    assert leaf.drive.detour.engaged(robot.now())
    leaf.stop(S.INVALID)  # pre-empted: something above took over
    robot.t, clearance[0] = 5.0, math.inf  # later, the way is clear
    assert _tick(leaf) == S.RUNNING
    assert leaf.drive.detour.state == DetourState(progress=(5.0, 0.0, 0.0))
    assert robot.commands[-1] == drive_to_point(0.0, 0.0, 0.0, 3.0, 0.5, 0.4, 1.0, stop_short_m=0.75)
    assert "detour" not in leaf.feedback_message


def test_arrival_needs_the_facing_only_when_asked():
    robot = FlatRobot()
    robot.at = Pose2D(0.0, 0.0, math.pi / 2)  # 1 m from the goal, looking away from it
    board = _writer(keys.GOAL_POINT)
    board.set(keys.GOAL_POINT.name, (1.0, 0.0), overwrite=True)
    facing = _go_to_point(robot, stop_distance_m=1.0)
    _scripted(facing, [math.inf])
    assert _tick(facing) == S.RUNNING and robot.commands[-1].vx == 0.0 and robot.commands[-1].wz < 0.0
    anyway = DriveTo(robot, keys.GOAL_POINT, stop_distance_m=1.0)
    assert _tick(anyway) == S.SUCCESS and robot.commands[-1].is_zero()


def test_timeout_status_is_a_parameter():
    robot = FlatRobot()
    _writer(keys.GOAL_POINT).set(keys.GOAL_POINT.name, (5.0, 0.0), overwrite=True)
    leaf = DriveTo(robot, keys.GOAL_POINT, timeout_s=1.0, on_timeout=S.SUCCESS)
    _scripted(leaf, [math.inf])
    assert _tick(leaf) == S.RUNNING
    robot.t = 1.5
    assert _tick(leaf) == S.SUCCESS and robot.commands[-1].is_zero()


def test_without_a_goal_it_fails_stopped_and_bad_parameters_are_refused():
    robot = FlatRobot()
    _writer(keys.GOAL_POINT).set(keys.GOAL_POINT.name, None, overwrite=True)
    assert _tick(DriveTo(robot, keys.GOAL_POINT)) == S.FAILURE and robot.commands[-1].is_zero()
    with pytest.raises(ValueError, match=r"^DriveTo timeout_s must be > 0, got 0.0"):
        DriveTo(robot, timeout_s=0.0)
    with pytest.raises(ValueError, match="stop_distance_m must be >= 0"):
        DriveTo(robot, stop_distance_m=-1.0)
    with pytest.raises(ValueError, match="max_speed must be finite and > 0"):
        DriveTo(robot, max_speed=math.nan)
    with pytest.raises(ValueError, match="on_timeout"):
        DriveTo(robot, on_timeout=S.RUNNING)


def test_goal_point_reads_sightings_vantages_and_points():
    assert goal_point(None) is None
    assert goal_point((1.0, 2.0)) == (1.0, 2.0)
    assert goal_point(VantageGoal(3, (4.0, 5.0))) == (4.0, 5.0)
    assert goal_point(VlmSighting(description="red ball", box=None, stamp=0.0, world_point=(1.0, -1.0, 0.2))) == (1.0, -1.0)
    assert goal_point(VlmSighting(description="red ball", box=None, stamp=0.0, world_point=None)) is None


def test_vantage_book_picks_the_nearest_unvisited_and_counts_down():
    robot = FlatRobot()
    book = VantageBook([(2.0, 0.0), (1.0, 0.0), (-1.0, 0.0)])
    pick, visited = NextVantage(robot, book), VantageVisited(book)
    for leaf in (pick, visited):
        leaf.setup()
    board = py_trees.blackboard.Client(name="reader")
    for key in (keys.VANTAGE, keys.VANTAGES_LEFT):
        board.register_key(key=key.name, access=py_trees.common.Access.READ)
    assert board.get(keys.VANTAGES_LEFT.name) == 3
    order = []
    for _ in range(3):
        assert _tick(pick) == S.SUCCESS
        order.append(board.get(keys.VANTAGE.name).index)
        assert _tick(visited) == S.SUCCESS
    assert order == [1, 2, 0]  # nearest first; ties go to the lower index (1 and -1 m: index 1)
    assert board.get(keys.VANTAGES_LEFT.name) == 0
    assert _tick(pick) == S.SUCCESS and board.get(keys.VANTAGE.name) is None
    assert _tick(visited) == S.FAILURE
