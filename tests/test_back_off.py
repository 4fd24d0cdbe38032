"""BackOff with the mission's opinions: on until the target is seen from somewhere new.

A candidate first asked about from 1.3 m, then close up, gave a step back of 0.4 m no new
viewpoint: the robot drove in and backed off again three times before it had one.
"""

from __future__ import annotations

import numpy as np
import py_trees

from behaviours import keys
from behaviours.back_off import BackOff
from perception.types import Box, CameraIntrinsics, Observation, Pose2D, Pose3D, TargetTrack
from perception.vlm.opinions import Opinion, OpinionLedger, Viewpoint

S = py_trees.common.Status
K = CameraIntrinsics.from_vertical_fov(320, 240, 60.0)
BALL = (2.0, 0.0, 0.1)


class Backing:
    """A robot on the x axis facing +x; each tick moves it by the last command (10 Hz)."""

    def __init__(self, x: float) -> None:
        self.x, self.t = x, 0.0

    def now(self) -> float:
        return self.t

    def pose(self) -> Pose2D:
        return Pose2D(self.x, 0.0, 0.0)

    def command(self, twist) -> None:
        self.x += 0.1 * twist.vx

    def tick(self) -> None:
        self.t += 0.1


def _publish(robot: Backing) -> None:
    board = py_trees.blackboard.Client(name="perception")
    for key in (keys.TARGET_TRACK, keys.OBSERVATION):
        keys.register(board, key, write=True)
    camera = Pose3D(np.array([robot.x, 0.0, 0.3]), np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]))
    board.set(keys.OBSERVATION.name, Observation(robot.t, camera, K, np.zeros((240, 320, 3), np.uint8), None),
              overwrite=True)
    board.set(keys.TARGET_TRACK.name, TargetTrack(label="sports ball", box=Box(150, 110, 170, 130), stamp=robot.t,
                                                  last_seen=robot.t, hits=5, image_size=(320, 240), track_id=1,
                                                  world_point=BALL), overwrite=True)


def _back_off(leaf: BackOff, robot: Backing) -> float:
    start = robot.x
    leaf.setup()
    for _ in range(200):
        _publish(robot)
        leaf.tick_once()
        if leaf.status != S.RUNNING:
            break
        robot.tick()
    assert leaf.status == S.SUCCESS
    return start - robot.x


def _asked_near_then_close(ledger: OpinionLedger) -> None:
    ledger.add(1, BALL, Opinion(True, 0.9, "", Viewpoint(0.7, 0.0, 20.0, 1.3)))   # 1.3 m
    ledger.add(1, BALL, Opinion(False, 0.9, "", Viewpoint(1.35, 0.0, 40.0, 0.65)))  # close up


def test_with_the_opinions_it_backs_off_until_the_view_is_new():
    ledger = OpinionLedger()
    _asked_near_then_close(ledger)
    robot = Backing(1.35)
    moved = _back_off(BackOff(robot, ledger=ledger), robot)
    range_m = 2.0 - robot.x
    assert range_m >= 1.3 * 1.3 - 0.05 and moved <= 1.2 + 0.05  # 1.3x the 1.3 m view's range
    plain = Backing(1.35)
    assert abs(_back_off(BackOff(plain), plain) - 0.4) < 0.05  # without them, the fixed step


def test_it_stops_at_its_farthest_when_no_view_on_the_line_is_new():
    ledger = OpinionLedger()
    _asked_near_then_close(ledger)
    ledger.add(1, BALL, Opinion(True, 0.9, "", Viewpoint(-1.0, 0.0, 10.0, 3.0)))  # and from 3 m
    robot = Backing(1.35)
    assert abs(_back_off(BackOff(robot, ledger=ledger, max_distance_m=0.9), robot) - 0.9) < 0.05
