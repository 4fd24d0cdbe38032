"""The servo never turns nonsense into motion: the issue's examples, then the property over the
PD law and the ServoToTarget leaf for any pose, box, depth and range.

The rule under test, written out here on its own rather than borrowed from the code: the
command is finite and within the configured limits, and it is zero unless the box has finite
corners, sides of at least one pixel and at most the image's, and its centre in the image,
the box's frame is the one the intrinsics describe, and the range, where one is used, is
finite and positive; in the leaf also unless the pose and the target's world point are finite.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
import py_trees
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from behaviours import keys
from behaviours.servo import ServoToTarget
from perception.control import ServoError, ServoGains, pd_law, servo_error
from perception.types import Box, CameraIntrinsics, Observation, Pose2D, Pose3D, TargetTrack, Twist

K = CameraIntrinsics.from_vertical_fov(320, 240, 60.0)
STOP_M = 0.65
CENTRED = Box.from_center(160, 120, 20, 20)

#: Modest, fixed example counts: the module runs in seconds and the same examples in CI.
PROPERTY = settings(max_examples=300, deadline=None, derandomize=True)


# --------------------------------------------------------------------------- the rule, spelled out

def box_ok(box: Box, width: float = K.width, height: float = K.height) -> bool:
    if not all(math.isfinite(v) for v in (box.x1, box.y1, box.x2, box.y2)):
        return False
    u, v = box.center
    return (1.0 <= box.width <= width and 1.0 <= box.height <= height
            and 0.0 <= u <= width and 0.0 <= v <= height)


def range_ok(range_m: Optional[float]) -> bool:
    return range_m is None or (math.isfinite(range_m) and range_m > 0.0)


def assert_bounded(cmd: Twist, gains: ServoGains) -> None:
    assert math.isfinite(cmd.vx) and math.isfinite(cmd.wz), cmd
    assert abs(cmd.vx) <= gains.max_vx and abs(cmd.wz) <= gains.max_wz, cmd


def assert_servoes(cmd: Twist, box: Box, range_m: Optional[float], gains: ServoGains) -> None:
    """A valid input with no history moves the robot the right way (the rule is not 'always zero')."""
    bearing = -math.atan2(box.center[0] - K.cx, K.fx)
    if abs(bearing) > gains.yaw_deadzone_rad and gains.kp_yaw > 0.0:
        assert math.copysign(1.0, cmd.wz) == math.copysign(1.0, bearing) and cmd.wz != 0.0, (cmd, bearing)
    # (Past ~1e300 m the gain's product overflows, and the clamp stops a non-finite command.)
    if range_m is not None and range_m < 1e6 and abs(bearing) <= gains.yaw_deadzone_rad and gains.kp_range > 0.0:
        if range_m - STOP_M > gains.range_deadzone_m:
            assert cmd.vx > 0.0, cmd
        elif range_m - STOP_M < -gains.range_deadzone_m:
            assert cmd.vx < 0.0, cmd


# --------------------------------------------------------------------------- the examples

def law(box: Box, range_m: Optional[float] = None) -> Twist:
    return pd_law(servo_error(box, K, STOP_M, range_m), None, 0.1, ServoGains())


@pytest.mark.parametrize("range_m", [math.nan, math.inf, -math.inf, -1.0, -1e-9, 0.0])
def test_a_range_that_is_not_positive_and_finite_commands_zero(range_m):
    assert law(CENTRED, range_m) == Twist.zero()
    # ...with history too: the derivative term has nothing to differentiate.
    assert pd_law(servo_error(CENTRED, K, STOP_M, range_m), ServoError(0.0, 1.0), 0.1, ServoGains()) == Twist.zero()


@pytest.mark.parametrize("side", [1e-12, 0.5, 0.999])
def test_a_sub_pixel_box_commands_zero(side):
    error = servo_error(Box.from_center(160, 120, side, side), K, STOP_M)
    assert math.isnan(error.range)  # not 3.6e13 m
    assert pd_law(error, None, 0.1, ServoGains()) == Twist.zero()


@pytest.mark.parametrize("box", [Box.from_center(1e6, 120, 20, 20), Box.from_center(-1.0, 120, 20, 20),
                                 Box.from_center(160, 241.0, 20, 20), Box.from_center(160, 120, 321, 20),
                                 Box.from_center(160, 120, 20, 241)])
def test_a_box_off_the_image_or_larger_than_it_commands_zero(box):
    assert law(box) == Twist.zero()
    assert law(box, 3.0) == Twist.zero()


def test_a_box_measured_in_another_frame_than_the_intrinsics_commands_zero():
    error = servo_error(Box.from_center(60, 120, 20, 20), K, STOP_M, 3.0, image_size=(640, 480))
    assert pd_law(error, None, 0.1, ServoGains()) == Twist.zero()


@pytest.mark.parametrize("camera", [CameraIntrinsics(320, 240, math.nan, 200.0, 160.0, 120.0),
                                    CameraIntrinsics(320, 240, -200.0, 200.0, 160.0, 120.0),
                                    CameraIntrinsics(320, 240, 200.0, 200.0, math.inf, 120.0),
                                    CameraIntrinsics(0, 240, 200.0, 200.0, 160.0, 120.0)])
def test_broken_intrinsics_command_zero(camera):
    assert pd_law(servo_error(Box.from_center(60, 120, 20, 20), camera, STOP_M, 3.0), None, 0.1,
                  ServoGains()) == Twist.zero()


def test_boxes_at_the_edges_of_the_rule_still_servo():
    # A one-pixel box and a box filling the frame are boxes; a target at the border whose box
    # reaches past the frame (centre still inside) is still steered towards.
    assert law(Box.from_center(160, 120, 1.0, 1.0)).vx > 0.0
    assert law(Box(0, 0, 320, 240)).vx < 0.0
    assert law(Box.from_center(2.0, 120, 20, 20), 3.0).wz > 0.0
    assert law(Box.from_center(318.0, 120, 20, 20), 3.0).wz < 0.0


class PoseRobot:
    """A Robot-protocol double: a fixed clock, a settable pose, an empty view, recorded commands."""

    def __init__(self, pose: Pose2D) -> None:
        self._pose = pose
        self.commands: list[Twist] = []

    def now(self) -> float:
        return 0.0

    def pose(self) -> Pose2D:
        return self._pose

    def command(self, twist: Twist) -> None:
        self.commands.append(twist)

    def observe(self) -> Observation:
        # No valid depth: nothing blocks the way, so the leaf's command is the law's.
        return Observation(0.0, Pose3D(np.zeros(3), np.eye(3)), K, np.zeros((240, 320, 3), np.uint8),
                           np.zeros((240, 320), np.float32))


def leaf_command(pose: Pose2D, box: Box, world_point: Optional[tuple[float, float, float]],
                 image_size: tuple[int, int] = (320, 240), gains: Optional[ServoGains] = None) -> Twist:
    """One tick of a fresh ServoToTarget on a blackboard holding one track and one observation."""
    py_trees.blackboard.Blackboard.storage.clear()  # hypothesis runs many examples in one test call
    robot = PoseRobot(pose)
    servo = ServoToTarget(robot, gains=gains, stop_distance_m=STOP_M)
    servo.setup()
    writer = py_trees.blackboard.Client(name="test-writer")
    keys.register(writer, keys.TARGET_TRACK, write=True)
    keys.register(writer, keys.OBSERVATION, write=True)
    writer.set(keys.OBSERVATION.name, robot.observe(), overwrite=True)
    writer.set(keys.TARGET_TRACK.name, TargetTrack(label="sports ball", box=box, stamp=0.0, last_seen=0.0, hits=5,
                                                   image_size=image_size, world_point=world_point), overwrite=True)
    servo.tick_once()
    assert servo.status == py_trees.common.Status.RUNNING
    return robot.commands[-1]


@pytest.mark.parametrize("pose", [Pose2D(math.nan, 0.0, 0.0), Pose2D(math.inf, 0.0, 0.0),
                                  Pose2D(0.0, -math.inf, 0.0), Pose2D(0.0, 0.0, math.nan),
                                  Pose2D(0.0, 0.0, math.inf)])
@pytest.mark.parametrize("world_point", [(3.0, 0.0, 0.1), None])
def test_the_leaf_with_a_non_finite_pose_commands_zero(pose, world_point):
    assert leaf_command(Pose2D(0.0, 0.0, 0.0), CENTRED, world_point).vx > 0.0  # the same track drives...
    assert leaf_command(pose, CENTRED, world_point) == Twist.zero()  # ...but not from a broken pose


@pytest.mark.parametrize("world_point", [(math.nan, 0.0, 0.1), (3.0, math.inf, 0.1), (3.0, 0.0, math.nan)])
def test_the_leaf_with_a_non_finite_world_point_does_not_fall_back_to_the_box_area(world_point):
    assert leaf_command(Pose2D(0.0, 0.0, 0.0), CENTRED, world_point) == Twist.zero()


def test_the_leaf_stops_on_a_broken_pose_and_says_why():
    py_trees.blackboard.Blackboard.storage.clear()
    leaf_command(Pose2D(0.0, 0.0, 0.0), CENTRED, (3.0, 0.0, 0.1))
    robot = PoseRobot(Pose2D(math.nan, 0.0, 0.0))
    servo = ServoToTarget(robot)
    servo.setup()
    servo.tick_once()
    assert robot.commands[-1] == Twist.zero()
    assert "non-finite pose" in servo.feedback_message and servo._previous is None


# --------------------------------------------------------------------------- the property

wild = st.floats(allow_nan=True, allow_infinity=True)  # NaN, +-inf, +-1e308, subnormals, -0.0
side = st.one_of(st.floats(-50.0, 2.0), st.floats(0.0, 400.0), st.sampled_from([1e-12, 0.999, 321.0, 241.0]), wild)
in_image = st.builds(Box.from_center, st.floats(0.0, 320.0), st.floats(0.0, 240.0), st.floats(1.0, 320.0),
                     st.floats(1.0, 240.0))
near_image = st.builds(Box.from_center, st.floats(-100.0, 500.0), st.floats(-100.0, 400.0), side, side)
anything = st.builds(Box, wild, wild, wild, wild)
#: Half the boxes are good ones, so the rule is tested both ways, edges and all.
boxes = st.one_of(in_image, in_image, near_image, anything)
ranges = st.one_of(st.none(), st.floats(0.0, 10.0), st.floats(0.0, 10.0), st.floats(-10.0, 0.0), wild)
gains_set = st.sampled_from([ServoGains(), ServoGains(max_vx=0.1, max_wz=0.3),
                             ServoGains(kp_yaw=100.0, kd_yaw=50.0, kp_range=100.0, kd_range=50.0, max_vx=2.0,
                                        max_wz=4.0, yaw_deadzone_rad=0.0, range_deadzone_m=0.0)])
image_sizes = st.sampled_from([None, (320, 240), (320, 240), (640, 480), (0, 0)])


@PROPERTY
@given(box=boxes, range_m=ranges, image_size=image_sizes, gains=gains_set,
       previous=st.one_of(st.none(), st.builds(ServoError, wild, wild)), dt=st.one_of(wild, st.floats(0.01, 1.0)))
def test_the_law_commands_zero_unless_the_input_is_a_box_in_the_image_with_a_positive_range(
        box, range_m, image_size, gains, previous, dt):
    cmd = pd_law(servo_error(box, K, STOP_M, range_m, image_size=image_size), previous, dt, gains)
    assert_bounded(cmd, gains)
    valid = box_ok(box) and range_ok(range_m) and image_size in (None, (320, 240))
    if not valid:
        assert cmd == Twist.zero(), (box, range_m, image_size, cmd)
    elif previous is None:
        assert_servoes(cmd, box, range_m, gains)


finite_poses = st.builds(Pose2D, st.floats(-10.0, 10.0), st.floats(-10.0, 10.0), st.floats(-4.0, 4.0))
poses = st.one_of(finite_poses, finite_poses, st.builds(Pose2D, wild, wild, wild))
finite_points = st.tuples(st.floats(-10.0, 10.0), st.floats(-10.0, 10.0), st.floats(0.0, 1.0))
world_points = st.one_of(st.none(), finite_points, finite_points, st.tuples(wild, wild, wild))


@settings(PROPERTY, max_examples=200)
@given(pose=poses, box=boxes, world_point=world_points, image_size=st.sampled_from([(320, 240), (640, 480)]),
       gains=gains_set)
def test_the_leaf_commands_zero_unless_pose_point_box_and_range_make_sense(pose, box, world_point, image_size, gains):
    cmd = leaf_command(pose, box, world_point, image_size, gains)
    assert_bounded(cmd, gains)
    pose_ok = all(math.isfinite(v) for v in (pose.x, pose.y, pose.yaw))
    point_ok = world_point is None or all(math.isfinite(v) for v in world_point)
    range_m = None
    if pose_ok and world_point is not None:
        range_m = math.hypot(world_point[0] - pose.x, world_point[1] - pose.y)
    valid = pose_ok and point_ok and box_ok(box) and range_ok(range_m) and image_size == (320, 240)
    if not valid:
        assert cmd == Twist.zero(), (pose, box, world_point, image_size, cmd)
    else:
        assert_servoes(cmd, box, range_m, gains)
