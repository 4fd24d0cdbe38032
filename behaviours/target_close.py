"""TargetClose: is the tracked target within the stop distance and in front?

Why a condition: re-asked every tick ahead of the servo, it ends the approach the tick the
target is reached.
"""

from __future__ import annotations

import math
from typing import Optional

import py_trees

from behaviours import keys
from perception.params import require_positive_finite
from perception.types import TargetTrack
from robot_api.robot import Robot


class TargetClose(py_trees.behaviour.Behaviour):
    """SUCCESS when the robot stands at the stop distance from the target, facing it.

    Blackboard:
        reads ``/target_track`` (its world point, from depth or, without depth, the ground plane).

    Parameters:
        robot: for its odometry pose and clock.
        stop_distance_m: planar distance from the base to the target's visible surface.
        tolerance_m: how far beyond the stop distance still counts as close.
        max_bearing_rad: how far off the heading the target may be.
        max_age_s: the target must have been seen within this many robot seconds.

    Returns:
        SUCCESS within ``stop_distance_m + tolerance_m`` and ``max_bearing_rad`` of a target
        seen within ``max_age_s``; FAILURE otherwise (no track, no world point, not seen lately).
    """

    def __init__(self, robot: Robot, stop_distance_m: float = 0.65, tolerance_m: float = 0.08,
                 max_bearing_rad: float = math.radians(8.0), max_age_s: float = 0.5,
                 name: str = "TargetClose?") -> None:
        super().__init__(name=name)
        for label, value in (("stop_distance_m", stop_distance_m), ("tolerance_m", tolerance_m),
                             ("max_bearing_rad", max_bearing_rad), ("max_age_s", max_age_s)):
            require_positive_finite(label, value, "TargetClose")
        self.robot = robot
        self.stop_distance_m = stop_distance_m
        self.tolerance_m = tolerance_m
        self.max_bearing_rad = max_bearing_rad
        self.max_age_s = max_age_s
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.TARGET_TRACK)

    def update(self) -> py_trees.common.Status:
        track: Optional[TargetTrack] = keys.read(self.blackboard, keys.TARGET_TRACK)
        if track is None or track.world_point is None:
            self.feedback_message = "no target position"
            return py_trees.common.Status.FAILURE
        if self.robot.now() - track.last_seen > self.max_age_s:
            self.feedback_message = "target not seen recently"
            return py_trees.common.Status.FAILURE
        pose = self.robot.pose()
        x, y, _ = track.world_point
        distance = pose.distance_to(x, y)
        bearing = pose.bearing_to(x, y)
        self.feedback_message = f"{distance:.2f} m, {math.degrees(bearing):+.0f} deg"
        if distance <= self.stop_distance_m + self.tolerance_m and abs(bearing) <= self.max_bearing_rad:
            return py_trees.common.Status.SUCCESS
        return py_trees.common.Status.FAILURE
