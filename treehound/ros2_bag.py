"""``treehound run --bag PATH``: a simulated run written as a ROS 2 bag (SIMULATION).

Why: perception is judged on what a robot saw, and robotics teams keep what a robot saw as
ROS 2 bags. A bag the sim writes is a real bag (ROS 2 message types, CDR bytes as
``rmw_cyclonedds_cpp`` puts them on the wire, rosbag2 layout) whose truth is known, so every
test, and ``treehound perceive``, has one to read and score against.

What is in it, on the topics the ``sim`` robot config serves (``ros2/configs/sim.yaml``), one
message per topic per tick (the tick rate, 10 Hz by default), all stamped with robot (sim)
time, the bag's log time equal to the header stamp:

* the camera (JPEG ``sensor_msgs/CompressedImage``), its depth (``sensor_msgs/Image`` 32FC1
  metres; left out on a monocular run) and ``sensor_msgs/CameraInfo``: the frame of the tick,
  which is the frame the tree looked at (a run renders one every tick); a channel the run did
  not render (colour under the ground-truth detector, segmentation under YOLO) is rendered
  beside the run's, as the recorder does, with the camera's frame count left as it was;
* ``nav_msgs/Odometry`` (``odom`` -> ``base_link``: the trace's pose, the base's velocity);
* ``geometry_msgs/Twist`` on the command topic: the command the base got this tick (the mux's
  output, within the base's limits);
* ``rosgraph_msgs/Clock``, and the camera's mount on ``/tf_static`` once, at the first tick;
* ``/truth/detections`` (``vision_msgs/Detection2DArray``): the simulator's ground truth of
  the same frame, one box per visible object from its segmentation (the thresholds of
  ``sim.truth_detector``, without its noise and misses), label = the object's class,
  ``id`` = its name, score 1.

The bag observes and never changes the run: it reads state after the tick, draws no random
number of the run's (the depth noise of a frame it renders itself comes from its own
generator) and the trace hash is the same with and without it.

Layout, chosen by the path (a bag is never overwritten; an existing path is refused):
``NAME.mcap`` is one MCAP file (ROS 2 profile, zstd chunks) and ``NAME.db3`` one SQLite3 file,
each what ``rosbags.rosbag2.Reader`` and Foxglove open directly; any other path is a rosbag2
folder (``metadata.yaml`` and ``NAME.mcap``, metadata version 9), what ``ros2 bag record -s
mcap -o NAME`` writes. Message definitions are Humble's (``common_interfaces`` are the same in
Jazzy) and vision_msgs 4.1.1's.

Needs ``rosbags`` and the Cyclone DDS binding (``pip install 'treehound[ros2]'``), imported
only when a bag is opened. This module joins ``sim`` and ``ros2``, so it is the application's.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from ros2 import INSTALL_HINT
from treehound.usage import UsageError

#: The simulator's ground truth, beside the topics the robot config serves.
TRUTH_TOPIC = "/truth/detections"
TF_STATIC_TOPIC = "/tf_static"
ODOMETRY_FRAME = "odom"
#: vision_msgs 4.1.1 (Apache-2.0), the fields of its released ``.msg`` files (comments left out:
#: a bag's message definition and its RIHS01 hash hold the fields only).
VISION_MSGS = {
    "Point2D": "float64 x\nfloat64 y",
    "Pose2D": "vision_msgs/Point2D position\nfloat64 theta",
    "BoundingBox2D": "vision_msgs/Pose2D center\nfloat64 size_x\nfloat64 size_y",
    "ObjectHypothesis": "string class_id\nfloat64 score",
    "ObjectHypothesisWithPose": "ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose",
    "Detection2D": "std_msgs/Header header\nObjectHypothesisWithPose[] results\nBoundingBox2D bbox\nstring id",
    "Detection2DArray": "std_msgs/Header header\nDetection2D[] detections",
}
_SUFFIX_STORAGE = {".mcap": "mcap", ".db3": "sqlite3"}


class BagPathError(UsageError):
    """A ``--bag`` path no bag can be written at (it exists, or its folder is missing or read-only)."""


def bag_layout(path: "str | Path") -> tuple[str, bool]:
    """The storage and layout a bag path asks for.

    Returns:
        ``(storage, single_file)``: ``("mcap", True)`` for ``*.mcap``, ``("sqlite3", True)`` for
        ``*.db3``, ``("mcap", False)`` (a rosbag2 folder) for anything else.
    """
    storage = _SUFFIX_STORAGE.get(Path(path).suffix.lower())
    return (storage, True) if storage else ("mcap", False)


def check_bag_path(path: "str | Path") -> Path:
    """Checks, before the world is built, that a new bag can be written at ``path``.

    Raises:
        BagPathError: the path exists (a bag is never overwritten), or its folder is missing or
            not writable.
    """
    path = Path(path)
    if path.exists() or path.is_symlink():
        raise BagPathError(f"--bag {path}: exists already (a bag is never overwritten; remove it or name another)")
    if not path.name:
        raise BagPathError(f"--bag {path}: names no file or folder")
    from treehound.cli_checks import check_parent_folder

    check_parent_folder(path, "--bag", BagPathError)
    return path


def _rosbags() -> Any:
    try:
        import rosbags.rosbag2  # noqa: F401
        import rosbags.typesys  # noqa: F401
    except ImportError as error:
        raise ImportError(f"writing a ROS 2 bag needs rosbags: {INSTALL_HINT}") from error
    import rosbags

    return rosbags


@lru_cache(maxsize=1)
def bag_typestore() -> Any:
    """rosbags' ROS 2 Humble typestore with vision_msgs 4.1.1 registered (the bag's definitions)."""
    _rosbags()
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    typestore = get_typestore(Stores.ROS2_HUMBLE)
    types: dict = {}
    for name, text in VISION_MSGS.items():
        types.update(get_types_from_msg(text, f"vision_msgs/msg/{name}"))
    typestore.register(types)
    return typestore


def _qos(reliable: bool, depth: int, transient_local: bool = False) -> Any:
    """A profile as rosbag2 records one offered (the same profiles ``treehound sim-robot`` offers)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    infinite = QosTime(0x7FFFFFFF, 0xFFFFFFFF)
    return Qos(QosHistory.KEEP_LAST, depth, QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE, infinite, infinite,
               QosLiveliness.AUTOMATIC, infinite, False)


