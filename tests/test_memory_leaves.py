"""The memory leaves: Recall, MarkStale, Remember (blackboard in, memory out) and GoToPoint
(driving the simulated robot to a world point, around a crate)."""

from __future__ import annotations

import math

import py_trees
import pytest

from behaviours import keys
from behaviours.go_to_point import GoToPoint
from behaviours.recall import MarkStale, Recall
from behaviours.remember import Remember
from perception.memory import SpatialMemory
from perception.text_similarity import LexicalEmbedder
from perception.types import Verdict
from sim.robot import SimRobot
from sim.runner import run_tree
from sim.scenarios import get_scenario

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


def _drive(scenario_name: str, goal, **params):
    scenario = get_scenario(scenario_name)
    with SimRobot(scenario, seed=0) as robot:
        leaf = GoToPoint(robot, **params)
        board = py_trees.blackboard.Client(name="goal")
        board.register_key(key=keys.GOAL_POINT.name, access=py_trees.common.Access.WRITE)

        class WithGoal(py_trees.behaviour.Behaviour):
            def update(self):
                board.set(keys.GOAL_POINT.name, goal, overwrite=True)
                return S.SUCCESS

        root = py_trees.composites.Sequence(name="root", memory=True, children=[WithGoal(name="SetGoal"), leaf])
        result = run_tree(root, robot, time_limit_s=60.0)
        return result, robot.pose(), robot.velocity(), robot


def test_go_to_point_stops_short_facing_the_point_around_a_crate():
    # ball_behind_obstacle: a 1 m x 2 m crate at the origin between the start (-3, 0) and the goal.
    result, pose, velocity, _ = _drive("ball_behind_obstacle", (2.6, 0.3), stop_short_m=1.0, timeout_s=50.0)
    assert result.status == S.SUCCESS, result.trace[-1]
    assert abs(pose.distance_to(2.6, 0.3) - 1.0) < 0.15
    assert abs(math.degrees(pose.bearing_to(2.6, 0.3))) <= 6.5
    assert abs(velocity.vx) < 0.05 and abs(velocity.wz) < 0.1
    assert pose.x > 0.5  # it went round the crate, not through it


def test_go_to_point_gives_up_on_its_timeout_and_stops():
    result, pose, velocity, robot = _drive("ball_far", (3.5, 3.5), timeout_s=2.0)
    assert result.status == S.FAILURE
    assert robot.last_command.vx == 0.0 and robot.last_command.wz == 0.0


def test_go_to_point_without_a_goal_fails_and_bad_parameters_are_refused():
    scenario = get_scenario("ball_far")
    with SimRobot(scenario, seed=0) as robot:
        assert _tick(GoToPoint(robot)) == S.FAILURE
        with pytest.raises(ValueError, match="timeout_s"):
            GoToPoint(robot, timeout_s=0.0)
        with pytest.raises(ValueError, match="stop_short_m"):
            GoToPoint(robot, stop_short_m=-1.0)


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
