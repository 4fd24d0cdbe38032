"""MoveToVantage: when a scan found nothing, drive to the next place to look from.

Why: an object hidden behind an obstacle, or too far to detect, is found by looking from
elsewhere. The exploration rule is deliberately simple and documented:

    *Go to the nearest vantage point not yet visited.* Vantage points are given by the
    mission (``trees.missions.vantage_ring`` makes a ring of them inside the arena). A point
    counts as visited once the robot has been within ``arrive_radius_m`` of it, or has tried
    for ``leg_timeout_s`` robot seconds. When none is left the search has failed.

On the way the leaf avoids obstacles with the depth image (``behaviours.avoidance``): if
one is nearer than ``clearance_m`` ahead the robot turns towards the freer side and then
drives on a short detour.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import py_trees

from behaviours import keys
from behaviours.avoidance import Detour
from behaviours.mux import command_out
from behaviours.robot import Robot
from perception.control import drive_to_point
from perception.types import Twist


class MoveToVantage(py_trees.behaviour.Behaviour):
    """Drives to the nearest unvisited vantage point.

    Blackboard:
        writes ``/vantage`` and ``/vantages_left``.

    Parameters:
        robot: the robot to drive (its depth camera is read for obstacle avoidance).
        vantage_points: ``(x, y)`` world points to look from.
        arrive_radius_m: how close counts as arrived.
        max_speed: forward speed, m/s.
        max_yaw_rate: rad/s.
        clearance_m: obstacles nearer than this ahead trigger a detour.
        robot_half_width_m: half the swept corridor.
        leg_timeout_s: robot seconds allowed per vantage point.

    Returns:
        RUNNING while driving; SUCCESS on arrival (or when the leg timed out: look from here);
        FAILURE when every vantage point has been visited.
    """

    def __init__(self, robot: Robot, vantage_points: Sequence[tuple[float, float]],
                 arrive_radius_m: float = 0.35, max_speed: float = 0.5, max_yaw_rate: float = 1.0,
                 clearance_m: float = 0.55, robot_half_width_m: float = 0.3, leg_timeout_s: float = 25.0,
                 name: str = "MoveToVantage") -> None:
        super().__init__(name=name)
        for label, value in (("arrive_radius_m", arrive_radius_m), ("max_speed", max_speed),
                             ("max_yaw_rate", max_yaw_rate), ("clearance_m", clearance_m),
                             ("robot_half_width_m", robot_half_width_m), ("leg_timeout_s", leg_timeout_s)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"MoveToVantage {label} must be a finite number > 0, got {value!r}")
        self.robot = robot
        self._out = command_out(robot)  # the mux's mission input
        self.points = [(float(x), float(y)) for x, y in vantage_points]
        self.arrive_radius_m = arrive_radius_m
        self.max_speed = max_speed
        self.max_yaw_rate = max_yaw_rate
        self.clearance_m = clearance_m
        self.robot_half_width_m = robot_half_width_m
        self.leg_timeout_s = leg_timeout_s
        self.visited: set[int] = set()
        self._goal: Optional[int] = None
        self._leg_start = 0.0
        self.detour = Detour(clearance_m=clearance_m, turn_rate=0.6 * max_yaw_rate, detour_speed=0.6 * max_speed,
                             half_width_m=robot_half_width_m)
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.VANTAGE, write=True)
        keys.register(self.blackboard, keys.VANTAGES_LEFT, write=True)

    def setup(self, **kwargs) -> None:
        self.blackboard.set(keys.VANTAGE.name, None, overwrite=True)
        self.blackboard.set(keys.VANTAGES_LEFT.name, len(self.points), overwrite=True)

    def _next_goal(self) -> Optional[int]:
        pose = self.robot.pose()
        left = [i for i in range(len(self.points)) if i not in self.visited]
        if not left:
            return None
        return min(left, key=lambda i: (pose.distance_to(*self.points[i]), i))

    def initialise(self) -> None:
        self._goal = self._next_goal()
        self._leg_start = self.robot.now()
        self.detour.reset()
        self.blackboard.set(keys.VANTAGE.name,
                            None if self._goal is None else (self._goal, self.points[self._goal]), overwrite=True)

    def _arrived(self, goal: int) -> py_trees.common.Status:
        self.visited.add(goal)
        self.blackboard.set(keys.VANTAGES_LEFT.name, len(self.points) - len(self.visited), overwrite=True)
        self._out.publish(Twist.zero())
        return py_trees.common.Status.SUCCESS

    def update(self) -> py_trees.common.Status:
        if self._goal is None:
            self._out.publish(Twist.zero())
            self.feedback_message = "no vantage point left"
            return py_trees.common.Status.FAILURE
        now = self.robot.now()
        pose = self.robot.pose()
        gx, gy = self.points[self._goal]
        distance = pose.distance_to(gx, gy)
        if distance <= self.arrive_radius_m:
            self.feedback_message = f"arrived at vantage {self._goal}"
            return self._arrived(self._goal)
        if now - self._leg_start > self.leg_timeout_s:
            self.feedback_message = f"gave up on vantage {self._goal}, looking from here"
            return self._arrived(self._goal)

        # The robot caches one observation per state, so this shares the detector's frame.
        clearance, free_side = self.detour.clearance(self.robot)
        wanted = drive_to_point(pose.x, pose.y, pose.yaw, gx, gy, self.max_speed, self.max_yaw_rate)
        command, note = self.detour.steer(now, clearance, free_side, wanted, (pose.x, pose.y))
        self.feedback_message = note or f"vantage {self._goal}: {distance:.1f} m"
        self._out.publish(command)
        return py_trees.common.Status.RUNNING

    def terminate(self, new_status: py_trees.common.Status) -> None:
        self._out.publish(Twist.zero())
