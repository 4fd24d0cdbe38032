"""The ROS 2 message types this framework publishes or reads, as Cyclone DDS structs.

Why: a stock ROS 2 node must read what we write and we must read what it writes, with no
bridge and no ROS installation. ``rmw_cyclonedds_cpp`` (the RMW layer that puts ROS 2 on
Cyclone DDS) names a message type ``<pkg>::msg::dds_::<Type>_`` and serialises it as plain
CDR; Cyclone matches a writer and a reader on that type name (ROS 2's own type support
carries no XTypes type object), so a struct with the same name, the same fields in the same
order and the same wire types *is* that message on the wire. The fields here are taken from
the ``.msg`` files of the releases we claim (Humble and Jazzy ``common_interfaces``,
``builtin_interfaces``, ``tf2_msgs``, ``rosgraph_msgs``; ``vision_msgs`` 4.1.1, whose
``BoundingBox2D`` centre is a ``vision_msgs/Pose2D`` and whose ``ObjectHypothesis`` has a
string ``class_id``), and ``tests/test_ros2_messages.py`` checks every field and every byte
against ``rosbags``' ROS 2 typestores, which are written independently of ours.

Data representation (read in rmw_cyclonedds_cpp's ``src/serdata.cpp`` and
``src/Serialization.cpp``, the same in 1.3.4 for Humble, 2.2.2 for Jazzy and 3.2.0 for
Rolling): the RMW's sertype allows ``DDS_DATA_REPRESENTATION_FLAG_XCDR1``
only, and its CDR writer (``EncodingVersion::CDR_Legacy``, maximum alignment 8) puts the
4-byte encapsulation header ``00 01 00 00`` (PLAIN_CDR, little endian on a little-endian
host; ``00 00 00 00`` on a big-endian one) before the body, aligning from the end of that
header. A ``@final`` struct with no optional members is XCDR1 by default in the Python
binding, which writes the same header and alignment; ``ros2.qos`` also asks for XCDR1
explicitly, because a reader on the robot accepts nothing else.

Sequences of bytes (``uint8[] data`` of Image and CompressedImage) are ``bytes``: on the
wire the same ``uint32`` length and raw octets as ``sequence<uint8>``, and they deserialise
to one ``bytes`` object instead of a Python list of ints, which ``numpy.frombuffer`` reads
without a copy. Measured on the development host (2 cores), serialise / deserialise: a
640x480 ``32FC1`` depth Image (1.2 MB) 0.29 / 0.18 ms as bytes against 64 / 26 ms as a list;
a 1400x1050 JPEG CompressedImage (quality 90, 0.53 MB) 0.14 / 0.11 ms against 9.6 / 3.7 ms.

Python names are the ROS type names; ``vision_msgs``' ``Pose2D`` is the one ``Pose2D`` here.
Defaults follow the ``.msg`` defaults (zero, empty, a unit quaternion ``w = 1``).

This module does not use ``from __future__ import annotations``: the binding resolves field
types from the annotations themselves and cannot resolve builtins such as ``str`` from a
string.
"""

import re
from dataclasses import dataclass, field
from typing import List

from ros2 import INSTALL_HINT

try:
    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl.annotations import final
    from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint32
except ImportError as error:  # the optional extra is not installed
    raise ImportError(f"the ROS 2 robot needs the Cyclone DDS binding: {INSTALL_HINT}") from error


def _describe_bytes_as_sequence_of_uint8() -> None:
    """Lets a ``bytes`` field (``uint8[] data`` of images) be a topic's type.

    cyclonedds serialises ``bytes`` exactly as ``sequence<uint8>`` (a length, then the bytes)
    and deserialises it to one ``bytes`` object, where ``sequence[uint8]`` makes a Python
    list of ints (64 ms against 0.3 ms to serialise a 640x480 depth image here). But its
    XTypes builder, which describes a topic's type in discovery, knows no ``bytes`` and
    refuses to create the topic. Describing ``bytes`` as ``sequence<uint8>`` there is what
    the wire carries (rmw_cyclonedds sends no type information and matches on the name).
    """
    import typing

    from cyclonedds.idl import _xt_builder

    builder = _xt_builder.XTBuilder
    if getattr(builder, "_treehound_bytes", False):
        return
    as_sequence = typing.get_args(sequence[uint8])[1]
    identifier = builder._xt_type_identifier.__func__
    descriptive = builder._impl_xt_is_fully_descriptive.__func__

    def type_identifier(cls, name, entity, minimal):  # type: ignore[no-untyped-def]
        return identifier(cls, name, as_sequence if entity is bytes else entity, minimal)

    def fully_descriptive(cls, entity):  # type: ignore[no-untyped-def]
        return descriptive(cls, as_sequence if entity is bytes else entity)

    builder._xt_type_identifier = classmethod(type_identifier)
    builder._impl_xt_is_fully_descriptive = classmethod(fully_descriptive)
    builder._treehound_bytes = True


