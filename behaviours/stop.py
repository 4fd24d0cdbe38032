"""Stop: command zero velocity.

Why a leaf of its own: stopping is an explicit step of a mission (after the approach, before
a verify), and it is what every safe fallback ends in.
"""

from __future__ import annotations

import py_trees

from perception.types import Twist
from robot_api.mux import command_out
from robot_api.robot import Robot


class Stop(py_trees.behaviour.Behaviour):
    """Sends a zero twist and succeeds at once.

    Blackboard:
        none.

    Parameters:
        robot: the robot to stop.

    Returns:
        SUCCESS, always (the zero twist is published first).
    """

    def __init__(self, robot: Robot, name: str = "Stop") -> None:
        super().__init__(name=name)
        self.robot = robot
        self._out = command_out(robot)  # the mux's mission input

    def update(self) -> py_trees.common.Status:
        self._out.publish(Twist.zero())
        return py_trees.common.Status.SUCCESS