def frame_channels(robot: Any, rng: np.random.Generator) -> tuple[np.ndarray, Optional[np.ndarray], np.ndarray]:
    """The colour, depth and segmentation of the robot's current frame, without changing the run.

    What the run rendered this step is taken as it is (its depth with the run's noise); what it
    did not is rendered beside it, the camera's frame count restored, and a depth the run never
    made gets the camera's noise model from ``rng``, never from the robot's generator.

    Returns:
        ``(rgb, depth or None on a monocular robot, segmentation)``.
    """
    frame = robot.rendered_channels()
    rgb, depth, seg = frame.get("rgb"), frame.get("depth"), frame.get("segmentation")
    camera = robot.camera
    counted = camera.frames
    raw = None
    try:
        if rgb is None:
            rgb, raw = camera.render_rgbd(robot.data)
        if seg is None:
            seg, raw = camera.render_segmentation_depth(robot.data)
    finally:
        camera.frames = counted
    if depth is None and robot.depth and raw is not None:
        depth = raw
        if robot.depth_noise > 0.0:
            noise = rng.standard_normal(raw.shape).astype(np.float32)
            depth = raw + noise * np.float32(robot.depth_noise) * raw * raw
    return rgb, (depth if robot.depth else None), seg


def truth_detections(robot: Any, segmentation: np.ndarray) -> list:
    """The ground truth of a frame: one noise-free box per visible object, label = its class."""
    from perception.types import Detection
    from sim.truth_detector import boxes_from_segmentation, object_geoms

    classes = {o.name: o.cls for o in robot.scenario.objects}
    found = boxes_from_segmentation(segmentation, object_geoms(robot.geom_names))
    return [Detection(box=box, label=classes.get(name, ""), score=1.0, source="truth", object_id=name)
            for name, (box, _) in sorted(found.items())]


