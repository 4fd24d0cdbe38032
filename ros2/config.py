"""A ROS 2 robot's config: its topics, camera, mount, clock, timeouts and limits, checked in full.

Why: the same trees drive any ROS 2 robot, and what differs between robots is data: which
topic carries the camera and in what encoding, where the camera sits on the base, which
topic takes velocity and how often, which clock to trust, how fast the robot may go. A
mistake there is not a crash but a robot that drives on a stale camera, or publishes on the
topic of the robot's own safety mux. So a config is user input, read within the bounded
reader's limits (:mod:`perception.input_files`: size, YAML nodes and aliases, nesting),
checked against a JSON Schema (:mod:`ros2.config_schema`: types, enums, ranges, no unknown
key) and then by the rules a schema cannot say, before any DDS participant exists. Every
error is one line, ``<file>: <field path>: <what is wrong>``, a :class:`RobotConfigError`.

The schema, field by field, and the shipped configs are documented in ``docs/robot_config.md``.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Mapping, Optional, Union

import numpy as np

from perception.input_files import InputFileError, quote, read_input_data
from perception.params import span
from perception.types import CameraIntrinsics, Pose3D
from ros2.config_schema import DOMAIN_ID_RANGE, schema_error

#: The folder of the shipped configs (package data).
CONFIGS_DIR = Path(__file__).resolve().parent / "configs"
#: The shipped configs, by name: ``load_robot_config("pupper")``.
ROBOT_CONFIGS = ("generic", "pupper", "sim")
#: The suffixes a config file may have (``.json`` is read as JSON, the others as YAML).
CONFIG_SUFFIXES = (".yaml", ".yml", ".json")
_SUFFIX_WORDS = ".yaml, .yml or .json"
#: rmw's longest fully qualified topic name (``RMW_TOPIC_MAX_NAME_LENGTH``: 255 less the DDS prefix).
MAX_TOPIC_CHARS = 247
#: Infrastructure topics no role may use: transforms, logging, parameters.
RESERVED_TOPICS = ("/tf", "/tf_static", "/rosout", "/parameter_events")
#: The monocular speed cap when the config gives none (and the robot's own limit is higher).
DEFAULT_MONOCULAR_MAX_VX = 0.25
#: REP 103 body axes (x forward, y left, z up) to the optical frame (x right, y down, z forward):
#: its columns are the optical axes written in the body frame.
BODY_TO_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


class RobotConfigError(ValueError):
    """A robot config that cannot be read or is wrong: one line naming the file and the field."""


def topic_name_problem(name: str) -> Optional[str]:
    """What makes ``name`` no fully qualified ROS 2 topic name, or None (rmw's rules).

    Args:
        name: a topic such as ``/camera/image_raw``.

    Returns:
        The words of the first rule broken (``"must start with '/'"``), or None.
    """
    if not name:
        return "must not be empty"
    if not name.startswith("/"):
        return "must start with '/' (a fully qualified name)"
    if len(name) > MAX_TOPIC_CHARS:
        return f"must be at most {MAX_TOPIC_CHARS} characters, got {len(name)}"
    bad = re.search(r"[^A-Za-z0-9_/]", name)
    if bad:
        return f"may hold only letters, digits, '_' and '/', got {bad.group()!r} at index {bad.start()}"
    if "//" in name:
        return "must not contain '//'"
    if len(name) > 1 and name.endswith("/"):
        return "must not end with '/'"
    if name == "/":
        return "must name a topic, not only '/'"
    if re.search(r"/[0-9]", name):
        return "no part of the name may start with a digit"
    return None


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """The rotation of fixed-axis roll, pitch, yaw (about x, then y, then z), as tf2's ``setRPY``.

    Returns:
        ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``, shape (3, 3).
    """
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ rx


def optical_on_base(xyz: tuple[float, float, float], rpy: tuple[float, float, float]) -> Pose3D:
    """The camera's optical frame on the base, from its body frame's offset and roll, pitch, yaw.

    Args:
        xyz: the camera's position on the base, metres (x forward, y left, z up).
        rpy: the camera body's roll, pitch and yaw on the base, radians (REP 103: a positive
            pitch looks down).

    Returns:
        The optical frame (x right, y down, z forward) in the base frame, as
        :attr:`perception.types.Observation.camera_pose` expects once composed with the base's pose.
    """
    return Pose3D(position=np.array(xyz, dtype=float), rotation=rpy_matrix(*rpy) @ BODY_TO_OPTICAL)


def mount_fields(optical: Pose3D) -> dict[str, list[float]]:
    """The inverse of :func:`optical_on_base`: a fixed mount's ``xyz`` and ``rpy`` (of the camera's
    body frame; roll, pitch, yaw about fixed x, y, z) for an optical frame on the base."""
    body = optical.rotation @ BODY_TO_OPTICAL.T
    yaw = math.atan2(body[1, 0], body[0, 0])
    pitch = math.asin(max(-1.0, min(1.0, -body[2, 0])))
    roll = math.atan2(body[2, 1], body[2, 2])
    return {"xyz": [float(v) for v in optical.position], "rpy": [roll, pitch, yaw]}


@dataclass(frozen=True, kw_only=True)
class CameraConfig:
    """The camera: ``topic`` (sensor_msgs/CompressedImage or Image), its intrinsics, optional depth."""

    topic: str
    encoding: Literal["compressed", "raw"]
    info_topic: Optional[str] = None
    intrinsics: Optional[CameraIntrinsics] = None
    depth_topic: Optional[str] = None
    frame_rate_hz: float


@dataclass(frozen=True, kw_only=True)
class MountConfig:
    """Where the camera sits on the base: fixed here (``xyz``, ``rpy``) or read from ``/tf_static``."""

    source: Literal["fixed", "tf_static"]
    xyz: Optional[tuple[float, float, float]] = None
    rpy: Optional[tuple[float, float, float]] = None
    base_frame: str = "base_link"
    camera_frame: str = "camera_optical_frame"

    def camera_on_base(self) -> Optional[Pose3D]:
        """The optical frame on the base for a fixed mount (:func:`optical_on_base`); None for tf_static."""
        if self.source != "fixed" or self.xyz is None or self.rpy is None:
            return None
        return optical_on_base(self.xyz, self.rpy)


@dataclass(frozen=True, kw_only=True)
class CommandConfig:
    """The velocity command: geometry_msgs/Twist (or TwistStamped) on ``topic`` at ``rate_hz``."""

    topic: str
    rate_hz: float
    stamped: bool = False
    frame_id: str = "base_link"


@dataclass(frozen=True, kw_only=True)
class ClockConfig:
    """The robot's clock: rosgraph_msgs/Clock on ``topic`` (``clock``) or the messages' stamps."""

    source: Literal["clock", "stamps"]
    topic: str = "/clock"


@dataclass(frozen=True, kw_only=True)
class TimeoutsConfig:
    """Stale streams, startup and clock jumps, seconds of the robot's clock."""

    camera_stale_s: float = 0.5
    odometry_stale_s: float = 0.5
    startup_s: float = 15.0
    clock_jump_back_s: float = 0.05


