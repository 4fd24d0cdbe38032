"""A ROS 2 bag read back as what a robot saw: camera frames, depth, intrinsics, odometry, mount, truth.

Why: robotics teams record ROS 2 bags (MCAP or SQLite storage) and want to judge perception on
them without driving the robot again. ``rosbags`` reads either storage in pure Python; the
messages are decoded with this room's own types (``ros2.messages``, the distro's field lists)
and converters (``ros2.convert``), the same code the live robot runs, so a frame read from a
bag is the frame the live robot would have seen.

Everything is read and checked when the bag is opened: a corrupt file, a bag without a camera,
an unknown or ambiguous camera topic is a :class:`BagError` (a ``ValueError``) before any work.
Frames keep their bytes and are decoded when a caller asks for them. Stamps are the messages'
own header stamps (the robot's clock when it recorded), not the time the recorder wrote them.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np

from perception.types import CameraIntrinsics, Detection, Pose2D, Pose3D
from ros2 import convert
from ros2 import messages as m
from ros2.poses import interpolate_pose, mount_from_tf

#: ROS 2 type name -> (our message class, ``compressed`` or ``raw``) of a colour camera topic.
IMAGE_TYPES = {"sensor_msgs/msg/CompressedImage": (m.CompressedImage, "compressed"),
               "sensor_msgs/msg/Image": (m.Image, "raw")}
#: Encodings of a sensor_msgs/Image that carry depth rather than colour.
DEPTH_ENCODINGS = ("32FC1", "16UC1")
#: The topic the simulator writes its ground truth to (bags the sim wrote).
TRUTH_TOPIC = "/truth/detections"


class BagError(ValueError):
    """The bag cannot be read as a camera recording (missing, corrupt, no or ambiguous camera)."""


@dataclass(frozen=True)
class BagFrame:
    """One camera frame of the bag, decoded on demand.

    Args:
        stamp: the header stamp, seconds.
        raw: the message's CDR bytes.
        kind: ``compressed`` or ``raw`` (CDR of a ROS 2 message), or ``jpeg`` (a bare JPEG).
    """

    stamp: float
    raw: bytes
    kind: str

    def rgb(self) -> np.ndarray:
        """The frame as ``(H, W, 3) uint8`` RGB."""
        if self.kind == "compressed":
            return convert.decode_compressed(m.CompressedImage.deserialize(self.raw))
        if self.kind == "jpeg":  # the bare JPEG of a treehound recording's camera channel
            return convert.decode_compressed(m.CompressedImage(format="jpeg", data=self.raw))
        return convert.decode_image(m.Image.deserialize(self.raw))


@dataclass
class CameraBag:
    """What a bag holds for perception, sorted by stamp.

    Attributes:
        path: the bag (a rosbag2 directory, or one ``.mcap``/``.db3`` file).
        camera_topic: the colour camera's topic; ``image_topics`` all the colour image topics.
        frames: the camera frames.
        depth: ``(stamp, raw)`` of the depth images (empty: a monocular bag).
        intrinsics: from the first ``sensor_msgs/CameraInfo`` (None: the bag has none).
        odometry: ``(stamp, Pose2D)`` from ``nav_msgs/Odometry`` (empty: none).
        mount: the camera's optical frame on the base from ``/tf_static`` (None: none).
        truth: ``(stamp, raw)`` of the sim's ``/truth/detections`` (empty: not a sim bag).
        commands: how many ``/cmd_vel`` messages the bag holds (for the summary).
    """

    path: Path
    camera_topic: str
    image_topics: list[str]
    frames: list[BagFrame]
    depth: list[tuple[float, bytes]] = field(default_factory=list)
    intrinsics: Optional[CameraIntrinsics] = None
    odometry: list[tuple[float, Pose2D]] = field(default_factory=list)
    mount: Optional[Pose3D] = None
    truth: list[tuple[float, bytes]] = field(default_factory=list)
    commands: int = 0

    @property
    def start(self) -> float:
        """The first frame's stamp."""
        return self.frames[0].stamp

    @property
    def end(self) -> float:
        """The last frame's stamp."""
        return self.frames[-1].stamp

    def frame_at(self, stamp: float) -> Optional[int]:
        """Index of the latest frame stamped at or before ``stamp`` (None before the first)."""
        i = bisect.bisect_right([f.stamp for f in self.frames], stamp + 1e-9) - 1
        return i if i >= 0 else None

    def depth_for(self, stamp: float, tolerance_s: float = 0.02) -> Optional[np.ndarray]:
        """The depth image (metres, float32) stamped within ``tolerance_s`` of ``stamp``, or None."""
        best = _nearest(self.depth, stamp, tolerance_s)
        if best is None:
            return None
        image = m.Image.deserialize(best)
        depth = np.frombuffer(bytes(image.data), dtype=np.float32 if image.encoding == "32FC1" else np.uint16)
        depth = depth.reshape(image.height, image.width).astype(np.float32)
        return depth if image.encoding == "32FC1" else depth / 1000.0

    def pose_at(self, stamp: float) -> Optional[Pose2D]:
        """The base's odometry pose at ``stamp`` (interpolated; held at the ends), or None without odometry."""
        if not self.odometry:
            return None
        stamps = [s for s, _ in self.odometry]
        i = bisect.bisect_right(stamps, stamp)
        if i == 0:
            return self.odometry[0][1]
        if i >= len(stamps):
            return self.odometry[-1][1]
        return interpolate_pose(self.odometry[i - 1:i + 1], stamp)  # type: ignore[arg-type]

    def truth_for(self, stamp: float, image_size: tuple[int, int], tolerance_s: float = 0.02
                  ) -> Optional[tuple[Detection, ...]]:
        """The sim's ground-truth boxes for the frame at ``stamp``, or None when there are none for it."""
        best = _nearest(self.truth, stamp, tolerance_s)
        if best is None:
            return None
        return convert.detections_from_message(m.Detection2DArray.deserialize(best), image_size,
                                               source="truth").detections


