"""The robot a leaf talks to, as a structural ``typing.Protocol``.

Why: leaves must run unchanged on a real robot and in simulation. They only ever call these
four methods; ``sim.SimRobot`` satisfies the protocol structurally, and a ROS 2 adapter
(``now`` from the node clock, ``observe`` from synchronised image/depth/camera_info/tf,
``command`` publishing ``/cmd_vel``, ``pose`` from odometry) would satisfy it the same way.

A robot without a depth camera (the lab's Pupper) is a ``Robot`` too: its observations carry
``depth=None`` (``Observation.has_depth`` is False). Leaves then range boxes on the ground
plane (the camera pose's height and pitch must be right: they are the range), obstacle
clearance is unavailable, and every leaf that drives through the obstacle rule holds its
forward speed to a monocular cap. The cap is the robot's to give, by convention as a
``monocular_max_vx`` attribute (m/s, positive and finite; see :class:`MonocularSpeed`), read
with ``getattr`` so that any robot may give it and none must (``SimRobot(monocular_max_vx=...)``,
a ROS 2 robot from its config); without it the cap is
``perception.obstacles.MONOCULAR_MAX_VX`` (0.25 m/s). A velocity mux in front of the robot
passes the attribute through.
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


@runtime_checkable
class MonocularSpeed(Protocol):
    """Optional: a robot that says how fast it may drive on frames without depth.

    Not part of :class:`Robot`: a leaf reads it with ``getattr`` (see
    ``perception.obstacles.monocular_max_vx``) and falls back to the house default.
    """

    #: Forward speed cap in m/s on frames without depth (obstacle clearance unavailable).
    monocular_max_vx: float
