"""ApproachSighting: drive towards a VLM sighting the detector has not confirmed, judge the place.

Why: when the VLM sights the object and the detector sees nothing there (a far, small object
is the usual case), turning to face it and waiting changes nothing. Driving towards it,
stopping short, lets the detector judge it; a place that turns out empty is recorded as
rejected so the mission never goes back. The driving itself is the one shared way to a point
(``behaviours.drive_to.PointDrive``); what this leaf adds is the judgement of the place.
"""

from __future__ import annotations

import math
from typing import Optional

import py_trees

from behaviours import keys
from behaviours.drive_to import PointDrive, PointDriving
from perception.geometry import near_any
from perception.params import require_non_negative, require_positive_finite
from perception.types import Twist, VlmSighting
from robot_api.robot import Robot


class ApproachSighting(PointDriving):
    """Drives towards ``/vlm_sighting`` until the detector can judge it; rejects an empty place.

    Used where the detector has not confirmed a VLM sighting (something above pre-empts this
    leaf as soon as a target is selected). It drives to ``stop_distance_m`` short of the
    sighting (avoiding obstacles, following newer sightings of the same place), then looks
    for ``look_s``: if neither the detector (a target would have pre-empted it) nor the VLM
    (a sighting of the place from a frame taken after arrival) sees anything there, the place
    is empty and goes on ``/empty_sightings``; if only the VLM still sees it, it goes nearer
    (``near_stop_m``: a small object is a few pixels to the detector from the first stop)
    and looks from there, twice as long if the VLM still sees it, before rejecting it (the
    detector, close up, is the judge of what can be approached).

    Blackboard:
        reads ``/vlm_sighting``, ``/rejected_points``, ``/empty_sightings``; writes ``/empty_sightings``.

    Parameters:
        robot: the robot (pose, depth for obstacles).
        stop_distance_m: planar distance from the base to the sighting to stop at.
        max_speed: m/s (reduced: the sighting's world point is only as good as its box).
        max_yaw_rate: rad/s.
        look_s: robot seconds to look from the stop before judging the place empty.
        near_stop_m: where only the VLM still sees it from the first stop, the planar distance
            to stop at for the second look (at most ``stop_distance_m``).
        give_up_s: robot seconds spent on one place before giving it up unjudged (blocked).
        same_place_m: a newer sighting within this of the current one is the same place.
        clearance_m: stop this far before an obstacle ahead.
        ledger: the pattern's opinions (``perception.vlm.opinions.OpinionLedger``, or None): a
            candidate it is looking at again after its rejection is not held against
            (``keys.read_judged_places``).

    Returns:
        RUNNING while driving or looking; FAILURE without a sighting, for a sighting at a
        rejected place, once the place is rejected, or given up.
    """

    def __init__(self, robot: Robot, stop_distance_m: float = 1.5, max_speed: float = 0.3,
                 max_yaw_rate: float = 1.0, look_s: float = 7.0, near_stop_m: float = 0.8, give_up_s: float = 45.0,
                 same_place_m: float = 0.8, clearance_m: float = 0.45, ledger=None,
                 name: str = "ApproachSighting") -> None:
        require_non_negative("stop_distance_m", stop_distance_m, name)
        require_non_negative("near_stop_m", near_stop_m, name)
        for label, value in (("max_speed", max_speed), ("max_yaw_rate", max_yaw_rate), ("look_s", look_s),
                             ("give_up_s", give_up_s), ("same_place_m", same_place_m), ("clearance_m", clearance_m)):
            require_positive_finite(label, value, name)
        super().__init__(name, robot, PointDrive(robot, stop_distance_m, max_speed, max_yaw_rate, clearance_m,
                                                 goal_clear_radius_m=0.5))
        self.stop_distance_m = stop_distance_m
        self.near_stop_m = min(near_stop_m, stop_distance_m)
        self.max_yaw_rate = max_yaw_rate
        self.look_s = look_s
        self.give_up_s = give_up_s
        self.same_place_m = same_place_m
        self.ledger = ledger
        self._place: Optional[tuple[float, float, float]] = None
        self._since = 0.0
        self._arrived_at: Optional[float] = None
        self._given_up: list[tuple[float, float, float]] = []
        self.rejected_places: list[tuple[float, float, float]] = []
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.VLM_SIGHTING)
        keys.register(self.blackboard, keys.REJECTED_POINTS)
        keys.register(self.blackboard, keys.EMPTY_SIGHTINGS, write=True)

    def new_run(self) -> None:
        # The places judged and the time spent on the current one outlive an entry of this leaf
        # (PointDriving.initialise forgets only the steering) but not a run of the pattern; the
        # places rejected stay on the blackboard for the mission.
        self._place, self._since, self._arrived_at = None, 0.0, None
        self._given_up = []
        self.drive.reset()
        self.drive.stop_distance_m = self.stop_distance_m

    def update(self) -> py_trees.common.Status:
        sighting: Optional[VlmSighting] = keys.read(self.blackboard, keys.VLM_SIGHTING)
        rejected = keys.read_judged_places(self.blackboard, self.ledger)
        if sighting is None or sighting.world_point is None:
            return self._stop(py_trees.common.Status.FAILURE, "no sighting")
        point = sighting.world_point
        if near_any(point, rejected, 0.5) or near_any(point, self._given_up, self.same_place_m):
            return self._stop(py_trees.common.Status.FAILURE, "sighting at a place already judged")
        now = self.robot.now()
        if self._place is None or not near_any(point, [self._place], self.same_place_m):
            self._since, self._arrived_at = now, None
            self.drive.stop_distance_m = self.stop_distance_m  # a new place: the first stop again
        self._place = point
        if now - self._since > self.give_up_s:
            self._given_up.append(point)
            return self._stop(py_trees.common.Status.FAILURE, "could not reach the sighting; giving it up")
        pose = self.robot.pose()
        gx, gy = point[0], point[1]
        distance = pose.distance_to(gx, gy)
        if self._arrived_at is None and distance <= self.drive.stop_distance_m + 0.1 and \
                abs(pose.bearing_to(gx, gy)) <= math.radians(10):
            self._arrived_at = now
        if self._arrived_at is not None:
            seen_since = sighting.stamp >= self._arrived_at
            looked = now - self._arrived_at
            nearer = self.drive.stop_distance_m > self.near_stop_m
            if seen_since and nearer and looked >= self.look_s:
                # Only the VLM still sees it: the second look is from nearer.
                self.drive.stop_distance_m, self._arrived_at = self.near_stop_m, None
                self.feedback_message = "only the VLM sees it: going nearer for the detector"
                return py_trees.common.Status.RUNNING
            if looked >= (2.0 if seen_since else 1.0) * self.look_s:
                empty = tuple(keys.read(self.blackboard, keys.EMPTY_SIGHTINGS, ()))
                self.blackboard.set(keys.EMPTY_SIGHTINGS.name, empty + (point,), overwrite=True)
                self.rejected_places.append(point)
                return self._stop(py_trees.common.Status.FAILURE,
                                  "nothing the detector can judge at the sighting: place rejected")
            bearing = pose.bearing_to(gx, gy)
            wz = max(-self.max_yaw_rate, min(self.max_yaw_rate, 1.5 * bearing))
            self._out.publish(Twist(0.0, wz if abs(bearing) > math.radians(3) else 0.0))
            self.feedback_message = f"looking at the sighting ({looked:.1f} s)"
            return py_trees.common.Status.RUNNING
        command, note = self.drive.towards(now, pose, (gx, gy))
        self._out.publish(command)
        self.feedback_message = note or f"{distance:.2f} m to the sighting; approaching until the detector can judge it"
        return py_trees.common.Status.RUNNING
