"""Obstacle avoidance shared by every leaf that drives: turn away while blocked, then detour.

Why one place: driving to a vantage point, servoing on a target and going to a VLM sighting
all meet the same crates and suitcases. The rule is deliberately simple and documented:

    If the depth image shows an obstacle (points 5-60 cm above the floor in the robot's
    corridor) nearer than ``clearance_m``, turn in place towards the side with fewer nearby
    obstacle points until the corridor is clear, then drive straight for ``detour_s`` before
    handing control back. Otherwise the leaf's own command goes through, its forward speed
    capped so the robot stops ``clearance_m`` short of what is ahead.

    The camera cannot see beside the robot's shoulders, so a corner can still pin it. If the
    robot has been told to drive forward for ``stuck_s`` and odometry shows it moved less
    than 3 cm, it backs up for ``backup_s`` (like Nav2's back-up recovery), turns towards the
    freer side for as long, and drives its detour.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from behaviours.robot import Robot
from perception.geometry import corridor_clearance, depth_to_points
from perception.types import Twist


class Detour:
    """The turn-away-then-detour rule, with its small state.

    Args:
        clearance_m: an obstacle nearer than this ahead blocks the way.
        turn_rate: yaw rate while turning away, rad/s.
        detour_speed: forward speed of the detour, m/s.
        detour_s: how long the detour drives, robot seconds.
        half_width_m: half the robot's swept corridor.
    """

    def __init__(self, clearance_m: float = 0.55, turn_rate: float = 0.6, detour_speed: float = 0.25,
                 detour_s: float = 1.5, half_width_m: float = 0.3, stuck_s: float = 2.0,
                 backup_s: float = 1.0) -> None:
        if not (math.isfinite(clearance_m) and clearance_m > 0):
            raise ValueError(f"clearance_m must be > 0, got {clearance_m!r}")
        self.clearance_m = clearance_m
        self.turn_rate = turn_rate
        self.detour_speed = detour_speed
        self.detour_s = detour_s
        self.half_width_m = half_width_m
        self.stuck_s = stuck_s
        self.backup_s = backup_s
        self.reset()

    def reset(self) -> None:
        self._blocked = False
        self._until = -math.inf
        self._backup_until = -math.inf
        self._turn_until = -math.inf
        self._turn_side = 1.0
        self._progress: Optional[tuple[float, float, float]] = None  # (time, x, y) of the last progress
        self.recoveries = 0

    def _stuck(self, now: float, position: Optional[tuple[float, float]], driving: bool) -> bool:
        if position is None or not driving:
            self._progress = None
            return False
        if self._progress is None or math.hypot(position[0] - self._progress[1],
                                                position[1] - self._progress[2]) > 0.03:
            self._progress = (now, position[0], position[1])
            return False
        return now - self._progress[0] > self.stuck_s

    def engaged(self, now: float) -> bool:
        """Whether the rule is steering now (backing up, turning away, or on its detour)."""
        return self._blocked or now < self._until or now < self._backup_until or now < self._turn_until

    def clearance(self, robot: Robot, ignore_near: Optional[tuple[float, float]] = None,
                  ignore_radius_m: float = 0.35) -> tuple[float, float]:
        """Free distance ahead and the freer side, from the robot's current depth image.

        Args:
            robot: the robot (its cached observation is reused).
            ignore_near: a world point whose surroundings are not obstacles (the goal itself).
            ignore_radius_m: radius around ``ignore_near`` that is ignored.
        """
        observation = robot.observe()
        points = depth_to_points(observation.depth, observation.intrinsics, observation.camera_pose)
        if ignore_near is not None and points.size:
            keep = (points[:, 0] - ignore_near[0]) ** 2 + (points[:, 1] - ignore_near[1]) ** 2 > ignore_radius_m ** 2
            points = points[keep] if np.any(keep) else points[:0]
        pose = robot.pose()
        return corridor_clearance(points, pose.x, pose.y, pose.yaw, self.half_width_m)

    def steer(self, now: float, clearance: float, free_side: float, wanted: Twist,
              position: Optional[tuple[float, float]] = None) -> tuple[Twist, str]:
        """The command to send: ``wanted`` unless an obstacle is in the way.

        Args:
            now: robot time.
            clearance: free distance ahead (see :meth:`clearance`).
            free_side: +1 to turn left around the obstacle, -1 right.
            wanted: the leaf's own command.
            position: the robot's odometry ``(x, y)``, for stuck detection (None: off).

        Returns:
            ``(command, note)``; ``note`` is empty when ``wanted`` went through.
        """
        if now < self._backup_until:
            self._turn_side = free_side  # what backing up revealed decides the turn
            return Twist(-0.5 * self.detour_speed, 0.0), "stuck: backing up"
        if self._backup_until > -math.inf:
            self._backup_until = -math.inf
            self._turn_until = now + self.backup_s
        if now < self._turn_until:
            return Twist(0.0, self._turn_side * self.turn_rate), "stuck: turning away"
        if self._turn_until > -math.inf:
            self._turn_until = -math.inf
            self._until = now + self.detour_s
        driving = wanted.vx > 0.05 or (now < self._until and not self._blocked)
        if self._stuck(now, position, driving):
            self.recoveries += 1
            self._progress = None
            self._until = -math.inf
            self._backup_until = now + self.backup_s
            return Twist(-0.5 * self.detour_speed, 0.0), "stuck: backing up"
        if now < self._until:
            if clearance < self.clearance_m:
                self._until = -math.inf  # blocked again mid-detour: turn again
            else:
                return Twist(self.detour_speed, 0.0), "detour around an obstacle"
        if (wanted.vx > 0.0 and clearance < self.clearance_m) or (self._blocked and clearance < self.clearance_m):
            self._blocked = True
            return Twist(0.0, free_side * self.turn_rate), f"obstacle {clearance:.2f} m ahead, turning away"
        if self._blocked:
            self._blocked = False
            self._until = now + self.detour_s
            return Twist(self.detour_speed, 0.0), "detour around an obstacle"
        if math.isfinite(clearance) and wanted.vx > 0.0:
            wanted = Twist(min(wanted.vx, max(0.0, clearance - self.clearance_m)), wanted.wz)
        return wanted, ""
