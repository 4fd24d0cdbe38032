"""FaceSighting: turn back towards a VLM sighting's world point.

Why: a VLM answer arrives seconds after its frame; by then a scanning robot has turned
away. The sighting's world point does not move with the robot, so the robot can turn back to
it and let the detector confirm it.
"""

from __future__ import annotations

import math
from typing import Optional

import py_trees

from behaviours import keys
from behaviours.mux import command_out
from behaviours.robot import Robot
from perception.params import require_positive_finite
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
        for label, value in (("max_yaw_rate", max_yaw_rate), ("tolerance_rad", tolerance_rad),
                             ("give_up_s", give_up_s)):
            require_positive_finite(label, value, name)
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