_describe_bytes_as_sequence_of_uint8()


def _zeros(n: int):
    """A default factory for a fixed array of ``n`` float64 zeros."""
    return field(default_factory=lambda: [0.0] * n)


def _new(cls):
    """A default factory for a nested message."""
    return field(default_factory=cls)


# --- builtin_interfaces, std_msgs, rosgraph_msgs -------------------------------------------


@final
@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    """builtin_interfaces/msg/Time: seconds and nanoseconds (``nanosec`` < 1e9)."""

    sec: int32 = 0
    nanosec: uint32 = 0


@final
@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    """std_msgs/msg/Header: a stamp and the frame the data is in."""

    stamp: Time = _new(Time)
    frame_id: str = ""


@final
@dataclass
class String(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    """std_msgs/msg/String."""

    data: str = ""


@final
@dataclass
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    """rosgraph_msgs/msg/Clock: the simulated time on ``/clock``."""

    clock: Time = _new(Time)


# --- geometry_msgs -------------------------------------------------------------------------


@final
@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    """geometry_msgs/msg/Vector3."""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@final
@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    """geometry_msgs/msg/Point."""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@final
@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    """geometry_msgs/msg/Quaternion (``x, y, z, w``; the .msg default is the identity)."""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@final
@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    """geometry_msgs/msg/Pose."""

    position: Point = _new(Point)
    orientation: Quaternion = _new(Quaternion)


@final
@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    """geometry_msgs/msg/PoseWithCovariance (row-major 6x6 covariance)."""

    pose: Pose = _new(Pose)
    covariance: array[float64, 36] = _zeros(36)


@final
@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    """geometry_msgs/msg/Twist."""

    linear: Vector3 = _new(Vector3)
    angular: Vector3 = _new(Vector3)


@final
@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    """geometry_msgs/msg/TwistWithCovariance (row-major 6x6 covariance)."""

    twist: Twist = _new(Twist)
    covariance: array[float64, 36] = _zeros(36)


@final
@dataclass
class TwistStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TwistStamped_"):
    """geometry_msgs/msg/TwistStamped."""

    header: Header = _new(Header)
    twist: Twist = _new(Twist)


@final
@dataclass
class PointStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PointStamped_"):
    """geometry_msgs/msg/PointStamped."""

    header: Header = _new(Header)
    point: Point = _new(Point)


@final
@dataclass
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    """geometry_msgs/msg/Transform."""

    translation: Vector3 = _new(Vector3)
    rotation: Quaternion = _new(Quaternion)


@final
@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    """geometry_msgs/msg/TransformStamped: ``child_frame_id`` expressed in ``header.frame_id``."""

    header: Header = _new(Header)
    child_frame_id: str = ""
    transform: Transform = _new(Transform)


@final
@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    """tf2_msgs/msg/TFMessage: what ``/tf`` and ``/tf_static`` carry."""

    transforms: sequence[TransformStamped] = field(default_factory=list)


# --- sensor_msgs, nav_msgs -----------------------------------------------------------------


@final
@dataclass
class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    """sensor_msgs/msg/Image (``data`` is ``uint8[]``, held as ``bytes``)."""

    header: Header = _new(Header)
    height: uint32 = 0
    width: uint32 = 0
    encoding: str = ""
    is_bigendian: uint8 = 0
    step: uint32 = 0
    data: bytes = b""


@final
@dataclass
class CompressedImage(IdlStruct, typename="sensor_msgs::msg::dds_::CompressedImage_"):
    """sensor_msgs/msg/CompressedImage (``data`` is ``uint8[]``, held as ``bytes``)."""

    header: Header = _new(Header)
    format: str = ""
    data: bytes = b""


@final
@dataclass
class RegionOfInterest(IdlStruct, typename="sensor_msgs::msg::dds_::RegionOfInterest_"):
    """sensor_msgs/msg/RegionOfInterest (all zero means the full image)."""

    x_offset: uint32 = 0
    y_offset: uint32 = 0
    height: uint32 = 0
    width: uint32 = 0
    do_rectify: bool = False


@final
@dataclass
class CameraInfo(IdlStruct, typename="sensor_msgs::msg::dds_::CameraInfo_"):
    """sensor_msgs/msg/CameraInfo (``k`` 3x3, ``r`` 3x3, ``p`` 3x4, all row-major)."""

    header: Header = _new(Header)
    height: uint32 = 0
    width: uint32 = 0
    distortion_model: str = ""
    d: sequence[float64] = field(default_factory=list)
    k: array[float64, 9] = _zeros(9)
    r: array[float64, 9] = _zeros(9)
    p: array[float64, 12] = _zeros(12)
    binning_x: uint32 = 0
    binning_y: uint32 = 0
    roi: RegionOfInterest = _new(RegionOfInterest)


@final
@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    """nav_msgs/msg/Odometry: pose in ``header.frame_id``, twist in ``child_frame_id``."""

    header: Header = _new(Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = _new(PoseWithCovariance)
    twist: TwistWithCovariance = _new(TwistWithCovariance)


# --- vision_msgs 4.x -----------------------------------------------------------------------


@final
@dataclass
class Point2D(IdlStruct, typename="vision_msgs::msg::dds_::Point2D_"):
    """vision_msgs/msg/Point2D: pixels, x right, y down."""

    x: float64 = 0.0
    y: float64 = 0.0


@final
@dataclass
class Pose2D(IdlStruct, typename="vision_msgs::msg::dds_::Pose2D_"):
    """vision_msgs/msg/Pose2D: a pixel position and a rotation (radians, counter-clockwise)."""

    position: Point2D = _new(Point2D)
    theta: float64 = 0.0


@final
@dataclass
class BoundingBox2D(IdlStruct, typename="vision_msgs::msg::dds_::BoundingBox2D_"):
    """vision_msgs/msg/BoundingBox2D: centre pose and full size, in pixels."""

    center: Pose2D = _new(Pose2D)
    size_x: float64 = 0.0
    size_y: float64 = 0.0


@final
@dataclass
class ObjectHypothesis(IdlStruct, typename="vision_msgs::msg::dds_::ObjectHypothesis_"):
    """vision_msgs/msg/ObjectHypothesis: a class id (a string since 4.0) and a score."""

    class_id: str = ""
    score: float64 = 0.0


@final
@dataclass
class ObjectHypothesisWithPose(IdlStruct, typename="vision_msgs::msg::dds_::ObjectHypothesisWithPose_"):
    """vision_msgs/msg/ObjectHypothesisWithPose."""

    hypothesis: ObjectHypothesis = _new(ObjectHypothesis)
    pose: PoseWithCovariance = _new(PoseWithCovariance)


@final
@dataclass
class Detection2D(IdlStruct, typename="vision_msgs::msg::dds_::Detection2D_"):
    """vision_msgs/msg/Detection2D: class hypotheses and a box (``id`` may be empty)."""

    header: Header = _new(Header)
    results: sequence[ObjectHypothesisWithPose] = field(default_factory=list)
    bbox: BoundingBox2D = _new(BoundingBox2D)
    id: str = ""


@final
@dataclass
class Detection2DArray(IdlStruct, typename="vision_msgs::msg::dds_::Detection2DArray_"):
    """vision_msgs/msg/Detection2DArray: what a 2-D detector publishes for one image."""

    header: Header = _new(Header)
    detections: sequence[Detection2D] = field(default_factory=list)


#: Every message type defined here, in the order above.
ALL_TYPES: List[type] = [
    Time, Header, String, Clock,
    Vector3, Point, Quaternion, Pose, PoseWithCovariance, Twist, TwistWithCovariance,
    TwistStamped, PointStamped, Transform, TransformStamped, TFMessage,
    Image, CompressedImage, RegionOfInterest, CameraInfo, Odometry,
    Point2D, Pose2D, BoundingBox2D, ObjectHypothesis, ObjectHypothesisWithPose,
    Detection2D, Detection2DArray,
]

_DDS_TYPENAME = re.compile(r"^([a-z][a-z0-9_]*)::msg::dds_::([A-Z][A-Za-z0-9]*)_$")


def ros_type_name(cls: type) -> str:
    """The ROS 2 name of a message type, from its DDS type name.

    Args:
        cls: a message class here (or any struct named as rmw_cyclonedds names one).

    Returns:
        ``"<pkg>/msg/<Type>"``, e.g. ``"sensor_msgs/msg/CompressedImage"`` for
        ``sensor_msgs::msg::dds_::CompressedImage_``.

    Raises:
        ValueError: the class has no DDS type name of that form.
    """
    name = getattr(cls, "__idl_typename__", None)
    match = _DDS_TYPENAME.match(name) if isinstance(name, str) else None
    if match is None:
        raise ValueError(f"{getattr(cls, '__name__', cls)!r} has no ROS 2 DDS type name "
                         f"'<pkg>::msg::dds_::<Type>_' (it has {name!r})")
    return f"{match.group(1)}/msg/{match.group(2)}"
