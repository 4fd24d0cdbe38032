"""RecalledPlaceSeen: has the camera seen the remembered place, with nothing taken up there?

Why: a memory-first mission that drove all the way to a remembered place and stood looking
at it spent its local budget after the answer was in. The seen map says when the camera
had a line of sight to the place within the range at which the object would be noticed;
if by then no candidate was taken up (a target selected pre-empts the local search's
explore step, and with it this leaf), the place is empty and the full search can start
from where the robot stands. The place must be in the camera's view while the dwell runs,
not merely seen on the map once: a place the camera passed while the tracker was busy with
another candidate (a distractor on the way) was not looked at for the object.
"""

from __future__ import annotations

import math

import py_trees

from behaviours import keys
from perception.params import require_non_negative
from perception.types import Pose2D
from robot_api.robot import Robot


def in_view(pose: Pose2D, point: tuple[float, float], half_fov: float, range_m: float,
            margin_rad: float = math.radians(3.0)) -> bool:
    """Whether ``point`` is within ``range_m`` of the camera at ``pose`` and inside its field of
    view, ``margin_rad`` in from the edges (an object cut by the frame's edge is not looked at)."""
    return pose.distance_to(*point) <= range_m and abs(pose.bearing_to(*point)) <= half_fov - margin_rad


class RecalledPlaceSeen(py_trees.behaviour.Behaviour):
    """SUCCESS once the recalled point, seen on the seen map, has been in view for ``dwell_s``.

    In view: within the seen map's range and inside the camera's horizontal field of view
    (from the latest frame's intrinsics), the base's heading being the camera's.

    Blackboard:
        reads ``/goal_point`` (Recall's), ``/seen_map`` (MapSeen's; absent with the vantage
        search, and then this leaf never succeeds) and ``/observation`` (the camera's intrinsics).

    Parameters:
        robot: the robot (its clock).
        dwell_s: robot seconds the place must stay seen before it counts as looked at, so
            that the detector has had frames of it (a tracked candidate needs a few).

    Returns:
        SUCCESS once the point has been seen for ``dwell_s``; FAILURE before (a condition:
        what drives there runs beside it).
    """

    def __init__(self, robot: Robot, dwell_s: float = 0.6, name: str = "RecalledPlaceSeen?") -> None:
        super().__init__(name=name)
        require_non_negative("dwell_s", dwell_s, name)
        self.robot = robot
        self.dwell_s = dwell_s
        self._seen_since = math.inf
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.GOAL_POINT)
        keys.register(self.blackboard, keys.SEEN_MAP)
        keys.register(self.blackboard, keys.OBSERVATION)

    def terminate(self, new_status: py_trees.common.Status) -> None:
        if new_status == py_trees.common.Status.INVALID:  # pre-empted or stopped: the next look starts afresh
            self._seen_since = math.inf

    def update(self) -> py_trees.common.Status:
        goal = keys.read(self.blackboard, keys.GOAL_POINT)
        seen_map = keys.read(self.blackboard, keys.SEEN_MAP)
        now = self.robot.now()
        if goal is None or seen_map is None or not seen_map.is_seen(float(goal[0]), float(goal[1])):
            self._seen_since = math.inf
            self.feedback_message = "the remembered place not seen yet"
            return py_trees.common.Status.FAILURE
        observation = keys.read(self.blackboard, keys.OBSERVATION)
        if observation is None or not in_view(self.robot.pose(), (float(goal[0]), float(goal[1])),
                                              0.5 * observation.intrinsics.horizontal_fov, seen_map.seen_range_m):
            self._seen_since = math.inf
            self.feedback_message = "the remembered place seen, but not in view now"
            return py_trees.common.Status.FAILURE
        self._seen_since = min(self._seen_since, now)
        looked = now - self._seen_since
        if looked + 1e-9 < self.dwell_s:
            self.feedback_message = f"the remembered place in sight for {looked:.1f} s"
            return py_trees.common.Status.FAILURE
        self.feedback_message = f"the remembered place seen for {looked:.1f} s with nothing there"
        return py_trees.common.Status.SUCCESS
