"""Driving leaves for VLM sightings and second opinions: face, approach, go to, back off.

Why: a VLM answer arrives seconds after its frame; by then a scanning robot has turned
away. The sighting's world point does not move with the robot, so the robot can turn back to
it (``FaceSighting``), or, without a detector, drive to it (``GoToSighting``). When the VLM
sights the object and the detector sees nothing there (a far, small object is the usual
case), turning to face it and waiting changes nothing: ``ApproachSighting`` drives towards
it, stopping short, until the detector can judge it, and records a place that turns out
empty as rejected. ``BackOff`` steps back so the VLM's next opinion comes from another
viewpoint (a temperature-0 model asked again from the same place says the same thing).
"""

from __future__ import annotations

import math
from typing import Optional

import py_trees

from behaviours import keys
from behaviours.avoidance import Detour
from behaviours.mux import command_out
from behaviours.robot import Robot
from behaviours.select_target import near_any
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
        self._out = command_out(robot)  # the mux's mission input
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
            self._out.publish(Twist.zero())
            return py_trees.common.Status.FAILURE
        now = self.robot.now()
        if self._current != sighting.stamp:
            self._current, self._since = sighting.stamp, now
        elif now - self._since > self.give_up_s:
            self._given_up.add(sighting.stamp)
            self.feedback_message = "detector did not confirm the sighting; giving it up"
            self._out.publish(Twist.zero())
            return py_trees.common.Status.FAILURE
        pose = self.robot.pose()
        bearing = pose.bearing_to(sighting.world_point[0], sighting.world_point[1])
        if abs(bearing) <= self.tolerance_rad:
            self._out.publish(Twist.zero())
            self.feedback_message = "facing the sighting"
            return py_trees.common.Status.RUNNING
        wz = max(-self.max_yaw_rate, min(self.max_yaw_rate, 1.5 * bearing))
        self._out.publish(Twist(0.0, wz))
        self.feedback_message = f"turning {math.degrees(bearing):+.0f} deg to the sighting"
        return py_trees.common.Status.RUNNING

    def terminate(self, new_status: py_trees.common.Status) -> None:
        self._out.publish(Twist.zero())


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
        self._out = command_out(robot)  # the mux's mission input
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
            self._out.publish(Twist.zero())
            return py_trees.common.Status.FAILURE
        pose = self.robot.pose()
        gx, gy = sighting.world_point[0], sighting.world_point[1]
        distance = pose.distance_to(gx, gy)
        bearing = pose.bearing_to(gx, gy)
        if distance <= self.stop_distance_m + 0.08 and abs(bearing) <= self.facing_rad:
            self._out.publish(Twist.zero())
            self.feedback_message = "arrived at the sighting"
            return py_trees.common.Status.SUCCESS
        # The target itself is not an obstacle: its surroundings are ignored.
        clearance, side = self.detour.clearance(self.robot, ignore_near=(gx, gy), ignore_radius_m=0.5)
        wanted = drive_to_point(pose.x, pose.y, pose.yaw, gx, gy, self.max_speed, self.max_yaw_rate,
                                stop_short_m=self.stop_distance_m)
        command, note = self.detour.steer(self.robot.now(), clearance, side, wanted, (pose.x, pose.y))
        self._out.publish(command)
        self.feedback_message = note or f"{distance:.2f} m to the sighting"
        return py_trees.common.Status.RUNNING

    def terminate(self, new_status: py_trees.common.Status) -> None:
        self._out.publish(Twist.zero())


