"""Obstacle clearance from one pass over a frame's depth, shared by every leaf on that frame."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from perception.geometry import corridor_clearance, depth_to_points
from perception.obstacles import Detour, frame_obstacles
from perception.types import Twist
from sim.robot import SimRobot
from sim.scenarios import get_scenario


def reference_clearance(robot, ignore_near=None, radius=0.35, half_width=0.3):
    """The rule written with the general geometry functions (the definition the fast path must keep)."""
    obs, pose = robot.observe(), robot.pose()
    points = depth_to_points(obs.depth, obs.intrinsics, obs.camera_pose)
    if ignore_near is not None:
        keep = (points[:, 0] - ignore_near[0]) ** 2 + (points[:, 1] - ignore_near[1]) ** 2 > radius ** 2
        points = points[keep] if np.any(keep) else points[:0]
    return corridor_clearance(points, pose.x, pose.y, pose.yaw, half_width)


@pytest.mark.parametrize("scenario", ["ball_behind_obstacle", "ball_behind_robot"])
def test_fast_clearance_equals_the_geometry_definition(scenario):
    detour = Detour(half_width_m=0.3)
    blocked = 0
    with SimRobot(get_scenario(scenario), seed=1) as robot:
        for _ in range(25):
            robot.command(Twist(0.2, 0.7))
            robot.step(0.3)
            pose = robot.pose()
            for ignore in (None, (pose.x + 1.0, pose.y)):
                want = reference_clearance(robot, ignore)
                got = detour.clearance(robot, ignore_near=ignore)
                assert got[1] == want[1]
                assert got[0] == want[0] or abs(got[0] - want[0]) < 1e-9
                blocked += math.isfinite(want[0])
    assert blocked > 0  # some frames do see an obstacle


def test_one_frame_one_back_projection_and_no_render_without_a_new_frame():
    with SimRobot(get_scenario("ball_behind_obstacle"), seed=0) as robot:
        robot.step(0.1)
        observation = robot.observe()
        first = frame_obstacles(observation)
        assert frame_obstacles(robot.observe()) is first  # the same frame: shared, not recomputed
        frames = robot.camera.frames
        Detour().clearance(robot)
        Detour().clearance(robot)
        assert robot.camera.frames == frames == 1  # depth read once for the frame
        robot.step(0.1)
        assert frame_obstacles(robot.observe()) is not first


def test_quantize_detector_rejects_bad_counts():
    proc = subprocess.run([sys.executable, "-m", "treehound", "quantize-detector", "--calibration", "0"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--calibration must be >= 1" in lines[0]
