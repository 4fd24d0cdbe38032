"""Small pure conversions between ROS 2 messages and the framework's ``perception`` types.

Why: a message off the wire is input data, written by code we do not control. Every
function here checks what it is given and refuses bad data with one ``ConversionError`` (a
``ValueError``) naming what is wrong, before any of it reaches a leaf: never a crash, and
never a NaN passed on as a pose, a velocity or a box. (Depth images are the one place a
non-finite value is data: REP 118 marks "no reading" with NaN, and perception treats any
non-finite or non-positive depth as invalid.)

Conventions: ROS 2 stamps are ``builtin_interfaces/Time``; here they are float seconds on
the robot clock, exact to the nanosecond below 2**23 s (97 days: any sim clock) and to the
nearest float above it (238 ns apart at today's Unix time). Images are RGB ``uint8`` and
depth ``float32`` metres, as ``perception.types.Observation`` holds them. Quaternions are
``geometry_msgs/Quaternion`` messages; rotations are 3x3 matrices whose columns are the
frame's axes in the parent frame (``perception.types.Pose3D``).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from fractions import Fraction
from typing import Mapping, Optional, Sequence, Union

import cv2
import numpy as np

from perception.types import Box, CameraIntrinsics, Detection, Pose2D, Pose3D, Twist
from ros2 import messages as m


class ConversionError(ValueError):
    """A message (or a value bound for one) that cannot be converted as it stands."""


_NS = 1_000_000_000
_INT32_MAX = 2**31 - 1


def _finite(name: str, *values: float) -> None:
    if not all(isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(v) for v in values):
        raise ConversionError(f"{name} must be finite numbers, got {values!r}")


# --- time ----------------------------------------------------------------------------------


def stamp_to_nanoseconds(stamp: m.Time) -> int:
    """A stamp as whole nanoseconds (exact; refuses a negative or malformed stamp)."""
    sec, nsec = stamp.sec, stamp.nanosec
    if not all(isinstance(v, (int, np.integer)) for v in (sec, nsec)) or sec < 0 or not 0 <= nsec < _NS:
        raise ConversionError(f"stamp must have sec >= 0 and 0 <= nanosec < 1e9, got {sec!r}, {nsec!r}")
    return int(sec) * _NS + int(nsec)


def stamp_to_seconds(stamp: m.Time) -> float:
    """A stamp as float seconds, the float nearest its exact value."""
    return stamp_to_nanoseconds(stamp) / _NS  # int / int is correctly rounded


def seconds_to_stamp(seconds: float) -> m.Time:
    """Float seconds as a stamp, to the nearest nanosecond (refuses negative, non-finite, >= 2**31)."""
    _finite("stamp seconds", seconds)
    ns = round(Fraction(float(seconds)) * _NS)  # the float's exact value, rounded once
    if ns < 0 or ns // _NS > _INT32_MAX:
        raise ConversionError(f"stamp seconds must be in [0, 2**31), got {seconds!r}")
    return m.Time(sec=ns // _NS, nanosec=ns % _NS)


def header(stamp_s: float, frame_id: str) -> m.Header:
    """A ``std_msgs/Header`` for a stamp in seconds and a frame."""
    if not isinstance(frame_id, str):
        raise ConversionError(f"frame_id must be a string, got {frame_id!r}")
    return m.Header(stamp=seconds_to_stamp(stamp_s), frame_id=frame_id)


# --- images --------------------------------------------------------------------------------

#: Raw encodings ``decode_image`` reads: bytes per pixel and the numpy type of one channel.
_RAW_ENCODINGS = {"rgb8": (3, "u1"), "bgr8": (3, "u1"), "mono8": (1, "u1"),
                  "32FC1": (4, "f4"), "16UC1": (2, "u2")}


def _rgb(rgb: np.ndarray) -> np.ndarray:
    if not isinstance(rgb, np.ndarray) or rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3 or 0 in rgb.shape:
        raise ConversionError(f"expected an (H, W, 3) uint8 RGB image, got {getattr(rgb, 'shape', rgb)!r} "
                              f"{getattr(rgb, 'dtype', '')}")
    return rgb


def decode_compressed(msg: m.CompressedImage) -> np.ndarray:
    """A JPEG or PNG ``CompressedImage`` as an ``(H, W, 3) uint8`` RGB image.

    The pixel order follows image_transport: the codec holds BGR (OpenCV's order) unless the
    format says ``compressed rgb``. A ``compressedDepth`` message is a different layout and
    is refused.
    """
    fmt = msg.format or ""
    if "compressedDepth" in fmt:
        raise ConversionError(f"format {fmt!r} is compressedDepth, not a colour image")
    if len(msg.data) == 0:
        raise ConversionError("compressed image has no data")
    image = cv2.imdecode(np.frombuffer(msg.data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise ConversionError(f"compressed image ({len(msg.data)} bytes, format {fmt!r}) does not decode")
    return np.ascontiguousarray(image if "compressed rgb" in fmt else image[:, :, ::-1])


def encode_compressed(rgb: np.ndarray, stamp_s: float, frame_id: str, quality: int = 90) -> m.CompressedImage:
    """An RGB image as a JPEG ``CompressedImage``, formatted as image_transport writes it."""
    _rgb(rgb)
    if isinstance(quality, bool) or not isinstance(quality, int) or not 1 <= quality <= 100:
        raise ConversionError(f"JPEG quality must be an integer in 1..100, got {quality!r}")
    ok, data = cv2.imencode(".jpg", np.ascontiguousarray(rgb[:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:  # pragma: no cover - OpenCV refuses only what _rgb already refused
        raise ConversionError("JPEG encoding failed")
    return m.CompressedImage(header=header(stamp_s, frame_id), format="rgb8; jpeg compressed bgr8",
                             data=data.tobytes())


def decode_image(msg: m.Image) -> np.ndarray:
    """A raw ``Image`` as the array perception reads.

    Returns:
        ``rgb8``/``bgr8``/``mono8``: ``(H, W, 3) uint8`` RGB. ``32FC1``: ``(H, W) float32``
        metres as sent. ``16UC1`` (millimetres): ``(H, W) float32`` metres, 0 (no reading)
        as NaN, as depth_image_proc converts it. Row padding (``step``) and ``is_bigendian``
        are honoured.
    """
    if msg.encoding not in _RAW_ENCODINGS:
        raise ConversionError(f"image encoding {msg.encoding!r} is not one of {sorted(_RAW_ENCODINGS)}")
    size, kind = _RAW_ENCODINGS[msg.encoding]
    h, w, step = msg.height, msg.width, msg.step
    if h <= 0 or w <= 0:
        raise ConversionError(f"image must not be empty, got {w}x{h}")
    if step < w * size:
        raise ConversionError(f"image step {step} is shorter than a row of {w} {msg.encoding} pixels ({w * size})")
    if len(msg.data) != step * h:
        raise ConversionError(f"image data is {len(msg.data)} bytes, expected step * height = {step * h}")
    rows = np.frombuffer(msg.data, dtype=np.uint8).reshape(h, step)[:, : w * size]
    if kind == "u1":  # always a fresh, writable array: the message's bytes are read-only
        pixels = rows.reshape(h, w, size)
        if msg.encoding == "mono8":
            return np.repeat(pixels, 3, axis=2)
        return np.array(pixels[:, :, ::-1] if msg.encoding == "bgr8" else pixels)
    wire = np.dtype(kind).newbyteorder(">" if msg.is_bigendian else "<")
    values = np.ascontiguousarray(rows).view(wire).reshape(h, w)
    if msg.encoding == "32FC1":
        return values.astype(np.float32)
    depth = values.astype(np.float32) / np.float32(1000.0)
    depth[values == 0] = np.nan
    return depth


def encode_rgb(rgb: np.ndarray, stamp_s: float, frame_id: str) -> m.Image:
    """An RGB image as an ``rgb8`` ``Image`` (no row padding)."""
    h, w, _ = _rgb(rgb).shape
    return m.Image(header=header(stamp_s, frame_id), height=h, width=w, encoding="rgb8", is_bigendian=0,
                   step=3 * w, data=np.ascontiguousarray(rgb).tobytes())


def encode_depth(depth_m: np.ndarray, stamp_s: float, frame_id: str) -> m.Image:
    """A depth image in metres as a ``32FC1`` ``Image`` (host byte order, flagged as such)."""
    if not isinstance(depth_m, np.ndarray) or depth_m.ndim != 2 or depth_m.size == 0 \
            or not np.issubdtype(depth_m.dtype, np.floating):
        raise ConversionError(f"expected an (H, W) float depth image in metres, got "
                              f"{getattr(depth_m, 'shape', depth_m)!r} {getattr(depth_m, 'dtype', '')}")
    h, w = depth_m.shape
    return m.Image(header=header(stamp_s, frame_id), height=h, width=w, encoding="32FC1",
                   is_bigendian=int(sys.byteorder == "big"), step=4 * w,
                   data=np.ascontiguousarray(depth_m, dtype=np.float32).tobytes())


# --- camera info ---------------------------------------------------------------------------


def intrinsics_from_camera_info(info: m.CameraInfo) -> CameraIntrinsics:
    """Pinhole intrinsics from a ``CameraInfo``'s ``k`` (distortion is not applied).

    Binning and a region of interest are folded in as image_geometry does, so the
    intrinsics describe the image actually published.
    """
    k = [float(v) for v in info.k]
    if len(k) != 9:
        raise ConversionError(f"camera info k must have 9 values, got {len(k)}")
    fx, cx, fy, cy = k[0], k[2], k[4], k[5]
    _finite("camera info k", *k)
    if fx <= 0 or fy <= 0:
        raise ConversionError(f"camera info focal lengths must be positive, got fx={fx}, fy={fy}")
    bx, by = max(1, info.binning_x), max(1, info.binning_y)
    roi = info.roi
    width = (roi.width if roi.width else info.width) // bx
    height = (roi.height if roi.height else info.height) // by
    if width <= 0 or height <= 0:
        raise ConversionError(f"camera info image size must be positive, got {width}x{height}")
    return CameraIntrinsics(width, height, fx / bx, fy / by, (cx - roi.x_offset) / bx, (cy - roi.y_offset) / by)


def camera_info_from_intrinsics(intr: CameraIntrinsics, stamp_s: float, frame_id: str) -> m.CameraInfo:
    """A ``CameraInfo`` for pinhole intrinsics: plumb_bob with zero distortion, ``p`` from ``k``."""
    _finite("intrinsics", intr.fx, intr.fy, intr.cx, intr.cy)
    if intr.width <= 0 or intr.height <= 0 or intr.fx <= 0 or intr.fy <= 0:
        raise ConversionError(f"intrinsics need a positive size and focal lengths, got {intr!r}")
    fx, fy, cx, cy = float(intr.fx), float(intr.fy), float(intr.cx), float(intr.cy)
    return m.CameraInfo(header=header(stamp_s, frame_id), height=intr.height, width=intr.width,
                        distortion_model="plumb_bob", d=[0.0] * 5,
                        k=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0], r=[float(v) for v in np.eye(3).flat],
                        p=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0])


# --- rotations -----------------------------------------------------------------------------


def _unit(q: m.Quaternion) -> tuple[float, float, float, float]:
    _finite("quaternion", q.x, q.y, q.z, q.w)
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if norm < 1e-9:
        raise ConversionError(f"quaternion ({q.x}, {q.y}, {q.z}, {q.w}) has no direction (norm {norm})")
    return q.x / norm, q.y / norm, q.z / norm, q.w / norm


def yaw_from_quaternion(q: m.Quaternion) -> float:
    """The heading (rotation about z, radians in [-pi, pi]) of a quaternion, normalised first."""
    x, y, z, w = _unit(q)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_from_yaw(yaw: float) -> m.Quaternion:
    """The quaternion of a rotation about z by ``yaw`` radians."""
    _finite("yaw", yaw)
    return m.Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


def rotation_from_quaternion(q: m.Quaternion) -> np.ndarray:
    """The 3x3 rotation matrix of a quaternion, normalised first."""
    x, y, z, w = _unit(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def quaternion_from_rotation(rotation: np.ndarray) -> m.Quaternion:
    """The unit quaternion (``w >= 0``) of a 3x3 rotation matrix (refuses a non-rotation)."""
    r = np.asarray(rotation, dtype=float)
    if r.shape != (3, 3) or not np.all(np.isfinite(r)):
        raise ConversionError(f"a rotation must be a finite 3x3 matrix, got shape {r.shape}")
    if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
        raise ConversionError("matrix is not a rotation (not orthonormal, or a reflection)")
    # Shepperd: take the root of the largest diagonal term, where it is best conditioned.
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    i = int(np.argmax([trace, r[0, 0], r[1, 1], r[2, 2]]))
    if i == 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s
    elif i == 1:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s
    elif i == 2:
        s = 2.0 * math.sqrt(1.0 - r[0, 0] + r[1, 1] - r[2, 2])
        q = (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s
    else:
        s = 2.0 * math.sqrt(1.0 - r[0, 0] - r[1, 1] + r[2, 2])
        q = (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s, (r[1, 0] - r[0, 1]) / s
    sign = -1.0 if q[3] < 0 else 1.0
    return m.Quaternion(x=float(sign * q[0]), y=float(sign * q[1]), z=float(sign * q[2]), w=float(sign * q[3]))


# --- odometry, transforms, twist -----------------------------------------------------------


def pose2d_from_odometry(odom: m.Odometry) -> Pose2D:
    """The planar pose (x, y, yaw) of an ``Odometry`` in its ``header.frame_id``."""
    p = odom.pose.pose.position
    _finite("odometry position", p.x, p.y, p.z)
    return Pose2D(float(p.x), float(p.y), yaw_from_quaternion(odom.pose.pose.orientation))


def velocity_from_odometry(odom: m.Odometry) -> Twist:
    """The planar velocity of an ``Odometry`` (its twist is in ``child_frame_id``, the base)."""
    return twist_from_message(odom.twist.twist)


def odometry_message(pose: Pose2D, velocity: Twist, stamp_s: float, frame_id: str = "odom",
                     child_frame_id: str = "base_link") -> m.Odometry:
    """An ``Odometry`` for a planar pose and velocity (covariances left zero)."""
    _finite("pose", pose.x, pose.y, pose.yaw)
    return m.Odometry(
        header=header(stamp_s, frame_id), child_frame_id=child_frame_id,
        pose=m.PoseWithCovariance(pose=m.Pose(position=m.Point(x=float(pose.x), y=float(pose.y), z=0.0),
                                              orientation=quaternion_from_yaw(pose.yaw))),
        twist=m.TwistWithCovariance(twist=twist_message(velocity)))


def pose3d_from_transform(transform: m.Transform) -> Pose3D:
    """A ``Transform`` (child in parent) as a ``Pose3D`` of the child frame in the parent."""
    t = transform.translation
    _finite("translation", t.x, t.y, t.z)
    return Pose3D(np.array([t.x, t.y, t.z], dtype=float), rotation_from_quaternion(transform.rotation))


def transform_stamped(pose: Pose3D, stamp_s: float, parent: str, child: str) -> m.TransformStamped:
    """A ``TransformStamped`` placing frame ``child`` at ``pose`` in frame ``parent``."""
    p = np.asarray(pose.position, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ConversionError(f"pose position must be 3 finite numbers, got {pose.position!r}")
    if not child:
        raise ConversionError("a transform needs a child frame")
    return m.TransformStamped(
        header=header(stamp_s, parent), child_frame_id=child,
        transform=m.Transform(translation=m.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                              rotation=quaternion_from_rotation(pose.rotation)))


def compose(a: Pose3D, b: Pose3D) -> Pose3D:
    """Frame ``b`` given in frame ``a``, with ``a`` in the world: ``b`` in the world."""
    ra, rb = np.asarray(a.rotation, dtype=float), np.asarray(b.rotation, dtype=float)
    return Pose3D(ra @ np.asarray(b.position, dtype=float) + np.asarray(a.position, dtype=float), ra @ rb)


def twist_message(twist: Twist) -> m.Twist:
    """A planar velocity as a ``geometry_msgs/Twist`` (only ``linear.x`` and ``angular.z`` set)."""
    _finite("twist", twist.vx, twist.wz)
    return m.Twist(linear=m.Vector3(x=float(twist.vx)), angular=m.Vector3(z=float(twist.wz)))


def twist_from_message(msg: m.Twist) -> Twist:
    """A ``geometry_msgs/Twist`` as a planar velocity (the other four components are dropped)."""
    _finite("twist", msg.linear.x, msg.angular.z)
    return Twist(vx=float(msg.linear.x), wz=float(msg.angular.z))


def point_stamped(point: Sequence[float], stamp_s: float, frame_id: str) -> m.PointStamped:
    """A ``PointStamped`` for an ``(x, y, z)`` point in ``frame_id``."""
    xyz = [float(v) for v in point]
    if len(xyz) != 3:
        raise ConversionError(f"a point needs 3 coordinates, got {len(xyz)}")
    _finite("point", *xyz)
    return m.PointStamped(header=header(stamp_s, frame_id), point=m.Point(x=xyz[0], y=xyz[1], z=xyz[2]))


# --- detections ----------------------------------------------------------------------------


def detections_message(detections: Sequence[Detection], stamp_s: float, frame_id: str) -> m.Detection2DArray:
    """Detections as a ``vision_msgs/Detection2DArray``: one hypothesis (label, score) each.

    The box goes in as its centre and size; ``object_id`` (the simulator's name, when known)
    as the detection's ``id``.
    """
    head = header(stamp_s, frame_id)
    out = []
    for det in detections:
        b = det.box
        _finite("detection box and score", b.x1, b.y1, b.x2, b.y2, det.score)
        cx, cy = b.center
        out.append(m.Detection2D(
            header=head, id=det.object_id,
            results=[m.ObjectHypothesisWithPose(hypothesis=m.ObjectHypothesis(class_id=det.label,
                                                                             score=float(det.score)))],
            bbox=m.BoundingBox2D(center=m.Pose2D(position=m.Point2D(x=float(cx), y=float(cy)), theta=0.0),
                                 size_x=float(b.width), size_y=float(b.height))))
    return m.Detection2DArray(header=head, detections=out)


@dataclass(frozen=True)
class DecodedDetections:
    """What ``detections_from_message`` made of a message.

    Args:
        detections: the detections that passed, in message order.
        dropped: how many were dropped.
        reasons: one short reason per dropped detection, for the log.
    """

    detections: tuple[Detection, ...]
    dropped: int
    reasons: tuple[str, ...]


def _decode_one(det: m.Detection2D, width: int, height: int,
                labels: Optional[Union[Sequence[str], Mapping[int, str]]], source: str) -> Union[Detection, str]:
    """One detection, or the reason it is dropped."""
    if not det.results:
        return "no class hypothesis"
    best = max(det.results, key=lambda r: r.hypothesis.score if math.isfinite(r.hypothesis.score) else -1.0)
    label, score = best.hypothesis.class_id, best.hypothesis.score
    if not math.isfinite(score) or not 0.0 <= score <= 1.0:
        return f"score {score} outside [0, 1]"
    if labels is not None and label.isascii() and label.isdigit():
        index = int(label)
        known = index in labels if isinstance(labels, Mapping) else index < len(labels)
        if not known:
            return f"class id {label} not in the labels"
        label = labels[index]
    if not label:
        return "empty class id"
    c, sx, sy = det.bbox.center, det.bbox.size_x, det.bbox.size_y
    values = (c.position.x, c.position.y, c.theta, sx, sy)
    if not all(math.isfinite(v) for v in values):
        return "non-finite box"
    if sx < 0 or sy < 0:
        return f"negative box size {sx} x {sy}"
    # A rotated box becomes the axis-aligned box around it.
    cos_t, sin_t = abs(math.cos(c.theta)), abs(math.sin(c.theta))
    w, h = sx * cos_t + sy * sin_t, sx * sin_t + sy * cos_t
    box = Box.from_center(c.position.x, c.position.y, w, h).clipped(width, height)
    if box.area <= 0.0:
        return "box empty inside the image"
    return Detection(box=box, label=label, score=float(score), source=source, object_id=det.id)


def detections_from_message(msg: m.Detection2DArray, image_size: tuple[int, int],
                            labels: Optional[Union[Sequence[str], Mapping[int, str]]] = None,
                            source: str = "topic") -> DecodedDetections:
    """The detections of a ``vision_msgs/Detection2DArray``, checked one by one.

    Each detection takes its best-scoring hypothesis. A ``class_id`` that is a number (a
    YOLO class index, as many detector nodes publish) is looked up in ``labels`` when given.
    Boxes are clipped to the image. A detection with no hypothesis, a score outside [0, 1],
    an unknown class index, an empty label, a non-finite or negative box, or nothing left
    after clipping is dropped and counted, never raised: one bad detection must not cost
    the frame's others.

    Args:
        msg: the message.
        image_size: ``(width, height)`` of the image the boxes are in, pixels.
        labels: class names by index (a list, or a mapping from index to name).
        source: written into each ``Detection.source``.

    Returns:
        The detections that passed, how many were dropped and why.

    Raises:
        ConversionError: ``image_size`` is not two positive integers.
    """
    if len(image_size) != 2 or not all(isinstance(v, (int, np.integer)) and v > 0 for v in image_size):
        raise ConversionError(f"image_size must be (width, height) in positive pixels, got {image_size!r}")
    width, height = int(image_size[0]), int(image_size[1])
    results = [_decode_one(det, width, height, labels, source) for det in msg.detections]
    reasons = tuple(r for r in results if isinstance(r, str))
    return DecodedDetections(tuple(r for r in results if not isinstance(r, str)), len(reasons), reasons)
