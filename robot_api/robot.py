"""The robot a leaf talks to, as a structural ``typing.Protocol``.

Why: leaves must run unchanged on a real robot and in simulation. They only ever call these
four methods; ``sim.SimRobot`` satisfies the protocol structurally, and a ROS 2 adapter
(``now`` from the node clock, ``observe`` from synchronised image/depth/camera_info/tf,
``command`` publishing ``/cmd_vel``, ``pose`` from odometry) would satisfy it the same way.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from perception.types import Observation, Pose2D, Twist


@runtime_checkable
class Robot(Protocol):
    """What a mission needs from a mobile base with a forward RGB-D camera."""

    def now(self) -> float:
        """The robot's clock, seconds. Every rate, timeout and watchdog reads this."""
        ...

    def observe(self) -> Observation:
        """The latest camera observation (RGB, depth, camera pose, intrinsics)."""
        ...

    def command(self, twist: Twist) -> None:
        """Sends a velocity command; the base clamps it to its own limits."""
        ...

    def pose(self) -> Pose2D:
        """The base's pose in the odometry/world frame."""
        ...
