"""GoToPoint: drive to a remembered place in the world frame, stop short of it, face it.

Why: memory-first missions go straight to where the object was last verified. A point in
the world (odometry) frame needs no camera: a simple pose controller turns towards it,
drives, slows near it and stops ``stop_short_m`` before it (so the object, if still there,
is in view at a distance the detector and the VLM can judge), then turns to face it.

Static obstacles on the way are avoided with the depth image by the shared rule of
``behaviours.avoidance`` (turn towards the freer side, detour, back up when stuck); the
surroundings of the goal itself are not obstacles. The leg gives up after ``timeout_s``
robot seconds, so an unreachable place never holds a mission.
"""

from __future__ import annotations

import math
from typing import Optional

import py_trees

from behaviours import keys
from behaviours.avoidance import Detour
from behaviours.mux import command_out
from behaviours.robot import Robot
from perception.control import drive_to_point
from perception.types import Twist


class GoToPoint(py_trees.behaviour.Behaviour):
    """Drives to ``stop_short_m`` before ``/goal_point`` and faces it.

    Blackboard:
        reads ``/goal_point``.

    Parameters:
        robot: the robot (odometry pose; depth camera for obstacles).
        stop_short_m: planar distance from the base to the point to stop at.
        timeout_s: robot seconds allowed for the leg.
        max_speed: m/s.
        max_yaw_rate: rad/s.
        facing_rad: the point must be within this bearing on arrival.
        clearance_m: obstacles nearer than this ahead trigger a detour.
        goal_clear_radius_m: depth points this close to the goal are not obstacles.

    Returns:
        RUNNING while driving or turning; SUCCESS when within ``stop_short_m`` (+8 cm) and
        facing the point; FAILURE without a goal point, or when the leg timed out (robot
        stopped).
    """

    def __init__(self, robot: Robot, stop_short_m: float = 1.5, timeout_s: float = 40.0, max_speed: float = 0.5,
                 max_yaw_rate: float = 1.0, facing_rad: float = math.radians(6), clearance_m: float = 0.55,
                 goal_clear_radius_m: float = 0.6, name: str = "GoToPoint") -> None:
        super().__init__(name=name)
        for label, value in (("timeout_s", timeout_s), ("max_speed", max_speed), ("max_yaw_rate", max_yaw_rate),
                             ("facing_rad", facing_rad), ("clearance_m", clearance_m)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"GoToPoint {label} must be a finite number > 0, got {value!r}")
        if not (math.isfinite(stop_short_m) and stop_short_m >= 0.0):
            raise ValueError(f"GoToPoint stop_short_m must be >= 0, got {stop_short_m!r}")
        self.robot = robot
        self._out = command_out(robot)  # the mux's mission input
        self.stop_short_m = stop_short_m
        self.timeout_s = timeout_s
        self.max_speed = max_speed
        self.max_yaw_rate = max_yaw_rate
        self.facing_rad = facing_rad
        self.goal_clear_radius_m = goal_clear_radius_m
        self.detour = Detour(clearance_m=clearance_m, turn_rate=0.6 * max_yaw_rate, detour_speed=0.6 * max_speed)
        self._started = 0.0
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.GOAL_POINT)

    def initialise(self) -> None:
        self._started = self.robot.now()
        self.detour.reset()

    def update(self) -> py_trees.common.Status:
        goal: Optional[tuple[float, float]] = keys.read(self.blackboard, keys.GOAL_POINT)
        if goal is None:
            self._out.publish(Twist.zero())
            self.feedback_message = "no goal point"
            return py_trees.common.Status.FAILURE
        now = self.robot.now()
        if now - self._started > self.timeout_s:
            self._out.publish(Twist.zero())
            self.feedback_message = f"gave up after {self.timeout_s:.0f} s"
            return py_trees.common.Status.FAILURE
        pose = self.robot.pose()
        gx, gy = goal
        distance = pose.distance_to(gx, gy)
        bearing = pose.bearing_to(gx, gy)
        if distance <= self.stop_short_m + 0.08 and abs(bearing) <= self.facing_rad:
            self._out.publish(Twist.zero())
            self.feedback_message = f"arrived {distance:.2f} m from the point"
            return py_trees.common.Status.SUCCESS
        wanted = drive_to_point(pose.x, pose.y, pose.yaw, gx, gy, self.max_speed, self.max_yaw_rate,
                                stop_short_m=self.stop_short_m)
        if distance <= self.stop_short_m + 0.08:
            command, note = Twist(0.0, wanted.wz), ""  # only turning: no obstacle can be hit
        else:
            clearance, side = self.detour.clearance(self.robot, ignore_near=(gx, gy),
                                                    ignore_radius_m=self.goal_clear_radius_m)
            command, note = self.detour.steer(now, clearance, side, wanted, (pose.x, pose.y))
        self._out.publish(command)
        self.feedback_message = note or f"{distance:.1f} m to the point"
        return py_trees.common.Status.RUNNING

    def terminate(self, new_status: py_trees.common.Status) -> None:
        self._out.publish(Twist.zero())
