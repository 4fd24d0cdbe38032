"""DriveTo: the one leaf that drives to a point in the world frame, stops short, faces it.

Why one leaf: exploring to a vantage point, going to a VLM sighting and going back to a
remembered place are the same job: a point on the blackboard, a pose controller towards it
(``perception.control.drive_to_point``), the shared obstacle rule on the way
(``perception.obstacles.detour_step``, fed by the depth image through
``perception.obstacles``; without depth, a capped forward speed instead), a stop distance,
maybe a final turn to face it, and a robot-clock limit. What differs between them is
parameters, not code, so they are parameters here.

The goal is read every tick from a blackboard key: anything with a ``world_point``
(a ``VlmSighting``, a ``VantageGoal``) or a bare ``(x, y)`` point. A goal that moves (a newer
sighting of the same object) is followed.
"""

from __future__ import annotations

from typing import Any, Optional

import py_trees

from behaviours import keys
from perception.control import drive_to_point
from perception.obstacles import Detour, HeldWatch
from perception.params import require_non_negative, require_positive, require_positive_finite
from perception.types import Pose2D, Twist
from robot_api.mux import command_out
from robot_api.robot import Robot

#: How far beyond the arrival distance (metres) a leg held in place (``perception.obstacles.HeldWatch``)
#: counts as arrived.
BLOCKED_BAND_M = 0.25


def goal_point(value: Any) -> Optional[tuple[float, float]]:
    """The planar goal in a blackboard value: its ``world_point`` if it has one, else the value.

    Args:
        value: ``None``, an object with a ``world_point`` (``None`` or ``(x, y[, z])``), a
            point ``(x, y[, z])``, or a sequence of points (``/verified_points``: the latest).

    Returns:
        ``(x, y)``, or ``None`` when there is no goal.
    """
    if isinstance(value, (tuple, list)) and value and isinstance(value[0], (tuple, list)):
        value = value[-1]
    if value is None or (isinstance(value, (tuple, list)) and not value):
        return None
    point = getattr(value, "world_point", value)
    if point is None:
        return None
    return point[0], point[1]


class PointDrive:
    """One tick of driving towards a point: the pose law, then the obstacle rule.

    Shared by :class:`DriveTo` and the approach of ``ApproachSighting``, so every leaf that
    drives to a point drives the same way. Its state (the obstacle rule's) is reset with
    :meth:`reset` at the start of every run.

    Args:
        robot: the robot (pose; depth camera for obstacles).
        stop_distance_m: planar distance from the base to the point to stop at.
        max_speed: m/s.
        max_yaw_rate: rad/s.
        clearance_m: obstacles nearer than this ahead trigger a detour.
        half_width_m: half the swept corridor.
        goal_clear_radius_m: depth points this close to the goal are not obstacles (the goal
            itself, or what stands on it); ``None``: every point counts.
    """

    def __init__(self, robot: Robot, stop_distance_m: float, max_speed: float, max_yaw_rate: float,
                 clearance_m: float, half_width_m: float = 0.3,
                 goal_clear_radius_m: Optional[float] = None) -> None:
        self.robot = robot
        self.stop_distance_m = stop_distance_m
        self.max_speed = max_speed
        self.max_yaw_rate = max_yaw_rate
        self.goal_clear_radius_m = goal_clear_radius_m
        self.detour = Detour.for_limits(max_speed, max_yaw_rate, clearance_m, half_width_m)

    def reset(self) -> None:
        """Forgets the obstacle rule's state (a new run is not blocked, detouring or stuck)."""
        self.detour.reset()

    def wanted(self, pose: Pose2D, goal: tuple[float, float]) -> Twist:
        """The pose law's command towards ``goal``, before the obstacle rule."""
        return drive_to_point(pose.x, pose.y, pose.yaw, goal[0], goal[1], self.max_speed, self.max_yaw_rate,
                              stop_short_m=self.stop_distance_m)

    def towards(self, now: float, pose: Pose2D, goal: tuple[float, float]) -> tuple[Twist, str]:
        """``(command, note)``: the pose law's command through the obstacle rule."""
        if self.goal_clear_radius_m is None:
            clearance, side = self.detour.clearance(self.robot, pose=pose)
        else:
            clearance, side = self.detour.clearance(self.robot, ignore_near=goal,
                                                    ignore_radius_m=self.goal_clear_radius_m, pose=pose)
        return self.detour.steer(now, clearance, side, self.wanted(pose, goal), (pose.x, pose.y))


class PointDriving(py_trees.behaviour.Behaviour):
    """The base of a leaf that drives to a point through a :class:`PointDrive`.

    What every such leaf shares: it publishes through the mux's mission input, starts each
    run with the obstacle rule's state forgotten, and stops the robot whenever it stops
    running (and when it ends a tick with a result, through :meth:`_stop`).

    Args:
        name: the leaf's name.
        robot: the robot.
        drive: how it drives.
    """

    def __init__(self, name: str, robot: Robot, drive: PointDrive) -> None:
        super().__init__(name=name)
        self.robot = robot
        self._out = command_out(robot)  # the mux's mission input
        self.drive = drive

    def initialise(self) -> None:
        self.drive.reset()

    def _stop(self, status: py_trees.common.Status, note: str) -> py_trees.common.Status:
        self._out.publish(Twist.zero())
        self.feedback_message = note
        return status

    def terminate(self, new_status: py_trees.common.Status) -> None:
        self._out.publish(Twist.zero())


