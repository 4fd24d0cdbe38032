"""Condition leaves: questions about the target that answer SUCCESS or FAILURE in one tick.

Why separate leaves: conditions are what make a tree reactive. Placed first in a sequence
(or as a selector's higher-priority child) they are re-asked every tick, so a lost target
pre-empts the approach and a reached target ends it.
"""

from __future__ import annotations

import math
from typing import Optional

import py_trees

from behaviours import keys
from behaviours.robot import Robot
from perception.types import TargetTrack


class HaveTarget(py_trees.behaviour.Behaviour):
    """SUCCESS while a confirmed target is tracked.

    Blackboard:
        reads ``/target_track``.

    Parameters:
        min_hits: detections a track needs before it counts (filters one-frame false positives).
    """

    def __init__(self, min_hits: int = 2, name: str = "HaveTarget?") -> None:
        super().__init__(name=name)
        if min_hits < 1:
            raise ValueError(f"HaveTarget min_hits must be >= 1, got {min_hits!r}")
        self.min_hits = min_hits
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.TARGET_TRACK)

    def update(self) -> py_trees.common.Status:
        track: Optional[TargetTrack] = keys.read(self.blackboard, keys.TARGET_TRACK)
        if track is not None and track.hits >= self.min_hits:
            self.feedback_message = f"{track.label} ({track.hits} hits)"
            return py_trees.common.Status.SUCCESS
        self.feedback_message = "no confirmed target"
        return py_trees.common.Status.FAILURE


class TargetClose(py_trees.behaviour.Behaviour):
    """SUCCESS when the robot stands at the stop distance from the target, facing it.

    Blackboard:
        reads ``/target_track`` (its world point, from depth).

    Parameters:
        robot: for its odometry pose and clock.
        stop_distance_m: planar distance from the base to the target's visible surface.
        tolerance_m: how far beyond the stop distance still counts as close.
        max_bearing_rad: how far off the heading the target may be.
        max_age_s: the target must have been seen within this many robot seconds.
    """

    def __init__(self, robot: Robot, stop_distance_m: float = 0.65, tolerance_m: float = 0.08,
                 max_bearing_rad: float = math.radians(8.0), max_age_s: float = 0.5,
                 name: str = "TargetClose?") -> None:
        super().__init__(name=name)
        for label, value in (("stop_distance_m", stop_distance_m), ("tolerance_m", tolerance_m),
                             ("max_bearing_rad", max_bearing_rad), ("max_age_s", max_age_s)):
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"TargetClose {label} must be a finite number > 0, got {value!r}")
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