@dataclass(frozen=True, kw_only=True)
class LimitsConfig:
    """Speed limits: forward m/s, yaw rate rad/s, and the forward cap without depth."""

    max_vx: float
    max_wz: float
    monocular_max_vx: float = DEFAULT_MONOCULAR_MAX_VX


@dataclass(frozen=True, kw_only=True)
class DetectionsConfig:
    """The robot's own detector: vision_msgs/Detection2DArray on ``topic``."""

    topic: str
    labels: Optional[tuple[str, ...]] = None
    max_age_s: float = 0.3
    image_size: Optional[tuple[int, int]] = None


@dataclass(frozen=True, kw_only=True)
class OutputsConfig:
    """What the tree shows: its detections, its target and its status."""

    detections_topic: str = "/treehound/detections"
    target_topic: str = "/treehound/target"
    status_topic: str = "/treehound/status"


@dataclass(frozen=True, kw_only=True)
class RobotConfig:
    """One robot's config, as :func:`load_robot_config` checked it."""

    name: str
    domain_id: Optional[int] = None
    camera: CameraConfig
    mount: MountConfig
    odometry_topic: str
    command: CommandConfig
    forbidden_topics: tuple[str, ...] = ()
    clock: ClockConfig
    timeouts: TimeoutsConfig = field(default_factory=TimeoutsConfig)
    limits: LimitsConfig
    detections: Optional[DetectionsConfig] = None
    outputs: OutputsConfig = field(default_factory=OutputsConfig)

    @property
    def monocular(self) -> bool:
        """No depth stream: ranges come from the ground plane or a known size, speed is capped."""
        return self.camera.depth_topic is None

    def resolved_domain_id(self, environ: Optional[Mapping[str, str]] = None) -> int:
        """The DDS domain: ``domain_id``, else ``ROS_DOMAIN_ID`` from ``environ``, else 0.

        Raises:
            RobotConfigError: ``ROS_DOMAIN_ID`` set to anything but an integer in [0, 232].
        """
        if self.domain_id is not None:
            return self.domain_id
        text = (os.environ if environ is None else environ).get("ROS_DOMAIN_ID", "").strip()
        if not text:
            return 0
        if not re.fullmatch(r"[0-9]{1,3}", text) or not DOMAIN_ID_RANGE[0] <= int(text) <= DOMAIN_ID_RANGE[1]:
            raise RobotConfigError(f"ROS_DOMAIN_ID: expected an integer in {span(*DOMAIN_ID_RANGE)}, got {quote(text)}")
        return int(text)


