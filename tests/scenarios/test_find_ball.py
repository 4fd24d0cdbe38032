"""Scenario tests of the find_object mission with the ground-truth detector: what the robot did."""

from __future__ import annotations

from typing import Optional

import pytest

from sim.episode import run_episode

SUCCESS_SCENARIOS = ["ball_in_view", "ball_behind_robot", "ball_far", "ball_behind_obstacle"]

_cache: dict[tuple, object] = {}

#: Where the approach stops, base to ball centre: 0.65 m to the ball's surface (the servo's
#: stop distance) plus its 0.11 m radius, and up to TargetClose's 0.08 m tolerance beyond.
#: The servo stops within that band and within a degree of facing the ball on every named
#: scenario (0.82 m, under 0.8 deg); the bounds leave 2 cm and 2 deg of margin, far inside
#: the scenario's 1 m success radius.
STOP_M = (0.65 + 0.11 - 0.02, 0.65 + 0.11 + 0.08 + 0.02)
MAX_BEARING_DEG = 3.0


def assert_stopped_where_the_servo_stops(summary: dict) -> None:
    low, high = STOP_M
    assert low <= summary["final_distance_m"] <= high, summary
    assert abs(summary["final_bearing_deg"]) <= MAX_BEARING_DEG, summary


def episode(name: str, seed: int = 0, detector: str = "truth", args: Optional[dict] = None):
    key = (name, seed, detector, tuple(sorted((args or {}).items())))
    if key not in _cache:
        _cache[key] = run_episode(name, seed=seed, detector=detector, args=args)
    return _cache[key]


@pytest.mark.parametrize("detector", ["truth", "yolo"])
@pytest.mark.parametrize("name", SUCCESS_SCENARIOS)
def test_reaches_and_faces_the_ball(name, detector):
    ep = episode(name, detector=detector)
    s = ep.summary
    assert s["outcome"] == "success", s
    assert_stopped_where_the_servo_stops(s)
    assert s["stopped"], "the robot must stand still at the end"


def test_ball_far_starts_at_least_six_metres_away():
    ep = episode("ball_far")
    x, y, _ = ep.scenario.robot
    ball = ep.scenario.object("ball")
    assert ((ball.x - x) ** 2 + (ball.y - y) ** 2) ** 0.5 >= 6.0


def test_ball_behind_obstacle_is_hidden_from_every_start_heading():
    import math

    from sim.robot import SimRobot
    from sim.scenarios import get_scenario
    from sim.truth_detector import GroundTruthDetector

    scenario = get_scenario("ball_behind_obstacle")
    with SimRobot(scenario) as robot:
        detector = GroundTruthDetector(robot, miss_rate=0.0)
        x, y, _ = scenario.robot
        for heading in range(0, 360, 20):
            robot.teleport(x, y, math.radians(heading))
            seen = [d.object_id for d in detector.detect_observation(robot.observe())]
            assert "ball" not in seen, f"ball visible from the start at heading {heading}"


@pytest.mark.parametrize("search, leg_name", [("explore", "FollowPath"), ("vantage", "DriveToVantage")])
def test_ball_behind_obstacle_is_found_from_another_view(search, leg_name):
    ep = episode("ball_behind_obstacle", args={"search": search})
    assert ep.summary["outcome"] == "success"
    path = [tuple(float(v) for v in line.split()[-3:-1]) for line in ep.result.trace[1:]]
    start = path[0]
    far_from_start = max(((x - start[0]) ** 2 + (y - start[1]) ** 2) ** 0.5 for x, y in path)
    assert far_from_start > 1.5, "the robot must have moved to another place to look from"
    # It got there by the search's leg (to the next view, or the vantage point): that leaf was
    # RUNNING on some tick, and it ended.
    leg = [node.name for node in ep.root.iterate()].index(leg_name)
    statuses = [line.split(" ")[2] for line in ep.result.trace[1:]]
    assert any(s[leg] == "R" for s in statuses), "the leg never ran"
    assert any(s[leg] == "S" for s in statuses), "the leg never ended"


@pytest.mark.parametrize("detector", ["truth", "yolo"])
def test_no_ball_fails_with_robot_stopped(detector):
    ep = episode("no_ball", detector=detector)
    s = ep.summary
    assert s["outcome"] in ("failure", "timeout"), s
    assert s["outcome"] != "false_success"
    assert s["stopped"]
    assert ep.robot.last_command.is_zero()


def test_same_seed_same_trace():
    first = run_episode("ball_behind_robot", seed=7, detector="truth")
    second = run_episode("ball_behind_robot", seed=7, detector="truth")
    assert first.summary["trace_sha256"] == second.summary["trace_sha256"]
    assert first.result.trace == second.result.trace


def test_same_seed_same_trace_with_yolo():
    first = run_episode("ball_in_view", seed=3, detector="yolo")
    second = run_episode("ball_in_view", seed=3, detector="yolo")
    assert first.result.trace == second.result.trace


def test_different_seed_different_trace():
    assert (run_episode("ball_in_view", seed=1, detector="truth").summary["trace_sha256"]
            != run_episode("ball_in_view", seed=2, detector="truth").summary["trace_sha256"])