def _nearest(items: list[tuple[float, Any]], stamp: float, tolerance_s: float) -> Any:
    if not items:
        return None
    stamps = [s for s, _ in items]
    i = bisect.bisect_left(stamps, stamp)
    candidates = [j for j in (i - 1, i) if 0 <= j < len(items)]
    j = min(candidates, key=lambda k: abs(stamps[k] - stamp))
    return items[j][1] if abs(stamps[j] - stamp) <= tolerance_s else None


def _stamp(message: Any) -> float:
    return convert.stamp_to_seconds(message.header.stamp)


def choose_camera(image_topics: dict[str, str], camera_topic: Optional[str]) -> str:
    """The colour camera topic: the one asked for, or the only colour image topic.

    Args:
        image_topics: colour image topic -> ROS type of the bag.
        camera_topic: the topic asked for (None: find it by type).

    Raises:
        BagError: the topic asked for is not a colour image topic of the bag, the bag has none,
            or it has several and none was asked for (the message lists them).
    """
    listed = ", ".join(sorted(image_topics)) or "none"
    if camera_topic is not None:
        if camera_topic not in image_topics:
            raise BagError(f"the bag has no image topic {camera_topic!r} (its image topics: {listed})")
        return camera_topic
    if not image_topics:
        raise BagError("the bag has no camera topic (no sensor_msgs/CompressedImage or colour sensor_msgs/Image)")
    if len(image_topics) > 1:
        raise BagError(f"the bag has several camera topics ({listed}): choose one with --camera-topic")
    return next(iter(image_topics))