def _topics(data: dict) -> list[tuple[str, str, bool]]:
    """Every topic a config names for a role: (field path, topic, published by the mission)."""
    camera, outputs = data["camera"], data.get("outputs", {})
    found = [("camera.topic", camera["topic"], False), ("camera.info_topic", camera.get("info_topic"), False),
             ("camera.depth_topic", camera.get("depth_topic"), False), ("odometry_topic", data["odometry_topic"], False),
             ("command.topic", data["command"]["topic"], True)]
    if data["clock"]["source"] == "clock":
        found.append(("clock.topic", data["clock"].get("topic", "/clock"), False))
    if data.get("detections"):
        found.append(("detections.topic", data["detections"]["topic"], False))
    for key in ("detections_topic", "target_topic", "status_topic"):
        found.append((f"outputs.{key}", outputs.get(key, getattr(OutputsConfig, key)), True))
    return [(path, topic, published) for path, topic, published in found if topic is not None]


def _topic_problem(data: dict) -> Optional[tuple[str, str]]:
    """Names, roles and the forbidden list: the first problem as (field path, words), or None."""
    forbidden = list(data.get("forbidden_topics", []))
    named = [(path, topic) for path, topic, _ in _topics(data)]
    named += [(f"forbidden_topics[{i}]", topic) for i, topic in enumerate(forbidden)]
    for path, topic in named:
        problem = topic_name_problem(topic)
        if problem:
            return path, f"{quote(topic)} is no ROS 2 topic name: {problem}"
    for i, topic in enumerate(forbidden):
        if topic in forbidden[:i]:
            return f"forbidden_topics[{i}]", f"{topic} is listed twice"
    seen: dict[str, str] = {}
    for path, topic, published in _topics(data):
        if topic in RESERVED_TOPICS:
            return path, f"{topic} is reserved for ROS 2 itself ({', '.join(RESERVED_TOPICS)})"
        if topic in seen:
            return path, f"{topic} is already {seen[topic]}: one topic, one role"
        if published and topic in forbidden:
            return path, f"{topic} is in forbidden_topics: the mission must never publish there"
        seen[topic] = path
    return None


