"""Decorators that read the robot's clock instead of the wall clock.

Why: py_trees' own ``Timeout`` reads the monotonic wall clock. In simulation a tick takes a few
milliseconds of wall time but stands for 100 ms of robot time, so a wall-clock timeout would
fire at a different point of the mission on every machine. These read ``robot.now()``.
"""

from __future__ import annotations

import math

import py_trees

from perception.params import require_positive_finite
from robot_api.robot import Robot


class SimTimeout(py_trees.decorators.Decorator):
    """Fails its child after ``duration_s`` seconds of robot-clock time.

    Blackboard:
        none.

    Parameters:
        child: the subtree to bound.
        robot: anything with ``now()`` (the robot's clock).
        duration_s: the budget in robot seconds (> 0).

    Returns:
        The child's status while within budget; FAILURE once the budget is spent while the
        child still runs, after stopping the child (its leaves' ``terminate()`` stop the robot).
    """

    def __init__(self, child: py_trees.behaviour.Behaviour, robot: Robot, duration_s: float,
                 name: str = "SimTimeout") -> None:
        super().__init__(name=name, child=child)
        require_positive_finite("duration_s", duration_s, "SimTimeout")
        self.robot = robot
        self.duration_s = duration_s
        self.deadline = math.inf
        self.timed_out = False

    def initialise(self) -> None:
        self.deadline = self.robot.now() + self.duration_s
        self.timed_out = False
        self.feedback_message = ""

    def update(self) -> py_trees.common.Status:
        now = self.robot.now()
        if self.decorated.status == py_trees.common.Status.RUNNING and now >= self.deadline:
            self.timed_out = True
            self.feedback_message = f"timed out after {self.duration_s:.0f}s of robot time"
            self.decorated.stop(py_trees.common.Status.INVALID)
            return py_trees.common.Status.FAILURE
        if self.decorated.status == py_trees.common.Status.RUNNING:
            self.feedback_message = f"{self.deadline - now:.1f}s left"
        return self.decorated.status