class DriveTo(PointDriving):
    """Drives to ``stop_distance_m`` before the point in ``goal_key``, avoiding obstacles, and faces it.

    Blackboard:
        reads ``goal_key`` (``/goal_point``, ``/vlm_sighting``, ``/verified_points`` or ``/vantage``: see
        :func:`goal_point`).

    Parameters:
        robot: the robot (odometry pose; depth camera for obstacles).
        goal_key: the declared key holding the goal.
        stop_distance_m: planar distance from the base to the point to stop at.
        arrive_tolerance_m: how far beyond ``stop_distance_m`` still counts as arrived.
        facing_rad: the point must be within this bearing on arrival (``None``: any heading).
        max_speed: m/s.
        max_yaw_rate: rad/s.
        clearance_m: obstacles nearer than this ahead trigger a detour.
        half_width_m: half the swept corridor.
        goal_clear_radius_m: depth points this close to the goal are not obstacles (``None``:
            all are).
        timeout_s: robot seconds allowed per run (``None``: no limit).
        on_timeout: the status returned when the time is up (FAILURE, or SUCCESS for "look
            from here").
        turn_in_place_when_close: within the arrival distance but not yet facing, only turn
            (nothing can be hit); False: the turn still goes through the obstacle rule.

    Returns:
        RUNNING while driving or turning; SUCCESS when within ``stop_distance_m +
        arrive_tolerance_m`` (and facing the point, if asked); FAILURE without a goal;
        ``on_timeout`` once ``timeout_s`` has passed. The robot is stopped whenever the leaf
        stops running. Held short of the arrival distance by less than ``BLOCKED_BAND_M``
        with no progress for a while (``perception.obstacles.HeldWatch``: a cup against the
        bumper, the obstacle rule holding it off a wall), it has arrived as close as it gets: SUCCESS.
    """

    def __init__(self, robot: Robot, goal_key: keys.Key = keys.GOAL_POINT, stop_distance_m: float = 0.0,
                 arrive_tolerance_m: float = 0.08, facing_rad: Optional[float] = None, max_speed: float = 0.5,
                 max_yaw_rate: float = 1.0, clearance_m: float = 0.55, half_width_m: float = 0.3,
                 goal_clear_radius_m: Optional[float] = None, timeout_s: Optional[float] = None,
                 on_timeout: py_trees.common.Status = py_trees.common.Status.FAILURE,
                 turn_in_place_when_close: bool = True, name: str = "DriveTo") -> None:
        require_non_negative("stop_distance_m", stop_distance_m, name)
        require_non_negative("arrive_tolerance_m", arrive_tolerance_m, name)
        for label, value in (("max_speed", max_speed), ("max_yaw_rate", max_yaw_rate),
                             ("clearance_m", clearance_m), ("half_width_m", half_width_m)):
            require_positive_finite(label, value, name)
        if facing_rad is not None:
            require_positive_finite("facing_rad", facing_rad, name)
        if goal_clear_radius_m is not None:
            require_non_negative("goal_clear_radius_m", goal_clear_radius_m, name)
        if timeout_s is not None:
            require_positive("timeout_s", timeout_s, name)
        if on_timeout not in (py_trees.common.Status.SUCCESS, py_trees.common.Status.FAILURE):
            raise ValueError(f"{name} on_timeout must be SUCCESS or FAILURE, got {on_timeout!r}")
        super().__init__(name, robot, PointDrive(robot, stop_distance_m, max_speed, max_yaw_rate, clearance_m,
                                                 half_width_m, goal_clear_radius_m))
        self.goal_key = goal_key
        self.stop_distance_m = stop_distance_m
        self.arrive_tolerance_m = arrive_tolerance_m
        self.facing_rad = facing_rad
        self.timeout_s = timeout_s
        self.on_timeout = on_timeout
        self.turn_in_place_when_close = turn_in_place_when_close
        self._started = 0.0
        self._held = HeldWatch()
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, goal_key)

    def initialise(self) -> None:
        super().initialise()
        self._started = self.robot.now()
        self._held.reset()

    def _held_short(self, pose: Pose2D, distance: float, now: float) -> bool:
        """Whether the robot has been held in place while just short of arriving."""
        short = distance - (self.stop_distance_m + self.arrive_tolerance_m)
        return self._held.held(pose.x, pose.y, now, pushing=0.0 < short <= BLOCKED_BAND_M)

    def update(self) -> py_trees.common.Status:
        goal = goal_point(keys.read(self.blackboard, self.goal_key))
        if goal is None:
            return self._stop(py_trees.common.Status.FAILURE, "no goal")
        pose = self.robot.pose()
        distance = pose.distance_to(goal[0], goal[1])
        bearing = pose.bearing_to(goal[0], goal[1])
        close = distance <= self.stop_distance_m + self.arrive_tolerance_m
        if close and (self.facing_rad is None or abs(bearing) <= self.facing_rad):
            return self._stop(py_trees.common.Status.SUCCESS, f"arrived {distance:.2f} m from the goal")
        now = self.robot.now()
        if self.timeout_s is not None and now - self._started > self.timeout_s:
            return self._stop(self.on_timeout, f"gave up after {self.timeout_s:.0f} s")
        if not close and self._held_short(pose, distance, now):
            return self._stop(py_trees.common.Status.SUCCESS, f"as close as it gets: held {distance:.2f} m from the goal")
        if close and self.turn_in_place_when_close:
            command, note = Twist(0.0, self.drive.wanted(pose, goal).wz), ""
        else:
            command, note = self.drive.towards(now, pose, goal)
        self._out.publish(command)
        self.feedback_message = note or f"{distance:.2f} m to the goal"
        return py_trees.common.Status.RUNNING
