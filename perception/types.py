"""Small value types that cross room boundaries.

Why: every room (perception, behaviours, trees, sim) passes detections, boxes, poses and
velocity commands to the others. Keeping them as small frozen dataclasses named like their
ROS counterparts (``Detection`` ~ vision_msgs/Detection2D, ``Twist`` ~ geometry_msgs/Twist,
``Pose2D`` ~ geometry_msgs/Pose2D) makes the contracts explicit and lets a ROS 2 bridge map
them one to one.

Conventions:
    * Boxes are in pixels, ``x1, y1, x2, y2`` with ``x1 <= x2`` and ``y1 <= y2``.
    * Image axes: ``u`` (column) grows right, ``v`` (row) grows down.
    * The camera optical frame is x right, y down, z forward (REP 103 ``_optical``).
    * World / odometry frame is x forward at start, y left, z up; yaw is counter-clockwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in pixels.

    Args:
        x1: left edge.
        y1: top edge.
        x2: right edge.
        y2: bottom edge.
    """

    x1: float
    y1: float
    x2: float
    y2: float

    @property
    def width(self) -> float:
        return self.x2 - self.x1

    @property
    def height(self) -> float:
        return self.y2 - self.y1

    @property
    def area(self) -> float:
        return max(0.0, self.width) * max(0.0, self.height)

    @property
    def center(self) -> tuple[float, float]:
        return (0.5 * (self.x1 + self.x2), 0.5 * (self.y1 + self.y2))

    @staticmethod
    def from_center(cx: float, cy: float, w: float, h: float) -> "Box":
        """Builds a box from its centre and size."""
        return Box(cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h)

    def clipped(self, width: int, height: int) -> "Box":
        """Returns the box clipped to an image of ``width`` x ``height`` pixels."""
        return Box(
            min(max(self.x1, 0.0), float(width)),
            min(max(self.y1, 0.0), float(height)),
            min(max(self.x2, 0.0), float(width)),
            min(max(self.y2, 0.0), float(height)),
        )

    def padded(self, fraction: float) -> "Box":
        """Returns the box grown by ``fraction`` of its size on every side."""
        dx, dy = fraction * self.width, fraction * self.height
        return Box(self.x1 - dx, self.y1 - dy, self.x2 + dx, self.y2 + dy)


def iou(a: Box, b: Box) -> float:
    """Intersection over union of two boxes (0 when they do not overlap)."""
    ix = max(0.0, min(a.x2, b.x2) - max(a.x1, b.x1))
    iy = max(0.0, min(a.y2, b.y2) - max(a.y1, b.y1))
    inter = ix * iy
    union = a.area + b.area - inter
    return inter / union if union > 0.0 else 0.0


@dataclass(frozen=True)
class Detection:
    """One detected object in one image (~ vision_msgs/Detection2D).

    Args:
        box: the bounding box in pixels.
        label: the class name (COCO names where one fits, e.g. ``"sports ball"``).
        score: confidence in [0, 1].
        source: which detector made it (``"yolo"``, ``"truth"``, ...), for logs.
        object_id: the simulator's object name for ground-truth detections, ``""`` otherwise.
    """

    box: Box
    label: str
    score: float
    source: str = ""
    object_id: str = ""


@dataclass(frozen=True)
class Twist:
    """A planar velocity command (~ geometry_msgs/Twist with only linear.x and angular.z).

    Args:
        vx: forward speed in m/s (negative is backward).
        wz: yaw rate in rad/s (positive turns left, counter-clockwise).
    """

    vx: float = 0.0
    wz: float = 0.0

    @staticmethod
    def zero() -> "Twist":
        return Twist(0.0, 0.0)

    def is_zero(self, tol: float = 1e-9) -> bool:
        return abs(self.vx) <= tol and abs(self.wz) <= tol


@dataclass(frozen=True)
class Pose2D:
    """A planar pose in the world (odometry) frame (~ geometry_msgs/Pose2D).

    Args:
        x: metres.
        y: metres.
        yaw: radians, counter-clockwise from the world x axis.
    """

    x: float
    y: float
    yaw: float

    def distance_to(self, x: float, y: float) -> float:
        """Planar distance from this pose to a point."""
        return math.hypot(x - self.x, y - self.y)

    def bearing_to(self, x: float, y: float) -> float:
        """Angle of a point relative to the heading, radians in (-pi, pi]; positive is left."""
        return wrap_angle(math.atan2(y - self.y, x - self.x) - self.yaw)


def wrap_angle(angle: float) -> float:
    """Wraps an angle to (-pi, pi]."""
    wrapped = math.fmod(angle + math.pi, 2.0 * math.pi)
    if wrapped <= 0.0:
        wrapped += 2.0 * math.pi
    return wrapped - math.pi


