"""SimWait: stand still for a while of robot-clock time.

Why: py_trees' own timers read the wall clock. A robot that looks with a slow sensor (a VLM)
must stand still long enough for an answer about the view it stopped at.
"""

from __future__ import annotations

import py_trees

from perception.params import require_finite, require_non_negative
from perception.types import Twist
from robot_api.mux import command_out
from robot_api.robot import Robot


class SimWait(py_trees.behaviour.Behaviour):
    """Commands zero and returns RUNNING for ``duration_s`` robot seconds, then SUCCESS.

    Blackboard:
        none.

    Parameters:
        robot: the robot.
        duration_s: how long, robot seconds.

    Returns:
        RUNNING (robot held still) until ``duration_s`` has passed since ``initialise()``, then SUCCESS.
    """

    def __init__(self, robot: Robot, duration_s: float, name: str = "Wait") -> None:
        super().__init__(name=name)
        require_finite("duration_s", duration_s, "SimWait")
        require_non_negative("duration_s", duration_s, "SimWait")
        self.robot = robot
        self._out = command_out(robot)  # the mux's mission input
        self.duration_s = duration_s
        self._until = 0.0

    def initialise(self) -> None:
        self._until = self.robot.now() + self.duration_s

    def update(self) -> py_trees.common.Status:
        self._out.publish(Twist.zero())
        if self.robot.now() >= self._until - 1e-9:
            return py_trees.common.Status.SUCCESS
        self.feedback_message = f"{self._until - self.robot.now():.1f}s left"
        return py_trees.common.Status.RUNNING
