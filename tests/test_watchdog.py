"""The servo leaf's watchdog: zero velocity and a derivative reset after 1 s without the target."""

from __future__ import annotations

import py_trees

from behaviours import keys
from behaviours.servo import ServoToTarget
from perception.types import Box, CameraIntrinsics, Observation, Pose2D, Pose3D, TargetTrack, Twist

import numpy as np


class ClockRobot:
    """A minimal Robot-protocol double: a settable clock, a fixed pose, an empty view, recorded commands."""

    def __init__(self) -> None:
        self.t = 0.0
        self.commands: list[Twist] = []

    def now(self) -> float:
        return self.t

    def pose(self) -> Pose2D:
        return Pose2D(0.0, 0.0, 0.0)

    def command(self, twist: Twist) -> None:
        self.commands.append(twist)

    def observe(self) -> Observation:
        # An empty view: no valid depth, so nothing blocks the way.
        return Observation(self.t, Pose3D(np.zeros(3), np.eye(3)), K, np.zeros((240, 320, 3), np.uint8),
                           np.zeros((240, 320), np.float32))


K = CameraIntrinsics.from_vertical_fov(320, 240, 60.0)


def write_track(last_seen: float, stamp: float, u: float = 80.0) -> None:
    writer = py_trees.blackboard.Client(name="test-writer")
    keys.register(writer, keys.TARGET_TRACK, write=True)
    keys.register(writer, keys.OBSERVATION, write=True)
    writer.set(keys.OBSERVATION.name, Observation(stamp, Pose3D(np.zeros(3), np.eye(3)), K, np.zeros((1, 1, 3)),
                                                  np.zeros((1, 1))), overwrite=True)
    writer.set(keys.TARGET_TRACK.name, TargetTrack(label="sports ball", box=Box.from_center(u, 120, 20, 20),
                                                   stamp=stamp, last_seen=last_seen, hits=5, image_size=(320, 240),
                                                   world_point=(3.0, 1.0, 0.1)), overwrite=True)


def test_watchdog_stops_and_resets_after_one_second():
    robot = ClockRobot()
    servo = ServoToTarget(robot, watchdog_s=1.0)
    servo.setup()
    write_track(last_seen=0.0, stamp=0.0)
    servo.tick_once()
    assert robot.commands[-1].wz > 0.0 and robot.commands[-1].vx >= 0.0  # target left: turn left

    robot.t = 0.9  # within the watchdog: the last command is held (coasting track)
    servo.tick_once()
    assert not robot.commands[-1].is_zero()

    robot.t = 1.2  # target unseen for more than 1 s
    servo.tick_once()
    assert robot.commands[-1].is_zero()
    assert servo._previous is None  # derivative history dropped
    assert "watchdog" in servo.feedback_message
    assert servo.status == py_trees.common.Status.RUNNING


def test_no_derivative_kick_after_reacquire():
    robot = ClockRobot()
    gains_servo = ServoToTarget(robot, watchdog_s=1.0)
    gains_servo.setup()
    write_track(last_seen=0.0, stamp=0.0, u=160.0)  # centred
    gains_servo.tick_once()
    robot.t = 2.0
    gains_servo.tick_once()  # watchdog trips
    write_track(last_seen=2.1, stamp=2.1, u=80.0)  # reacquired well to the left
    robot.t = 2.1
    gains_servo.tick_once()
    reacquired = robot.commands[-1]
    # Same box from a fresh servo (no history) gives the same command: no stale derivative.
    fresh_robot = ClockRobot()
    fresh = ServoToTarget(fresh_robot, watchdog_s=1.0)
    fresh.setup()
    fresh_robot.t = 2.1
    fresh.tick_once()
    assert reacquired == fresh_robot.commands[-1]


def test_terminate_commands_zero():
    robot = ClockRobot()
    servo = ServoToTarget(robot)
    servo.setup()
    write_track(last_seen=0.0, stamp=0.0)
    servo.tick_once()
    servo.stop(py_trees.common.Status.INVALID)
    assert robot.commands[-1].is_zero()