@dataclass(frozen=True, eq=False)
class Pose3D:
    """A 3-D pose: where a frame's origin is and how its axes point, in the world frame.

    Args:
        position: shape (3,), metres.
        rotation: shape (3, 3); its columns are the frame's axes expressed in the world frame.
    """

    position: np.ndarray
    rotation: np.ndarray

    def transform(self, point: np.ndarray) -> np.ndarray:
        """Maps a point from this frame into the world frame."""
        return self.rotation @ np.asarray(point, dtype=float) + self.position


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of a camera (~ sensor_msgs/CameraInfo without distortion).

    Args:
        width: image width in pixels.
        height: image height in pixels.
        fx: focal length in pixels along u.
        fy: focal length in pixels along v.
        cx: principal point u.
        cy: principal point v.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @staticmethod
    def from_vertical_fov(width: int, height: int, fovy_deg: float) -> "CameraIntrinsics":
        """Square-pixel intrinsics for a given vertical field of view (MuJoCo's ``fovy``)."""
        f = 0.5 * height / math.tan(math.radians(fovy_deg) / 2.0)
        return CameraIntrinsics(width, height, f, f, width / 2.0, height / 2.0)

    @property
    def horizontal_fov(self) -> float:
        """Horizontal field of view in radians."""
        return 2.0 * math.atan(0.5 * self.width / self.fx)


class Observation:
    """One camera observation: RGB, depth (when the robot has it), camera pose and intrinsics at a time stamp.

    Why lazy: rendering (or copying a frame off a driver) costs milliseconds, and not every
    consumer needs every channel. A sim robot hands in callables that render on first access;
    a real robot hands in arrays it already has.

    Why depth may be missing: a monocular robot (the lab's Pupper) has no depth camera. Its
    observations carry ``depth=None`` and :attr:`has_depth` is False; a consumer then takes a
    box's range from the ground plane (``perception.geometry.box_ground_point``), and the
    obstacle rule has no clearance (``perception.obstacles``). :attr:`has_depth` never renders.

    Args:
        stamp: time of the frame on the robot's clock, seconds.
        camera_pose: the optical frame (x right, y down, z forward) in the world frame; its
            position's z is the camera's height above the floor (z = 0).
        intrinsics: the camera's pinhole intrinsics.
        rgb: an ``(H, W, 3) uint8`` array, or a callable returning one.
        depth: an ``(H, W) float32`` array of metres along the optical axis (z-depth), a
            callable returning one, or ``None`` for a robot without depth.
    """

    def __init__(
        self,
        stamp: float,
        camera_pose: Pose3D,
        intrinsics: CameraIntrinsics,
        rgb: "np.ndarray | Callable[[], np.ndarray]",
        depth: "np.ndarray | Callable[[], np.ndarray] | None",
    ) -> None:
        self.stamp = stamp
        self.camera_pose = camera_pose
        self.intrinsics = intrinsics
        self._rgb = rgb
        self._depth = depth

    @property
    def rgb(self) -> np.ndarray:
        if callable(self._rgb):
            self._rgb = self._rgb()
        return self._rgb

    @property
    def has_depth(self) -> bool:
        """Whether this frame carries depth (known without rendering it)."""
        return self._depth is not None

    @property
    def depth(self) -> Optional[np.ndarray]:
        """The z-depth image in metres, or ``None`` for a robot without depth."""
        if callable(self._depth):
            self._depth = self._depth()
        return self._depth


@dataclass(frozen=True)
class TargetTrack:
    """The smoothed state of the one target the mission is after.

    Args:
        label: class name of the target.
        box: the filtered box in pixels, as of ``stamp``.
        stamp: robot-clock time the box refers to.
        last_seen: robot-clock time of the last detection that updated the track.
        hits: number of detections folded in.
        world_point: the target's position in the world frame (metres), if depth (or, without
            depth, the ground plane) gave one.
        image_size: ``(width, height)`` of the frames the box lives in.
        object_id: the simulator's object name when known (ground-truth detector only).
        track_id: a number that changes each time a new track starts.
    """

    label: str
    box: Box
    stamp: float
    last_seen: float
    hits: int
    image_size: tuple[int, int]
    world_point: Optional[tuple[float, float, float]] = None
    object_id: str = ""
    track_id: int = 0


@dataclass(frozen=True)
class VlmSighting:
    """Where the VLM located a description, in the frame it was asked about.

    Args:
        description: what was asked for.
        box: the validated box in that frame's pixels.
        stamp: robot-clock time of that frame (the answer arrives seconds later).
        world_point: the box's world point from that frame's depth, if valid.
        camera_pose: where the camera was for that frame.
    """

    description: str
    box: Box
    stamp: float
    world_point: Optional[tuple[float, float, float]] = None
    camera_pose: Optional[Pose3D] = None


@dataclass(frozen=True)
class Verdict:
    """The VLM's verdict on a target.

    Args:
        match: the target is the description.
        confidence: the model's confidence in its answer.
        reason: the model's words.
        track_id: the target track it was about (0 when not a track).
        stamp: robot-clock time of the frame the crop came from.
        world_point: the target's world point then, if known.
    """

    match: bool
    confidence: float
    reason: str
    track_id: int
    stamp: float
    world_point: Optional[tuple[float, float, float]] = None


@dataclass(frozen=True)
class NamedSighting:
    """What the VLM named an object it was asked about, and where that object was.

    Args:
        words: the model's words for it, in a few ("blue sports ball").
        world_point: the object's world point when it was asked about, metres.
        stamp: robot-clock time of the frame the crop came from.
        confidence: the model's confidence in its verdict on that crop.
        viewpoint: the camera's planar position for that frame (None: not known). Two
            answers from viewpoints apart are two pieces of evidence; two from one are one.
    """

    words: str
    world_point: tuple[float, float, float]
    stamp: float
    confidence: float
    viewpoint: Optional[tuple[float, float]] = None