def _rule_problem(data: dict) -> Optional[tuple[str, str]]:
    """The rules between fields that a schema cannot say: (field path, words), or None."""
    camera, mount, limits = data["camera"], data["mount"], data["limits"]
    if ("info_topic" in camera) == ("intrinsics" in camera):
        got = "both" if "info_topic" in camera else "neither"
        return "camera", f"give exactly one of info_topic (a CameraInfo topic) and intrinsics (fixed), got {got}"
    fixed = camera.get("intrinsics")
    for axis, side in (("cx", "width"), ("cy", "height")):
        if fixed and not fixed[axis] <= fixed[side]:
            return f"camera.intrinsics.{axis}", f"must be in {span(0, fixed[side], 'px')} ({side}), got {quote(fixed[axis])}"
    if mount["source"] == "fixed":
        for key in ("xyz", "rpy"):
            if key not in mount:
                return f"mount.{key}", "required when mount.source is fixed"
    else:
        for key in ("xyz", "rpy"):
            if key in mount:
                return f"mount.{key}", "only for mount.source fixed (tf_static reads the pose from /tf_static)"
        if "camera_frame" not in mount:
            return "mount.camera_frame", "required when mount.source is tf_static (the optical frame to look up)"
    base, optical = mount.get("base_frame", "base_link"), mount.get("camera_frame", "camera_optical_frame")
    if base == optical:
        return "mount.camera_frame", f"must differ from mount.base_frame ({quote(base)})"
    if data["clock"]["source"] == "stamps" and "topic" in data["clock"]:
        return "clock.topic", "only for clock.source clock (with stamps no clock topic is read)"
    stale = data.get("timeouts", {}).get("camera_stale_s", TimeoutsConfig.camera_stale_s)
    if stale < 2.0 / camera["frame_rate_hz"]:
        return ("timeouts.camera_stale_s", f"must be at least two frame periods (2 / camera.frame_rate_hz = "
                f"{2.0 / camera['frame_rate_hz']:g} s), got {quote(stale)}")
    if limits.get("monocular_max_vx", -math.inf) > limits["max_vx"]:
        return "limits.monocular_max_vx", f"must be <= limits.max_vx ({limits['max_vx']:g}), got {quote(limits['monocular_max_vx'])}"
    return _topic_problem(data)


def _tuple(value: Any) -> Any:
    return None if value is None else tuple(value)


def _floats(value: Any) -> Optional[tuple[float, ...]]:
    return None if value is None else tuple(float(v) for v in value)


def _build(data: dict) -> RobotConfig:
    """The dataclasses of a checked document (defaults for what it leaves out)."""
    camera, mount, limits, detections = data["camera"], data["mount"], data["limits"], data.get("detections")
    intrinsics = camera.get("intrinsics")
    return RobotConfig(
        name=data["name"], domain_id=data.get("domain_id"),
        camera=CameraConfig(
            topic=camera["topic"], encoding=camera["encoding"], info_topic=camera.get("info_topic"),
            intrinsics=None if intrinsics is None else CameraIntrinsics(
                width=intrinsics["width"], height=intrinsics["height"], fx=float(intrinsics["fx"]),
                fy=float(intrinsics["fy"]), cx=float(intrinsics["cx"]), cy=float(intrinsics["cy"])),
            depth_topic=camera.get("depth_topic"), frame_rate_hz=float(camera["frame_rate_hz"])),
        mount=MountConfig(source=mount["source"], xyz=_floats(mount.get("xyz")), rpy=_floats(mount.get("rpy")),
                          **{k: mount[k] for k in ("base_frame", "camera_frame") if k in mount}),
        odometry_topic=data["odometry_topic"],
        command=CommandConfig(topic=data["command"]["topic"], rate_hz=float(data["command"]["rate_hz"]),
                              **{k: data["command"][k] for k in ("stamped", "frame_id") if k in data["command"]}),
        forbidden_topics=tuple(data.get("forbidden_topics", ())),
        clock=ClockConfig(**data["clock"]),
        timeouts=TimeoutsConfig(**{k: float(v) for k, v in data.get("timeouts", {}).items()}),
        limits=LimitsConfig(max_vx=float(limits["max_vx"]), max_wz=float(limits["max_wz"]),
                            monocular_max_vx=float(limits.get("monocular_max_vx",
                                                              min(DEFAULT_MONOCULAR_MAX_VX, limits["max_vx"])))),
        detections=None if not detections else DetectionsConfig(
            topic=detections["topic"], labels=_tuple(detections.get("labels")),
            max_age_s=float(detections.get("max_age_s", DetectionsConfig.max_age_s)),
            image_size=_tuple(detections.get("image_size"))),
        outputs=OutputsConfig(**data.get("outputs", {})),
    )