class BagWriter:
    """Writes one simulated run as a ROS 2 bag (see the module docstring for what and why).

    Args:
        path: the bag (checked with :func:`check_bag_path`; nothing is created until the first tick).
        jpeg_quality: the camera topic's JPEG quality.
        seed: seeds the depth noise of frames the bag renders itself.

    Use: :meth:`attach` wraps the runner's ``on_tick`` and robot factory; :meth:`close` always
    (idempotent). A failed write stops the bag, never the run, and is kept in ``error``.
    """

    def __init__(self, path: "str | Path", jpeg_quality: int = 90, seed: int = 0) -> None:
        self.path = Path(path)
        self.storage, self.single_file = bag_layout(self.path)
        self.jpeg_quality = int(jpeg_quality)
        self.rng = np.random.default_rng(seed)
        from ros2.config import load_robot_config

        self.config = load_robot_config("sim")
        self.robot: Any = None
        self.writer: Any = None
        self.connections: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self.frames = 0
        self.error: Optional[str] = None
        self._closed = False

    @property
    def _folder(self) -> Path:
        """Where rosbags writes: the bag itself, or a folder beside the single file, moved at close."""
        return self.path.with_name(f".{self.path.name}.partial") if self.single_file else self.path

    def attach(self, on_tick: Optional[Callable[[int, Any], None]], robot_factory: Optional[Callable[[Any, int], Any]]
               ) -> tuple[Callable[[int, Any], None], Callable[[Any, int], Any]]:
        """``(on_tick, robot_factory)`` for :func:`sim.episode.run_episode` that also write the bag."""
        def factory(scenario: Any, seed: int) -> Any:
            from sim.robot import SimRobot

            self.robot = robot_factory(scenario, seed) if robot_factory is not None else SimRobot(scenario, seed=seed)
            return self.robot

        def both(tick: int, root: Any) -> None:
            self.on_tick(tick, root)
            if on_tick is not None:
                on_tick(tick, root)
        return both, factory

    def _open(self) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

        from ros2 import messages as m

        writer = Writer(self._folder, version=9,
                        storage_plugin=StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3)
        if self.storage == "mcap":  # zstd chunks inside the MCAP file: no metadata.yaml needed to read them
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        writer.set_custom_data("treehound.scenario", self.robot.scenario.name)
        writer.set_custom_data("treehound.truth_topic", TRUTH_TOPIC)
        writer.open()
        self.writer = writer
        c = self.config
        sensor, default = _qos(False, 5), _qos(True, 10)
        topics = [(c.camera.topic, m.CompressedImage, sensor), (c.camera.info_topic, m.CameraInfo, sensor),
                  (c.odometry_topic, m.Odometry, sensor), (c.command.topic, m.Twist, default),
                  (c.clock.topic, m.Clock, _qos(False, 1)), (TF_STATIC_TOPIC, m.TFMessage, _qos(True, 1, True)),
                  (TRUTH_TOPIC, m.Detection2DArray, default)]
        if self.robot.depth:
            topics.insert(1, (c.camera.depth_topic, m.Image, sensor))
        store = bag_typestore()
        for topic, cls, qos in topics:
            self.connections[topic] = writer.add_connection(topic, m.ros_type_name(cls), typestore=store,
                                                            offered_qos_profiles=[qos])
            self.counts[topic] = 0

    def _write(self, topic: str, ns: int, message: Any) -> None:
        self.writer.write(self.connections[topic], ns, message.serialize())
        self.counts[topic] += 1

    def on_tick(self, tick: int, root: Any) -> None:
        """Writes one tick (see the module docstring); the first failure stops the bag, not the run."""
        if self.error is not None or self._closed:
            return
        try:
            self._write_tick()
        except Exception as error:
            self.error = f"bag stopped: {type(error).__name__}: {error}"

    def _write_tick(self) -> None:
        from ros2 import convert, messages as m

        robot, c = self.robot, self.config
        if robot is None:
            raise RuntimeError("the bag's robot factory was not used (BagWriter.attach)")
        first = self.writer is None
        if first:
            self._open()
        now = robot.now()
        ns = convert.stamp_to_nanoseconds(convert.seconds_to_stamp(now))
        frame_id = c.mount.camera_frame
        self._write(c.clock.topic, ns, m.Clock(convert.seconds_to_stamp(now)))
        if first:
            mount = convert.transform_stamped(robot.camera_on_base(), now, c.mount.base_frame, frame_id)
            self._write(TF_STATIC_TOPIC, ns, m.TFMessage([mount]))
        self._write(c.odometry_topic, ns, convert.odometry_message(robot.pose(), robot.velocity(), now,
                                                                   ODOMETRY_FRAME, c.mount.base_frame))
        self._write(c.command.topic, ns, convert.twist_message(robot.last_command))
        rgb, depth, seg = frame_channels(robot, self.rng)
        self._write(c.camera.topic, ns, convert.encode_compressed(rgb, now, frame_id, self.jpeg_quality))
        if depth is not None and c.camera.depth_topic in self.connections:
            self._write(c.camera.depth_topic, ns, convert.encode_depth(np.asarray(depth, dtype=np.float32), now,
                                                                       frame_id))
        self._write(c.camera.info_topic, ns, convert.camera_info_from_intrinsics(robot.intrinsics, now, frame_id))
        self._write(TRUTH_TOPIC, ns, convert.detections_message(truth_detections(robot, seg), now, frame_id))
        self.frames += 1

    def close(self) -> None:
        """Finishes the bag (idempotent): metadata written, a single file moved into place."""
        if self._closed:
            return
        self._closed = True
        if self.writer is None:
            return
        try:
            self.writer.close()
            if self.single_file:
                folder = self._folder
                (folder / f"{folder.name}{self.path.suffix}").replace(self.path)
                shutil.rmtree(folder)
        except Exception as error:
            self.error = self.error or f"closing the bag failed: {type(error).__name__}: {error}"

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def open_bag(path: "str | Path", jpeg_quality: int = 90, seed: int = 0) -> BagWriter:
    """A :class:`BagWriter` for ``path``, checked before the world is built.

    Raises:
        BagPathError: see :func:`check_bag_path`.
        ImportError: rosbags or the Cyclone DDS binding is missing (names ``pip install 'treehound[ros2]'``).
    """
    path = check_bag_path(path)
    _rosbags()
    try:
        import ros2.messages  # noqa: F401
    except ImportError as error:
        raise ImportError(f"writing a ROS 2 bag needs the Cyclone DDS binding: {INSTALL_HINT}") from error
    if isinstance(jpeg_quality, bool) or not isinstance(jpeg_quality, int) or not 1 <= jpeg_quality <= 100:
        raise ValueError(f"jpeg_quality must be in 1..100, got {jpeg_quality!r}")
    return BagWriter(path, jpeg_quality=jpeg_quality, seed=seed)