def open_bag(path: "str | Path", camera_topic: Optional[str] = None) -> CameraBag:
    """Reads a ROS 2 bag's camera, depth, camera info, odometry, ``/tf_static`` and truth.

    Args:
        path: a rosbag2 directory (``metadata.yaml`` beside its storage), or one ``.mcap``/``.db3`` file.
        camera_topic: the colour camera topic (default: the bag's only one).

    Returns:
        The :class:`CameraBag`.

    Raises:
        BagError: the path is missing or not a bag, the bag is corrupt, or it has no usable
            camera (see :func:`choose_camera`); also when no frame on it can be decoded.
    """
    from rosbags.rosbag2 import Reader

    path = Path(path)
    if not path.exists():
        raise BagError(f"no such bag: {path}")
    try:
        with Reader(path) as reader:
            kinds = {c.topic: c.msgtype for c in reader.connections}
            colour = {t: k for t, k in kinds.items() if k in IMAGE_TYPES}
            raw = {t: list(_raw(reader, t)) for t in kinds}
    except BagError:
        raise
    except Exception as error:  # rosbags raises its own errors, and zstd/sqlite/struct ones for a damaged file
        raise BagError(f"{path} is not a readable ROS 2 bag ({type(error).__name__}: "
                       f"{str(error).strip().splitlines()[0] if str(error).strip() else 'unreadable'})") from None
    # A sensor_msgs/Image of a depth encoding is not a colour camera (the sim writes one).
    for topic in [t for t, k in colour.items() if k == "sensor_msgs/msg/Image" and raw[t]]:
        if _decode(m.Image, raw[topic][0], topic).encoding in DEPTH_ENCODINGS:
            del colour[topic]
    chosen = choose_camera(colour, camera_topic)
    cls, kind = IMAGE_TYPES[colour[chosen]]
    frames = sorted((BagFrame(_stamp(_decode(cls, data, chosen)), data, kind) for data in raw[chosen]),
                    key=lambda f: f.stamp)
    if not frames:
        raise BagError(f"the bag's camera topic {chosen} holds no messages")
    try:
        frames[0].rgb()
    except Exception as error:
        raise BagError(f"the first frame on {chosen} cannot be decoded: {error}") from None
    bag = CameraBag(path=path, camera_topic=chosen, image_topics=sorted(colour), frames=frames)
    for topic, kind_name in kinds.items():
        data = raw[topic]
        if kind_name == "sensor_msgs/msg/Image" and topic not in colour and data:
            bag.depth = sorted(((_stamp(_decode(m.Image, d, topic)), d) for d in data), key=lambda e: e[0])
        elif kind_name == "sensor_msgs/msg/CameraInfo" and data and bag.intrinsics is None:
            bag.intrinsics = convert.intrinsics_from_camera_info(_decode(m.CameraInfo, data[0], topic))
        elif kind_name == "nav_msgs/msg/Odometry":
            odometry = [_decode(m.Odometry, d, topic) for d in data]
            bag.odometry = sorted(((_stamp(o), convert.pose2d_from_odometry(o)) for o in odometry),
                                  key=lambda e: e[0])
        elif topic == "/tf_static" and kind_name == "tf2_msgs/msg/TFMessage":
            bag.mount = _mount(data, frames[0], kind)
        elif topic == TRUTH_TOPIC and kind_name == "vision_msgs/msg/Detection2DArray":
            bag.truth = sorted(((_stamp(_decode(m.Detection2DArray, d, topic)), d) for d in data), key=lambda e: e[0])
        elif kind_name in ("geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped"):
            bag.commands += len(data)
    return bag


def _raw(reader: Any, topic: str) -> Any:
    connections = [c for c in reader.connections if c.topic == topic]
    for _, _, data in reader.messages(connections=connections):
        yield bytes(data)


def _decode(cls: type, data: bytes, topic: str) -> Any:
    try:
        return cls.deserialize(data)  # type: ignore[attr-defined]
    except Exception as error:
        raise BagError(f"a message on {topic} cannot be decoded as {m.ros_type_name(cls)}: "
                       f"{type(error).__name__}") from None


def _mount(data: list[bytes], first: BagFrame, kind: str) -> Optional[Pose3D]:
    """The camera's frame on ``base_link`` from the bag's static transforms (the camera's frame id)."""
    links: dict[str, tuple[str, Pose3D]] = {}
    for d in data:
        for t in _decode(m.TFMessage, d, "/tf_static").transforms:
            links[t.child_frame_id] = (t.header.frame_id, convert.pose3d_from_transform(t.transform))
    cls = m.CompressedImage if kind == "compressed" else m.Image
    camera_frame = cls.deserialize(first.raw).header.frame_id  # type: ignore[attr-defined]
    return mount_from_tf(links, "base_link", camera_frame)
