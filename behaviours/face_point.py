"""FaceSighting and GoToSighting: turn towards, or drive to, where the VLM saw the object.

Why: a VLM answer arrives seconds after its frame; by then a scanning robot has turned
away. The sighting's world point does not move with the robot, so the robot can turn back to
it (and let the fast detector pick the object up), or, without a detector, drive to it.
"""

from __future__ import annotations

import math
from typing import Optional

import py_trees

from behaviours import keys
from behaviours.avoidance import Detour
from behaviours.robot import Robot
from perception.control import drive_to_point
from perception.types import Twist, VlmSighting


class FaceSighting(py_trees.behaviour.Behaviour):
    """Turns in place towards ``/vlm_sighting``'s world point.

    Blackboard:
        reads ``/vlm_sighting``.

    Parameters:
        robot: the robot.
        max_yaw_rate: rad/s.
        tolerance_rad: facing within this counts as done.
        give_up_s: robot seconds spent on one sighting before it is given up (the detector
            did not confirm it: out of its range, or not there any more).

    Returns:
        RUNNING while turning towards or facing it (something above pre-empts once the
        detector confirms the object); FAILURE without a sighting, or for a sighting given up.
    """

    def __init__(self, robot: Robot, max_yaw_rate: float = 0.8, tolerance_rad: float = math.radians(5),
                 give_up_s: float = 6.0, name: str = "FaceSighting") -> None:
        super().__init__(name=name)
        self.robot = robot
        self.max_yaw_rate = max_yaw_rate
        self.tolerance_rad = tolerance_rad
        self.give_up_s = give_up_s
        self._current: Optional[float] = None
        self._since = 0.0
        self._given_up: set[float] = set()
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.VLM_SIGHTING)

    def update(self) -> py_trees.common.Status:
        sighting: Optional[VlmSighting] = keys.read(self.blackboard, keys.VLM_SIGHTING)
        if sighting is None or sighting.world_point is None or sighting.stamp in self._given_up:
            self.robot.command(Twist.zero())
            return py_trees.common.Status.FAILURE
        now = self.robot.now()
        if self._current != sighting.stamp:
            self._current, self._since = sighting.stamp, now
        elif now - self._since > self.give_up_s:
            self._given_up.add(sighting.stamp)
            self.feedback_message = "detector did not confirm the sighting; giving it up"
            self.robot.command(Twist.zero())
            return py_trees.common.Status.FAILURE
        pose = self.robot.pose()
        bearing = pose.bearing_to(sighting.world_point[0], sighting.world_point[1])
        if abs(bearing) <= self.tolerance_rad:
            self.robot.command(Twist.zero())
            self.feedback_message = "facing the sighting"
            return py_trees.common.Status.RUNNING
        wz = max(-self.max_yaw_rate, min(self.max_yaw_rate, 1.5 * bearing))
        self.robot.command(Twist(0.0, wz))
        self.feedback_message = f"turning {math.degrees(bearing):+.0f} deg to the sighting"
        return py_trees.common.Status.RUNNING

    def terminate(self, new_status: py_trees.common.Status) -> None:
        self.robot.command(Twist.zero())


class GoToSighting(py_trees.behaviour.Behaviour):
    """Drives to ``stop_distance_m`` short of ``/vlm_sighting``'s world point, avoiding obstacles.

    Blackboard:
        reads ``/vlm_sighting``.

    Parameters:
        robot: the robot (pose, depth for obstacles).
        stop_distance_m: planar distance from the base to the point to stop at.
        max_speed: m/s.
        max_yaw_rate: rad/s.
        clearance_m: stop this far before an obstacle ahead.
        facing_rad: the point must be within this bearing on arrival.

    Returns:
        RUNNING while driving, SUCCESS on arrival (facing it), FAILURE without a sighting.
    """

    def __init__(self, robot: Robot, stop_distance_m: float = 0.75, max_speed: float = 0.4,
                 max_yaw_rate: float = 1.0, clearance_m: float = 0.45, facing_rad: float = math.radians(8),
                 name: str = "GoToSighting") -> None:
        super().__init__(name=name)
        self.robot = robot
        self.stop_distance_m = stop_distance_m
        self.max_speed = max_speed
        self.max_yaw_rate = max_yaw_rate
        self.detour = Detour(clearance_m=clearance_m, turn_rate=0.6 * max_yaw_rate, detour_speed=0.6 * max_speed)
        self.facing_rad = facing_rad
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.VLM_SIGHTING)

    def update(self) -> py_trees.common.Status:
        sighting: Optional[VlmSighting] = keys.read(self.blackboard, keys.VLM_SIGHTING)
        if sighting is None or sighting.world_point is None:
            self.robot.command(Twist.zero())
            return py_trees.common.Status.FAILURE
        pose = self.robot.pose()
        gx, gy = sighting.world_point[0], sighting.world_point[1]
        distance = pose.distance_to(gx, gy)
        bearing = pose.bearing_to(gx, gy)
        if distance <= self.stop_distance_m + 0.08 and abs(bearing) <= self.facing_rad:
            self.robot.command(Twist.zero())
            self.feedback_message = "arrived at the sighting"
            return py_trees.common.Status.SUCCESS
        # The target itself is not an obstacle: its surroundings are ignored.
        clearance, side = self.detour.clearance(self.robot, ignore_near=(gx, gy), ignore_radius_m=0.5)
        wanted = drive_to_point(pose.x, pose.y, pose.yaw, gx, gy, self.max_speed, self.max_yaw_rate,
                                stop_short_m=self.stop_distance_m)
        command, note = self.detour.steer(self.robot.now(), clearance, side, wanted, (pose.x, pose.y))
        self.robot.command(command)
        self.feedback_message = note or f"{distance:.2f} m to the sighting"
        return py_trees.common.Status.RUNNING

    def terminate(self, new_status: py_trees.common.Status) -> None:
        self.robot.command(Twist.zero())
