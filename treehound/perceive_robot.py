"""A ROS 2 bag as a robot: the mission's perception runs on what a real robot saw, without a body.

Why: a leaf talks to a ``Robot`` (``now``, ``observe``, ``command``, ``pose``). A bag played as
one lets the unchanged tree judge a recording: ``now()`` is the bag's time, ``observe()`` the
bag's latest frame at that time (with its depth, camera info and the pose from odometry and
``/tf_static`` when the bag has them; without depth the monocular path applies), ``pose()`` the
odometry, and ``command()`` is recorded and moves nothing: the bag's camera goes where the
robot went when it recorded.

A VLM server answers in wall seconds while a bag plays as fast as the CPU allows. So that a
server's answer time counts in bag time (as it does on the live robot, whose clock is the
wall's), :class:`BagRobot` plays at real time while a request is in flight
(:class:`PacedVlmBackend` tells it); otherwise it plays as fast as it can.
"""

from __future__ import annotations

import math
import time
from typing import Any, Optional

import numpy as np

from perception.types import CameraIntrinsics, Observation, Pose2D, Pose3D, Twist
from ros2 import convert
from ros2.bag import CameraBag
from ros2.config import optical_on_base
from ros2.poses import base_pose3d

#: Without ``/tf_static``: the camera 0.3 m above the base's origin, level, looking ahead.
DEFAULT_MOUNT_XYZ = (0.0, 0.0, 0.3)
#: Without camera info: the horizontal field of view assumed, degrees.
DEFAULT_HFOV_DEG = 60.0


def default_intrinsics(width: int, height: int, hfov_deg: float = DEFAULT_HFOV_DEG) -> CameraIntrinsics:
    """Pinhole intrinsics of a ``width`` x ``height`` image with square pixels and ``hfov_deg`` across."""
    f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    return CameraIntrinsics(width, height, f, f, width / 2.0, height / 2.0)


class PacedVlmBackend:
    """A VLM backend whose requests in flight make the bag play at real time.

    Args:
        backend: the real backend (``submit`` returning ``(request, size, scale)``).
    """

    def __init__(self, backend: Any) -> None:
        self.backend = backend
        self._requests: list[Any] = []

    @property
    def box_format(self) -> str:
        return self.backend.box_format

    def __getattr__(self, name: str) -> Any:
        return getattr(self.backend, name)

    def submit(self, kind: str, prompt: str, image: np.ndarray, region: Any) -> Any:
        request, size, scale = self.backend.submit(kind, prompt, image, region)
        self._requests.append(request)
        return request, size, scale

    def in_flight(self) -> bool:
        """Whether a request is still waiting for its answer (cancelled ones are dropped too)."""
        self._requests = [r for r in self._requests if not r.done() and not getattr(r, "cancelled", False)]
        return bool(self._requests)


class BagRobot:
    """The bag as a ``Robot`` (and a driven one: ``step`` lets bag time pass).

    Args:
        bag: the opened bag.
        depth: use the bag's depth (False: play it as a monocular robot's).
        pacer: the VLM backend whose requests in flight pace the bag at real time.
        lead_s: the clock starts this long before the first frame (the driver steps before its
            first tick, so one tick period lets the first tick see the first frame).
    """

    def __init__(self, bag: CameraBag, depth: bool = True, pacer: Optional[PacedVlmBackend] = None,
                 lead_s: float = 0.0) -> None:
        self.bag = bag
        self.use_depth = depth and bool(bag.depth)
        self.pacer = pacer
        first = bag.frames[0]
        self._clock = first.stamp - lead_s
        self._wall = time.perf_counter()
        size = first.rgb().shape
        self.intrinsics = bag.intrinsics or default_intrinsics(size[1], size[0])
        self.mount = bag.mount or optical_on_base(DEFAULT_MOUNT_XYZ, (0.0, 0.0, 0.0))
        self.last_command = Twist()
        self.commands: list[tuple[float, float, float]] = []
        self.frame_index: Optional[int] = None
        self._cached: tuple[Optional[int], Optional[np.ndarray]] = (None, None)
        self._observed: tuple[Optional[int], Optional[Observation]] = (None, None)

    def now(self) -> float:
        """Bag time, seconds (the frames' own stamps)."""
        return self._clock

    def step(self, dt: float) -> None:
        """Lets ``dt`` seconds of bag time pass; at real time while a VLM request is in flight."""
        if self.pacer is not None and self.pacer.in_flight():
            wait = dt - (time.perf_counter() - self._wall)
            if wait > 0:
                time.sleep(wait)
        self._wall = time.perf_counter()
        self._clock += dt

    def pose(self) -> Pose2D:
        """The base's pose from the bag's odometry at the current time (the origin without odometry)."""
        return self.bag.pose_at(self._clock) or Pose2D(0.0, 0.0, 0.0)

    def command(self, twist: Twist) -> None:
        """Records the command; nothing moves (the bag went where it went)."""
        self.last_command = twist
        self.commands.append((self._clock, twist.vx, twist.wz))

    def rgb(self, index: int) -> np.ndarray:
        """Frame ``index`` decoded (the latest one is kept)."""
        if self._cached[0] != index:
            self._cached = (index, self.bag.frames[index].rgb())
        return self._cached[1]  # type: ignore[return-value]

    def observe(self) -> Observation:
        """The bag's latest frame at the current time, with its depth and the camera's pose then."""
        index = self.bag.frame_at(self._clock)
        index = 0 if index is None else index
        self.frame_index = index
        if self._observed[0] == index:  # one observation per frame: leaves share its depth work
            return self._observed[1]  # type: ignore[return-value]
        frame = self.bag.frames[index]
        base = self.bag.pose_at(frame.stamp) or Pose2D(0.0, 0.0, 0.0)
        camera_pose: Pose3D = convert.compose(base_pose3d(base), self.mount)
        depth = self.bag.depth_for(frame.stamp) if self.use_depth else None
        if depth is not None and depth.shape != (self.intrinsics.height, self.intrinsics.width):
            depth = None  # a depth image of another size is not registered to this camera
        observation = Observation(frame.stamp, camera_pose, self.intrinsics, lambda: self.rgb(index), depth)
        self._observed = (index, observation)
        return observation
