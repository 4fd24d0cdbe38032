"""Box -> world geometry, checked against the simulator's ground truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from perception.geometry import (box_bearing, box_depth, box_to_world, camera_to_pixel, corridor_clearance,
                                 depth_to_points, pixel_to_camera, world_to_camera)
from perception.types import Box, CameraIntrinsics
from sim.robot import SimRobot
from sim.scenarios import get_scenario
from sim.truth_detector import GroundTruthDetector


def test_pixel_roundtrip():
    k = CameraIntrinsics.from_vertical_fov(320, 240, 60.0)
    point = pixel_to_camera(40.0, 200.0, 2.5, k)
    u, v = camera_to_pixel(point, k)
    assert (u, v) == pytest.approx((40.0, 200.0))
    assert camera_to_pixel(np.array([0.0, 0.0, -1.0]), k) is None


def test_bearing_sign():
    k = CameraIntrinsics.from_vertical_fov(320, 240, 60.0)
    assert box_bearing(Box.from_center(50, 120, 10, 10), k) > 0.0
    assert box_bearing(Box.from_center(300, 120, 10, 10), k) < 0.0


def test_box_depth_ignores_invalid_pixels():
    depth = np.full((10, 10), np.nan, dtype=np.float32)
    assert box_depth(depth, Box(0, 0, 10, 10)) is None
    depth[4:6, 4:6] = 2.0
    assert box_depth(depth, Box(0, 0, 10, 10)) == pytest.approx(2.0)


@pytest.mark.parametrize("scenario", ["ball_in_view", "ball_far"])
def test_box_to_world_matches_ground_truth(scenario):
    with SimRobot(get_scenario(scenario), seed=1) as robot:
        detector = GroundTruthDetector(robot, miss_rate=0.0, box_noise_px=0.0)
        observation = robot.observe()
        ball = [d for d in detector.detect_observation(observation) if d.object_id == "ball"]
        assert ball, "the ball must be in view at the start of this scenario"
        point = box_to_world(ball[0].box, observation.depth, observation.intrinsics, observation.camera_pose)
        truth = robot.object_position("ball")
        radius = 0.11
        # The back-projected point lies on the visible surface: one radius from the centre.
        assert np.linalg.norm(point - truth) == pytest.approx(radius, abs=0.06)
        # And the camera projects the true centre inside the detected box.
        u, v = camera_to_pixel(world_to_camera(truth, observation.camera_pose), observation.intrinsics)
        box = ball[0].box
        assert box.x1 <= u <= box.x2 and box.y1 <= v <= box.y2


def test_corridor_clearance_sees_the_crate():
    with SimRobot(get_scenario("ball_behind_obstacle"), seed=0) as robot:
        observation = robot.observe()
        pose = robot.pose()
        points = depth_to_points(observation.depth, observation.intrinsics, observation.camera_pose)
        clearance, _ = corridor_clearance(points, pose.x, pose.y, pose.yaw, 0.3)
        # The crate's near face is at x = -0.5, the robot at x = -3.0.
        assert clearance == pytest.approx(2.5, abs=0.1)


def test_corridor_clearance_open_floor_is_clear():
    points = np.array([[1.0, 0.0, 0.0], [2.0, 0.1, 0.01]])  # floor points only
    assert corridor_clearance(points, 0.0, 0.0, 0.0, 0.3)[0] == math.inf