# ---------------------------------------------------------------------- the command line


def add_bag_argument(parser: argparse.ArgumentParser) -> None:
    """``--bag PATH`` on ``run``."""
    parser.add_argument("--bag", default=None, metavar="PATH",
                        help="also write the run as a ROS 2 bag: camera, depth, camera_info, odometry, cmd_vel, "
                             "clock, tf_static and the sim's truth boxes (PATH.mcap or PATH.db3: one file; "
                             "other: a rosbag2 folder); never overwrites")


def bag_option(ns: argparse.Namespace) -> Optional[BagWriter]:
    """The ``--bag`` of a parsed command line, checked (None without one).

    Raises:
        UsageError: a bad path, ``--robot ros2`` (its bag is ``ros2 bag record``'s for now), or
            rosbags missing.
    """
    if getattr(ns, "bag", None) is None:
        return None
    if getattr(ns, "robot", "sim") == "ros2":
        raise UsageError("--bag is for --robot sim for now (record a ROS 2 robot with 'ros2 bag record')")
    try:
        return open_bag(ns.bag, seed=getattr(ns, "seed", 0))
    except ImportError as error:
        raise UsageError(str(error)) from None


def close_bag(bag: Optional[BagWriter]) -> None:
    """Closes a bag; a bag that failed is a warning on stderr, never a failed run."""
    if bag is None:
        return
    bag.close()
    if bag.error:
        print(f"treehound: warning: {bag.path}: {bag.error}", file=sys.stderr)
