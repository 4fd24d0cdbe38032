"""The small pure maths of the ROS 2 robot: poses between odometry samples, the base frame, the
mount from a chain of transforms, a command within limits, intrinsics at another resolution.

Why: kept apart from the robot's threads and topics so each can be tested with no DDS at all.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any, Optional

import numpy as np

from perception.types import CameraIntrinsics, Pose2D, Pose3D, Twist, wrap_angle
from ros2 import convert


def interpolate_pose(history: "deque[tuple[float, Pose2D]]", stamp: float) -> Optional[Pose2D]:
    """The base pose at ``stamp`` from time-ordered ``(stamp, pose)`` samples: linear between
    the two that bracket it, the nearest end outside them, None with no samples."""
    if not history:
        return None
    if stamp <= history[0][0]:
        return history[0][1]
    if stamp >= history[-1][0]:
        return history[-1][1]
    after = next(i for i, (t, _) in enumerate(history) if t >= stamp)
    (t0, p0), (t1, p1) = history[after - 1], history[after]
    f = 0.0 if t1 <= t0 else (stamp - t0) / (t1 - t0)
    return Pose2D(p0.x + f * (p1.x - p0.x), p0.y + f * (p1.y - p0.y), wrap_angle(p0.yaw + f * wrap_angle(p1.yaw - p0.yaw)))


def base_pose3d(pose: Pose2D) -> Pose3D:
    """The base frame of a planar pose, in the odometry frame (floor at z = 0)."""
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    return Pose3D(np.array([pose.x, pose.y, 0.0]), np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]))


def clamp_command(twist: Twist, max_vx: float, max_wz: float) -> Twist:
    """``twist`` within the base's limits; anything not finite is zero."""
    if not (math.isfinite(twist.vx) and math.isfinite(twist.wz)):
        return Twist()
    return Twist(max(-max_vx, min(max_vx, twist.vx)), max(-max_wz, min(max_wz, twist.wz)))


def mount_from_tf(transforms: dict[str, tuple[str, Pose3D]], base_frame: str, camera_frame: str) -> Optional[Pose3D]:
    """The camera frame in the base frame, walking ``child -> (parent, child-in-parent)`` links
    up from the camera; None while the chain does not reach the base."""
    pose = Pose3D(np.zeros(3), np.eye(3))
    frame, hops = camera_frame, 0
    while frame != base_frame:
        link = transforms.get(frame)
        if link is None or hops > 32:
            return None
        parent, child_in_parent = link
        pose = convert.compose(child_in_parent, pose)
        frame, hops = parent, hops + 1
    return pose


def message_size(message: Any) -> Optional[tuple[int, int]]:
    """``(width, height)`` of a raw Image message; None for a compressed one (known after decoding)."""
    width, height = getattr(message, "width", None), getattr(message, "height", None)
    return (int(width), int(height)) if width and height else None


def scale_intrinsics(intrinsics: CameraIntrinsics, width: int, height: int) -> CameraIntrinsics:
    """Intrinsics for the same camera at another resolution (a driver that resizes its frames)."""
    sx, sy = width / intrinsics.width, height / intrinsics.height
    return CameraIntrinsics(width, height, intrinsics.fx * sx, intrinsics.fy * sy, intrinsics.cx * sx, intrinsics.cy * sy)
