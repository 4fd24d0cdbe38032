"""FollowPath: drive through the waypoints of the next view, round what the map knows is in the way.

Why not ``DriveTo``: a straight line to a view behind a crate runs into the crate, and the
obstacle rule's detour then guesses a side. The explorer's path already goes round it, so this
leaf drives to each waypoint in turn (the same ``PointDrive`` as every other driving leaf,
whose obstacle rule still handles what the map has not seen yet), and asks the explorer for
a new way when the map shows the old one blocked. Like a vantage leg, a leg that cannot be
finished counts as arrived: the robot looks from where it got to.
"""

from __future__ import annotations

from typing import Optional

import py_trees

from behaviours import keys
from behaviours.drive_to import PointDrive, PointDriving
from perception.exploration.explorer import Explorer
from perception.exploration.next_view import ViewGoal
from perception.params import require_positive_finite
from perception.types import Twist
from robot_api.robot import Robot

#: Robot seconds between checks that the way ahead is still open on the map.
RECHECK_S = 1.0
#: A view with a point to face (``ViewGoal.face``) has arrived once that point is this near ahead.
FACING_RAD = 0.15


class FollowPath(PointDriving):
    """Drives through ``/next_view``'s waypoints to its pose.

    Blackboard:
        reads ``/next_view``.

    Parameters:
        robot: the robot (odometry pose; depth camera for obstacles).
        explorer: the mission's exploration state (a new way when the old one is blocked).
        arrive_m: a waypoint this near counts as passed; the last one as arrived.
        max_speed: m/s.
        max_yaw_rate: rad/s.
        clearance_m: obstacles nearer than this ahead trigger a detour.
        half_width_m: half the swept corridor.
        min_timeout_s: robot seconds a leg is allowed at least; longer legs get the time of
            their length at a third of ``max_speed`` on top.

    Returns:
        RUNNING while driving (and, at a view with a point to face, while turning to it);
        SUCCESS on arrival, when the time is up, or when the view can no
        longer be reached (look from here); FAILURE without a view.
    """

    def __init__(self, robot: Robot, explorer: Explorer, arrive_m: float = 0.35, max_speed: float = 0.5,
                 max_yaw_rate: float = 1.0, clearance_m: float = 0.55, half_width_m: float = 0.3,
                 min_timeout_s: float = 10.0, name: str = "FollowPath") -> None:
        for label, value in (("arrive_m", arrive_m), ("max_speed", max_speed), ("max_yaw_rate", max_yaw_rate),
                             ("clearance_m", clearance_m), ("half_width_m", half_width_m),
                             ("min_timeout_s", min_timeout_s)):
            require_positive_finite(label, value, name)
        super().__init__(name, robot, PointDrive(robot, 0.0, max_speed, max_yaw_rate, clearance_m, half_width_m))
        self.explorer = explorer
        self.arrive_m = arrive_m
        self.max_speed = max_speed
        self.min_timeout_s = min_timeout_s
        self._waypoints: tuple[tuple[float, float], ...] = ()
        self._next = 0
        self._started = 0.0
        self._checked = 0.0
        self._timeout_s = min_timeout_s
        self._goal: Optional[ViewGoal] = None
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.NEXT_VIEW)

    def initialise(self) -> None:
        super().initialise()
        self._goal = keys.read(self.blackboard, keys.NEXT_VIEW)
        self._waypoints = () if self._goal is None else tuple(self._goal.waypoints)
        self._next = 0
        self._started = self._checked = self.robot.now()
        path_m = 0.0 if self._goal is None else self._goal.path_m
        self._timeout_s = self.min_timeout_s + path_m / (self.max_speed / 3.0)

    def _replan(self, here: tuple[float, float]) -> bool:
        """A new way to the view when the map shows the old one blocked; False: none."""
        assert self._goal is not None
        ahead = self._waypoints[self._next:]
        if self.explorer.way_open(here, ahead):
            return True
        way = self.explorer.path_to(here, self._goal.world_point)
        if way is None:
            return False
        self._waypoints, self._next = way, 0
        return True

    def update(self) -> py_trees.common.Status:
        if self._goal is None or not self._waypoints:
            return self._stop(py_trees.common.Status.FAILURE, "no view to go to")
        pose = self.robot.pose()
        while self._next < len(self._waypoints) - 1 and \
                pose.distance_to(*self._waypoints[self._next]) <= self.arrive_m:
            self._next += 1
        target = self._waypoints[self._next]
        distance = pose.distance_to(*target)
        now = self.robot.now()
        if self._next == len(self._waypoints) - 1 and distance <= self.arrive_m:
            face = self._goal.face
            if face is None or abs(pose.bearing_to(*face)) <= FACING_RAD or now - self._started > self._timeout_s:
                return self._stop(py_trees.common.Status.SUCCESS, "arrived at the view")
            # A view of a candidate: turn to it, so the detector has it in the frame.
            self._out.publish(Twist(0.0, self.drive.wanted(pose, face).wz))
            self.feedback_message = f"arrived; turning to ({face[0]:.1f}, {face[1]:.1f})"
            return py_trees.common.Status.RUNNING
        if now - self._started > self._timeout_s:
            return self._stop(py_trees.common.Status.SUCCESS, f"gave up after {self._timeout_s:.0f} s; looking from here")
        if now - self._checked >= RECHECK_S:
            self._checked = now
            if not self._replan((pose.x, pose.y)):
                return self._stop(py_trees.common.Status.SUCCESS, "the view cannot be reached now; looking from here")
            target = self._waypoints[self._next]
        command, note = self.drive.towards(now, pose, target)
        self._out.publish(command)
        self.feedback_message = note or f"waypoint {self._next + 1}/{len(self._waypoints)}, {distance:.2f} m"
        return py_trees.common.Status.RUNNING
