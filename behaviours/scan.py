"""Scan: turn in place through a full circle, so the camera sweeps every direction.

Why: with a forward camera of ~75 degrees, standing still sees a fifth of the room. A scan
is the cheapest search step; the search subtree follows it with a move to a new vantage
point when the turn found nothing.
"""

from __future__ import annotations

import math
from typing import Callable, Union

import py_trees

from perception.params import require_positive_finite
from perception.types import Twist, wrap_angle
from robot_api.mux import command_out
from robot_api.robot import Robot


class Scan(py_trees.behaviour.Behaviour):
    """Turns in place until the odometry has turned through ``sweep_rad``.

    Blackboard:
        none.

    Parameters:
        robot: the robot to turn (odometry yaw measures progress).
        yaw_rate: rad/s, sign sets the direction (positive: counter-clockwise); or a
            function of no arguments returning it, asked once in ``setup()`` (a rate that
            depends on the camera, which a tree must not read while it is being built).
        sweep_rad: how far to turn (default a full turn).
        timeout_s: robot seconds after which the scan gives up (a blocked turn).

    Returns:
        RUNNING while turning, SUCCESS once the sweep is complete (nothing pre-empted it),
        FAILURE after ``timeout_s``. ``terminate()`` stops the turn.
    """

    def __init__(self, robot: Robot, yaw_rate: Union[float, Callable[[], float]] = 0.6,
                 sweep_rad: float = 2.0 * math.pi, timeout_s: float = 30.0, name: str = "Scan") -> None:
        super().__init__(name=name)
        self._rate_source = yaw_rate if callable(yaw_rate) else None
        if self._rate_source is None:
            _check_yaw_rate(yaw_rate)
        require_positive_finite("sweep_rad", sweep_rad, "Scan")
        self.robot = robot
        self._out = command_out(robot)  # the mux's mission input
        self.yaw_rate: float = math.nan if self._rate_source is not None else yaw_rate
        self.sweep_rad = sweep_rad
        self.timeout_s = timeout_s
        self._turned = 0.0
        self._last_yaw = 0.0
        self._start = 0.0

    def setup(self, **kwargs) -> None:
        self._resolve_rate()

    def _resolve_rate(self) -> None:
        if self._rate_source is not None:
            self.yaw_rate = _check_yaw_rate(self._rate_source())
            self._rate_source = None

    def initialise(self) -> None:
        self._resolve_rate()  # ticked without setup(): ask now, once
        self._turned = 0.0
        self._last_yaw = self.robot.pose().yaw
        self._start = self.robot.now()

    def update(self) -> py_trees.common.Status:
        yaw = self.robot.pose().yaw
        self._turned += abs(wrap_angle(yaw - self._last_yaw))
        self._last_yaw = yaw
        if self._turned >= self.sweep_rad:
            self._out.publish(Twist.zero())
            self.feedback_message = "sweep complete"
            return py_trees.common.Status.SUCCESS
        if self.robot.now() - self._start > self.timeout_s:
            self._out.publish(Twist.zero())
            self.feedback_message = "scan timed out"
            return py_trees.common.Status.FAILURE
        self._out.publish(Twist(0.0, self.yaw_rate))
        self.feedback_message = f"turned {math.degrees(self._turned):.0f} deg"
        return py_trees.common.Status.RUNNING

    def terminate(self, new_status: py_trees.common.Status) -> None:
        self._out.publish(Twist.zero())


def _check_yaw_rate(yaw_rate: float) -> float:
    if not (math.isfinite(yaw_rate) and yaw_rate != 0.0):
        raise ValueError(f"Scan yaw_rate must be a non-zero number, got {yaw_rate!r}")
    return yaw_rate


class ScanUnseen(Scan):
    """Turns in place just far enough to show every bearing with floor not yet seen, the shorter way.

    Why: a full turn at every place looked from re-looks at what the robot has seen already;
    with a seen map the turn needed is known (``perception.exploration.next_view.turn_to_see``),
    and on a fresh map it is most of a turn.

    Blackboard:
        none (the explorer's map is kept by ``MapSeen``).

    Parameters:
        robot: the robot (odometry yaw; its camera's field of view).
        explorer: the mission's exploration state.
        yaw_rate: rad/s magnitude (the direction is the shorter way), or a function returning it.
        timeout_s: robot seconds after which the scan gives up.

    Returns:
        As :class:`Scan`: SUCCESS at once when nothing is left to see from here.
    """

    def __init__(self, robot: Robot, explorer, yaw_rate: Union[float, Callable[[], float]] = 0.6,
                 timeout_s: float = 30.0, name: str = "ScanUnseen") -> None:
        super().__init__(robot, yaw_rate=yaw_rate, timeout_s=timeout_s, name=name)
        self.explorer = explorer

    def initialise(self) -> None:
        super().initialise()
        pose = self.robot.pose()
        fov = self.robot.observe().intrinsics.horizontal_fov  # intrinsics only: renders nothing
        turn = self.explorer.turn_needed((pose.x, pose.y), pose.yaw, fov)
        self.sweep_rad = abs(turn)
        self.yaw_rate = math.copysign(abs(self.yaw_rate), turn if turn != 0.0 else 1.0)