class ApproachSighting(py_trees.behaviour.Behaviour):
    """Drives towards ``/vlm_sighting`` until the detector can judge it; rejects an empty place.

    Used where the detector has not confirmed a VLM sighting (something above pre-empts this
    leaf as soon as a target is selected). It drives to ``stop_distance_m`` short of the
    sighting (avoiding obstacles, following newer sightings of the same place), then looks
    for ``look_s``: if neither the detector (a target would have pre-empted it) nor the VLM
    (a sighting of the place from a frame taken after arrival) sees anything there, the place
    is empty and goes on ``/rejected_points``; if only the VLM still sees it, it looks twice
    as long before rejecting it (the detector, close up, is the judge of what can be
    approached).

    Blackboard:
        reads ``/vlm_sighting``, ``/rejected_points``; writes ``/rejected_points``.

    Parameters:
        robot: the robot (pose, depth for obstacles).
        stop_distance_m: planar distance from the base to the sighting to stop at.
        max_speed: m/s (reduced: the sighting's world point is only as good as its box).
        max_yaw_rate: rad/s.
        look_s: robot seconds to look from the stop before judging the place empty.
        give_up_s: robot seconds spent on one place before giving it up unjudged (blocked).
        same_place_m: a newer sighting within this of the current one is the same place.
        clearance_m: stop this far before an obstacle ahead.

    Returns:
        RUNNING while driving or looking; FAILURE without a sighting, for a sighting at a
        rejected place, once the place is rejected, or given up.
    """

    def __init__(self, robot: Robot, stop_distance_m: float = 1.5, max_speed: float = 0.3,
                 max_yaw_rate: float = 1.0, look_s: float = 7.0, give_up_s: float = 45.0,
                 same_place_m: float = 0.8, clearance_m: float = 0.45, name: str = "ApproachSighting") -> None:
        super().__init__(name=name)
        self.robot = robot
        self._out = command_out(robot)  # the mux's mission input
        self.stop_distance_m = stop_distance_m
        self.max_speed = max_speed
        self.max_yaw_rate = max_yaw_rate
        self.look_s = look_s
        self.give_up_s = give_up_s
        self.same_place_m = same_place_m
        self.detour = Detour(clearance_m=clearance_m, turn_rate=0.6 * max_yaw_rate, detour_speed=0.6 * max_speed)
        self._place: Optional[tuple[float, float, float]] = None
        self._since = 0.0
        self._arrived_at: Optional[float] = None
        self._given_up: list[tuple[float, float, float]] = []
        self.rejected_places: list[tuple[float, float, float]] = []
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.VLM_SIGHTING)
        keys.register(self.blackboard, keys.REJECTED_POINTS, write=True)

    def _stop(self, status: py_trees.common.Status, note: str) -> py_trees.common.Status:
        self._out.publish(Twist.zero())
        self.feedback_message = note
        return status

    def update(self) -> py_trees.common.Status:
        sighting: Optional[VlmSighting] = keys.read(self.blackboard, keys.VLM_SIGHTING)
        rejected = keys.read(self.blackboard, keys.REJECTED_POINTS, ())
        if sighting is None or sighting.world_point is None:
            return self._stop(py_trees.common.Status.FAILURE, "no sighting")
        point = sighting.world_point
        if near_any(point, rejected, 0.5) or near_any(point, self._given_up, self.same_place_m):
            return self._stop(py_trees.common.Status.FAILURE, "sighting at a place already judged")
        now = self.robot.now()
        if self._place is None or not near_any(point, [self._place], self.same_place_m):
            self._since, self._arrived_at = now, None
        self._place = point
        if now - self._since > self.give_up_s:
            self._given_up.append(point)
            return self._stop(py_trees.common.Status.FAILURE, "could not reach the sighting; giving it up")
        pose = self.robot.pose()
        gx, gy = point[0], point[1]
        distance = pose.distance_to(gx, gy)
        if self._arrived_at is None and distance <= self.stop_distance_m + 0.1 and \
                abs(pose.bearing_to(gx, gy)) <= math.radians(10):
            self._arrived_at = now
        if self._arrived_at is not None:
            seen_since = sighting.stamp >= self._arrived_at
            looked = now - self._arrived_at
            if looked >= (2.0 if seen_since else 1.0) * self.look_s:
                self.blackboard.set(keys.REJECTED_POINTS.name, tuple(rejected) + (point,), overwrite=True)
                self.rejected_places.append(point)
                return self._stop(py_trees.common.Status.FAILURE,
                                  "nothing the detector can judge at the sighting: place rejected")
            bearing = pose.bearing_to(gx, gy)
            wz = max(-self.max_yaw_rate, min(self.max_yaw_rate, 1.5 * bearing))
            self._out.publish(Twist(0.0, wz if abs(bearing) > math.radians(3) else 0.0))
            self.feedback_message = f"looking at the sighting ({looked:.1f} s)"
            return py_trees.common.Status.RUNNING
        clearance, side = self.detour.clearance(self.robot, ignore_near=(gx, gy), ignore_radius_m=0.5)
        wanted = drive_to_point(pose.x, pose.y, pose.yaw, gx, gy, self.max_speed, self.max_yaw_rate,
                                stop_short_m=self.stop_distance_m)
        command, note = self.detour.steer(now, clearance, side, wanted, (pose.x, pose.y))
        self._out.publish(command)
        self.feedback_message = note or f"{distance:.2f} m to the sighting; approaching until the detector can judge it"
        return py_trees.common.Status.RUNNING

    def terminate(self, new_status: py_trees.common.Status) -> None:
        self._out.publish(Twist.zero())


class BackOff(py_trees.behaviour.Behaviour):
    """Drives straight back a little, so the next look at the target is from another viewpoint.

    Each use backs off a little farther than the last (the same spot twice would give the
    same view again).

    Parameters:
        robot: the robot.
        distance_m: how far to back off the first time.
        step_m: how much farther each later time.
        speed: m/s backwards.
        timeout_s: robot seconds before it stops anyway (something behind).

    Returns:
        RUNNING while backing off; SUCCESS once ``distance_m`` is covered or on the timeout.
    """

    def __init__(self, robot: Robot, distance_m: float = 0.4, step_m: float = 0.15, speed: float = 0.2,
                 timeout_s: float = 5.0, name: str = "BackOff") -> None:
        super().__init__(name=name)
        if not (distance_m > 0 and speed > 0):
            raise ValueError("BackOff needs distance_m > 0 and speed > 0")
        self.robot = robot
        self._out = command_out(robot)  # the mux's mission input
        self.distance_m, self.step_m, self.speed, self.timeout_s = distance_m, step_m, speed, timeout_s
        self.uses = 0
        self._start: Optional[tuple[float, float, float]] = None
        self._goal_m = distance_m

    def initialise(self) -> None:
        pose = self.robot.pose()
        self._start = (pose.x, pose.y, self.robot.now())
        self._goal_m = self.distance_m + self.step_m * self.uses
        self.uses += 1

    def update(self) -> py_trees.common.Status:
        assert self._start is not None
        pose = self.robot.pose()
        moved = math.hypot(pose.x - self._start[0], pose.y - self._start[1])
        if moved >= self._goal_m or self.robot.now() - self._start[2] >= self.timeout_s + self._goal_m / self.speed:
            self._out.publish(Twist.zero())
            self.feedback_message = f"backed off {moved:.2f} m"
            return py_trees.common.Status.SUCCESS
        self._out.publish(Twist(-self.speed, 0.0))
        self.feedback_message = f"backing off for another viewpoint ({moved:.2f} m)"
        return py_trees.common.Status.RUNNING

    def terminate(self, new_status: py_trees.common.Status) -> None:
        self._out.publish(Twist.zero())
