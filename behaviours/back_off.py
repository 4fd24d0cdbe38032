"""BackOff: step back so the VLM's next opinion comes from another viewpoint.

Why: a temperature-0 model asked again from the same place says the same thing; a second
opinion is only worth asking from somewhere else.
"""

from __future__ import annotations

import math
from typing import Optional

import py_trees

from perception.params import require_non_negative, require_positive_finite
from perception.types import Twist
from robot_api.mux import command_out
from robot_api.robot import Robot


class BackOff(py_trees.behaviour.Behaviour):
    """Drives straight back a little, so the next look at the target is from another viewpoint.

    Each use backs off a little farther than the last (the same spot twice would give the
    same view again).

    Blackboard:
        none.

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
        for label, value in (("distance_m", distance_m), ("speed", speed)):
            require_positive_finite(label, value, "BackOff")
        require_non_negative("step_m", step_m, "BackOff")
        require_non_negative("timeout_s", timeout_s, "BackOff")
        self.robot = robot
        self._out = command_out(robot)  # the mux's mission input
        self.distance_m, self.step_m, self.speed, self.timeout_s = distance_m, step_m, speed, timeout_s
        self.uses = 0
        self._start: Optional[tuple[float, float, float]] = None
        self._goal_m = distance_m

    def new_run(self) -> None:
        self.uses = 0  # each run of the pattern backs off from the first step again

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