def robot_config_from_dict(data: Any, source: str = "robot config") -> RobotConfig:
    """Checks a parsed config (schema, then the rules between fields) and builds it.

    Args:
        data: the parsed document (a mapping, if it is right).
        source: what the messages name first: the file, or ``"robot config"``.

    Returns:
        The config, defaults filled in.

    Raises:
        RobotConfigError: ``"<source>: <field path>: <what is wrong>"``, the first problem found.
    """
    problem = schema_error(data) or _rule_problem(data)
    if problem:
        raise RobotConfigError(f"{source}: {problem[0]}: {problem[1]}")
    return _build(data)


def shipped_config_path(name: str) -> Path:
    """The file of a shipped config (:data:`ROBOT_CONFIGS`): ``ros2/configs/<name>.yaml``.

    Raises:
        RobotConfigError: an unknown name, the shipped ones listed.
    """
    if name not in ROBOT_CONFIGS:
        raise RobotConfigError(f"unknown robot config {quote(name)} (shipped: {', '.join(ROBOT_CONFIGS)}; "
                               f"or a {_SUFFIX_WORDS} file)")
    return CONFIGS_DIR / f"{name}.yaml"


def robot_config_path(name_or_path: Union[str, Path]) -> Path:
    """The file a name or path stands for: a shipped config's, or the path itself.

    Raises:
        RobotConfigError: an unknown name (the shipped ones listed), or a file of another kind.
    """
    text = str(name_or_path)
    path = Path(name_or_path)
    if isinstance(name_or_path, str) and not path.suffix and "/" not in text and os.sep not in text:
        return shipped_config_path(text)
    if path.suffix.lower() not in CONFIG_SUFFIXES and not path.is_dir():
        raise RobotConfigError(f"robot config {path}: expected a {_SUFFIX_WORDS} file")
    return path


def load_robot_config(name_or_path: Union[str, Path]) -> RobotConfig:
    """Reads a robot config: a shipped name (:data:`ROBOT_CONFIGS`) or a ``.yaml``/``.yml``/``.json`` file.

    Args:
        name_or_path: ``"pupper"``, ``"generic"``, ``"sim"``, or a path.

    Returns:
        The checked config.

    Raises:
        RobotConfigError: one line naming the file and, where it is the file's content, the field.
    """
    path = robot_config_path(name_or_path)
    try:
        data = read_input_data(path, what="robot config")
    except InputFileError as error:
        raise RobotConfigError(str(error)) from None
    return robot_config_from_dict(data, source=str(path))


__all__ = ["BODY_TO_OPTICAL", "CONFIGS_DIR", "ROBOT_CONFIGS", "CameraConfig", "ClockConfig", "CommandConfig",
           "DetectionsConfig", "LimitsConfig", "MountConfig", "OutputsConfig", "RobotConfig", "RobotConfigError",
           "TimeoutsConfig", "load_robot_config", "optical_on_base", "robot_config_from_dict",
           "robot_config_path", "rpy_matrix", "shipped_config_path", "topic_name_problem"]
