"""A ROS 2 robot on topics: the ``Robot`` a mission drives, over DDS, without a ROS install.

Why: the trees, patterns, mux and summary that were tested in simulation must drive the
robot unchanged. :class:`Ros2Robot` satisfies ``robot_api.robot.Robot`` and the driver's
``DrivenRobot`` structurally: ``now()`` is the robot's clock (``/clock`` with sim time, or the
camera's stamps), ``observe()`` the latest camera frame with the camera's pose at that frame's
stamp (odometry interpolated, composed with the mount from the config or ``/tf_static``),
``command()`` the velocity to hold, ``pose()`` the latest odometry, and ``step(dt)`` waits for
the robot's clock to pass the next tick.

Safety lives here, on a thread of its own so no slow tick can delay it:

* the command topic carries the held command at the configured rate (a robot-side mux drops
  a source after 500 ms of silence, so a controller must publish continuously), and zero
  before the mission's first command;
* zero is published, and the robot faults (:meth:`fault`; the driver then ends the run as a
  failure with the reason), when the camera stream goes stale (``timeouts.camera_stale_s`` of
  wall time without a frame: a robot that stopped sending cannot be driven blind), when
  odometry goes stale, when ``/clock`` stops, and when the clock jumps back;
* :meth:`close` publishes zero before the participant goes. A process that dies without
  closing leaves the robot's own mux to time the source out (the Pupper's: 500 ms).

Wall time (``time.monotonic``) is used here, and only here, to notice a robot whose clock or
camera stopped: the robot's clock cannot tell that it has stopped.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from typing import Any, Optional

from perception.types import CameraIntrinsics, Observation, Pose2D, Pose3D, Twist
from ros2 import convert, messages as msg
from ros2.config import RobotConfig
from ros2.link import DdsLink
from ros2.poses import (base_pose3d, clamp_command, interpolate_pose, message_size, mount_from_tf,  # noqa: F401
                        scale_intrinsics)
from ros2.qos import CLOCK, DEFAULT, SENSOR_DATA, TF_STATIC_LISTENER, domain_id as env_domain_id


#: Seconds before a stale limit at which the watch fires (a thread's wake-up latency under load).
WAKE_GUARD_S = 0.05
#: When one stream passes its stale limit, the others silent for more than this share of their
#: own limit are named with it (a live camera is silent one frame period at most: half the
#: shortest limit its config allows).
STALE_TOGETHER = 0.6


class RobotLinkError(RuntimeError):
    """The robot never became ready (no frames, odometry, intrinsics or mount within the startup time)."""


class _Frame:
    """One received camera frame, decoded on first use (most frames are never looked at)."""

    def __init__(self, message: Any, stamp: float, arrived: float) -> None:
        self.message, self.stamp, self.arrived = message, stamp, arrived
        self.observation: Optional[Observation] = None


class Ros2Robot:
    """A ROS 2 robot described by a :class:`ros2.config.RobotConfig`.

    Args:
        config: topics, mount, clock, timeouts and limits.
        domain: the DDS domain (default: the config's, else ``ROS_DOMAIN_ID``, else 0).

    Call :meth:`start` (waits until the robot is ready) before a mission and :meth:`close`
    after it; ``with Ros2Robot(config) as robot:`` does both.
    """

    def __init__(self, config: RobotConfig, domain: Optional[int] = None) -> None:
        self.config = config
        self.domain_id = domain if domain is not None else (
            config.domain_id if config.domain_id is not None else env_domain_id())
        self.has_depth = config.camera.depth_topic is not None
        self.monocular_max_vx = config.limits.monocular_max_vx
        self._cond = threading.Condition()
        self._frames: deque[_Frame] = deque(maxlen=3)
        self._depths: deque[tuple[float, Any]] = deque(maxlen=6)
        self._odometry: deque[tuple[float, Pose2D]] = deque(maxlen=400)
        self._velocity = Twist()
        self._odometry_wall: Optional[float] = None
        self._intrinsics: Optional[CameraIntrinsics] = config.camera.intrinsics
        self._mount: Optional[Pose3D] = config.mount.camera_on_base()
        self._transforms: dict[str, tuple[str, Pose3D]] = {}
        self._clock: Optional[float] = None
        self._clock_wall: Optional[float] = None
        self._last_stamp: Optional[float] = None
        self._now_floor = -math.inf
        self._observed_stamp: Optional[float] = None
        self._observed_arrival: Optional[float] = None
        self._last_write = -math.inf
        self._write_lock = threading.Lock()
        self._latency_stamp: Optional[float] = None
        #: Wall milliseconds from a frame's stamp to the first command computed after it went
        #: on the wire (meaningful when the robot stamps frames on this host's wall clock).
        self.stamp_to_wire_ms: list[float] = []
        #: Wall milliseconds from that frame's arrival here to the same command on the wire
        #: (this process's share of the latency, on any robot).
        self.arrival_to_wire_ms: list[float] = []
        self._command = Twist()
        self._engaged = False
        self._fault: Optional[str] = None
        self._tick_target: Optional[float] = None
        self._stop = threading.Event()
        self._publisher: Optional[threading.Thread] = None
        self._link: Optional[DdsLink] = None
        #: Commands written to the wire, and how many of them were zero (for the summary).
        self.commands_published = 0
        self.zeros_published = 0

    # -- lifecycle -----------------------------------------------------------------------
    def __enter__(self) -> "Ros2Robot":
        self.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def start(self) -> None:
        """Opens the topics, publishes zero, and waits (``timeouts.startup_s`` of wall time)
        for a frame, odometry, intrinsics and the mount.

        Raises:
            RobotLinkError: one of them never came, naming it and the domain.
        """
        c = self.config
        self._link = link = DdsLink(self.domain_id, c.forbidden_topics)
        command_type = msg.TwistStamped if c.command.stamped else msg.Twist
        self._command_writer = link.writer(c.command.topic, command_type, DEFAULT)
        image_type = msg.CompressedImage if c.camera.encoding == "compressed" else msg.Image
        link.reader(c.camera.topic, image_type, SENSOR_DATA, self._on_image)
        if c.camera.depth_topic is not None:
            link.reader(c.camera.depth_topic, msg.Image, SENSOR_DATA, self._on_depth)
        if c.camera.info_topic is not None:
            link.reader(c.camera.info_topic, msg.CameraInfo, SENSOR_DATA, self._on_camera_info)
        link.reader(c.odometry_topic, msg.Odometry, SENSOR_DATA, self._on_odometry)
        if c.mount.source == "tf_static":
            link.reader("/tf_static", msg.TFMessage, TF_STATIC_LISTENER, self._on_tf_static)
        if c.clock.source == "clock":
            link.reader(c.clock.topic, msg.Clock, CLOCK, self._on_clock)
        self._write(Twist())  # zero first, whatever the robot was doing
        self._publisher = threading.Thread(target=self._publish_loop, name="ros2-command", daemon=True)
        self._publisher.start()
        deadline = time.monotonic() + c.timeouts.startup_s
        with self._cond:
            while (missing := self._missing()) and time.monotonic() < deadline:
                self._cond.wait(0.05)
        if missing:
            self.close()
            raise RobotLinkError(f"the robot is not ready after {c.timeouts.startup_s:g} s on ROS_DOMAIN_ID="
                                 f"{self.domain_id}: nothing on {', '.join(missing)} (is it running, on this "
                                 "domain, with these topic names?)")
        self._engaged = True

    def _missing(self) -> list[str]:
        c, missing = self.config, []
        if not self._frames:
            missing.append(c.camera.topic)
        if not self._odometry:
            missing.append(c.odometry_topic)
        if self._intrinsics is None:
            missing.append(c.camera.info_topic or "camera intrinsics")
        if self._mount is None:
            missing.append(f"/tf_static ({c.mount.base_frame} -> {c.mount.camera_frame})")
        if c.clock.source == "clock" and self._clock is None:
            missing.append(c.clock.topic)
        return missing

    def close(self) -> None:
        """Publishes zero and closes the topics (idempotent)."""
        self._engaged = False
        self._stop.set()
        if self._publisher is not None:
            self._publisher.join(timeout=2.0)
            self._publisher = None
        if self._link is not None:
            for _ in range(3):  # reliable, but a late-joining mux input should still hear it
                self._write(Twist())
            self._link.close()
            self._link = None

    @property
    def link(self) -> DdsLink:
        """The robot's DDS link (for the tree's output topics and the topic detector)."""
        if self._link is None:
            raise RuntimeError("the robot is not started")
        return self._link

    @property
    def last_command(self) -> Twist:
        """The command the robot is holding (what the text view shows)."""
        with self._cond:
            return self._command

    # -- the Robot protocol ----------------------------------------------------------------
    def now(self) -> float:
        with self._cond:
            return self._now_locked()

    def _now_locked(self) -> float:
        if self.config.clock.source == "clock":
            return self._clock if self._clock is not None else 0.0
        if self._last_stamp is None or not self._frames:
            return 0.0
        # Camera stamps are the robot's clock; between frames it runs on at wall rate, and it
        # never goes back (a frame arrives later than its stamp, by the link's latency).
        frame = self._frames[-1]
        self._now_floor = max(self._now_floor, self._last_stamp, frame.stamp + (time.monotonic() - frame.arrived))
        return self._now_floor

    def observe(self) -> Observation:
        with self._cond:
            frame = self._frames[-1]
            if self.has_depth and self._matching_depth(frame) is None:
                # A depth image is larger and often arrives a little after its colour frame:
                # the newest frame whose depth is in is the one to look at.
                frame = next((f for f in reversed(self._frames) if self._matching_depth(f) is not None), frame)
            if frame.observation is None:
                frame.observation = self._observation(frame)
            self._observed_stamp, self._observed_arrival = frame.stamp, frame.arrived
            return frame.observation

    def _observation(self, frame: _Frame) -> Observation:
        base = interpolate_pose(self._odometry, frame.stamp)
        camera_pose = convert.compose(base_pose3d(base), self._mount)
        message = frame.message
        decode = (lambda: convert.decode_compressed(message)) if self.config.camera.encoding == "compressed" \
            else (lambda: convert.decode_image(message))
        intrinsics, size = self._intrinsics, message_size(message)
        if size is not None and size != (intrinsics.width, intrinsics.height):
            intrinsics = scale_intrinsics(intrinsics, *size)
        image = self._matching_depth(frame)
        depth = None if image is None else (lambda: convert.decode_image(image))
        return Observation(frame.stamp, camera_pose, intrinsics, decode, depth)

    def _matching_depth(self, frame: _Frame) -> Optional[Any]:
        """The depth image stamped with ``frame`` (within half a frame period), or None."""
        if not self._depths:
            return None
        stamp, image = min(self._depths, key=lambda item: abs(item[0] - frame.stamp))
        return image if abs(stamp - frame.stamp) <= 0.5 / max(self.config.camera.frame_rate_hz, 1.0) else None

    def command(self, twist: Twist) -> None:
        """Holds ``twist`` (clamped to the limits) and puts it on the wire at once; the command
        thread repeats it at the configured rate until the next one."""
        with self._cond:
            self._command = clamp_command(twist, self.config.limits.max_vx, self.config.limits.max_wz)
            if self._engaged and self._fault is None:  # under the lock: a fault cannot slip in between
                self._write(self._command, frame_stamp=self._observed_stamp)

    def pose(self) -> Pose2D:
        with self._cond:
            return self._odometry[-1][1]

    def velocity(self) -> Twist:
        """The base's velocity as its odometry reports it."""
        with self._cond:
            return self._velocity

    def fault(self) -> Optional[str]:
        """Why the robot can no longer be driven (it already publishes zero), or None."""
        with self._cond:
            return self._fault

    def step(self, dt: float) -> None:
        """Waits until the robot's clock passes the next tick (``dt`` after the last one; a tick
        that ran long starts the grid again from now instead of rushing to catch up), or a fault."""
        with self._cond:
            now = self._now_locked()
            target = now + dt if self._tick_target is None else self._tick_target + dt
            if target < now:
                target = now
            self._tick_target = target
            while self._fault is None and self._now_locked() < target - 1e-9 and not self._stop.is_set():
                self._cond.wait(0.01)

    # -- what arrives --------------------------------------------------------------------
    def _on_image(self, message: Any) -> None:
        stamp = convert.stamp_to_seconds(message.header.stamp)
        with self._cond:
            self._check_clock(stamp, "camera stamp")
            self._frames.append(_Frame(message, stamp, time.monotonic()))
            self._last_stamp = stamp if self._last_stamp is None else max(self._last_stamp, stamp)
            self._cond.notify_all()

    def _on_depth(self, message: Any) -> None:
        with self._cond:
            self._depths.append((convert.stamp_to_seconds(message.header.stamp), message))

    def _on_camera_info(self, message: Any) -> None:
        intrinsics = convert.intrinsics_from_camera_info(message)
        with self._cond:
            self._intrinsics = intrinsics
            self._cond.notify_all()

    def _on_odometry(self, message: Any) -> None:
        stamp = convert.stamp_to_seconds(message.header.stamp)
        pose, velocity = convert.pose2d_from_odometry(message), convert.velocity_from_odometry(message)
        with self._cond:
            if self._odometry and stamp < self._odometry[-1][0]:
                self._odometry.clear()  # out of order or a reset: keep only what is consistent
            self._odometry.append((stamp, pose))
            self._velocity = velocity
            self._odometry_wall = time.monotonic()
            self._cond.notify_all()

    def _on_tf_static(self, message: Any) -> None:
        with self._cond:
            for transform in message.transforms:
                self._transforms[transform.child_frame_id] = (transform.header.frame_id,
                                                              convert.pose3d_from_transform(transform.transform))
            if self.config.mount.source == "tf_static":
                found = mount_from_tf(self._transforms, self.config.mount.base_frame, self.config.mount.camera_frame)
                if found is not None:
                    self._mount = found
            self._cond.notify_all()

    def _on_clock(self, message: Any) -> None:
        stamp = convert.stamp_to_seconds(message.clock)
        with self._cond:
            self._check_clock(stamp, "/clock")
            self._clock = stamp if self._clock is None else max(self._clock, stamp)
            self._clock_wall = time.monotonic()
            self._cond.notify_all()

    def _check_clock(self, stamp: float, what: str) -> None:
        """A clock that goes back by more than the tolerance stops the robot (caller holds the lock)."""
        latest = self._clock if what == "/clock" else self._last_stamp
        if self._engaged and latest is not None and stamp < latest - self.config.timeouts.clock_jump_back_s:
            self._set_fault(f"the robot clock jumped back by {latest - stamp:.3f} s ({what})")

    def _set_fault(self, reason: str) -> None:
        if self._fault is None:
            self._fault = reason
            self._cond.notify_all()

    # -- what goes out -------------------------------------------------------------------
    def _write(self, twist: Twist, frame_stamp: Optional[float] = None) -> None:
        link = self._link
        if link is None:
            return
        if self.config.command.stamped:
            header = msg.Header(convert.seconds_to_stamp(max(self.now(), 0.0)), self.config.command.frame_id)
            message: Any = msg.TwistStamped(header, convert.twist_message(twist))
        else:
            message = convert.twist_message(twist)
        with self._write_lock:  # the mission's thread and the command thread both write
            self._command_writer.write(message)
            self._last_write = time.monotonic()
            self.commands_published += 1
            self.zeros_published += twist.vx == 0.0 and twist.wz == 0.0
            if frame_stamp is not None and frame_stamp != self._latency_stamp:
                self._latency_stamp = frame_stamp
                self.stamp_to_wire_ms.append((time.time() - frame_stamp) * 1e3)
                if self._observed_arrival is not None:
                    self.arrival_to_wire_ms.append((time.monotonic() - self._observed_arrival) * 1e3)

    def _watch(self) -> Optional[float]:
        """Faults a robot whose streams stopped; returns the wall time of the next deadline
        (caller holds the lock)."""
        if not self._engaged or self._fault is not None:
            return None
        t, limits = time.monotonic(), self.config.timeouts
        checks = [(self._frames[-1].arrived if self._frames else None, limits.camera_stale_s,
                   f"no camera frame on {self.config.camera.topic} for {limits.camera_stale_s:g} s"),
                  (self._odometry_wall, limits.odometry_stale_s,
                   f"no odometry on {self.config.odometry_topic} for {limits.odometry_stale_s:g} s")]
        if self.config.clock.source == "clock":
            checks.append((self._clock_wall, limits.camera_stale_s,
                           f"the robot clock ({self.config.clock.topic}) stopped for {limits.camera_stale_s:g} s"))
        deadlines = []
        for last, limit, reason in checks:
            # The check fires WAKE_GUARD_S early, so that zero is on the wire by the limit even
            # when a busy machine wakes this thread late.
            if last is not None and t - last > limit - WAKE_GUARD_S:
                # A robot that dies silences every stream at once, and which limit passes first
                # is a matter of the last message's jitter: name each one gone silent with it.
                together = [why for when, most, why in checks
                            if when is not None and t - when > STALE_TOGETHER * most]
                self._set_fault("; ".join(together))
                return None
            if last is not None:
                deadlines.append(last + limit - WAKE_GUARD_S)
        return min(deadlines) if deadlines else None

    def _publish_loop(self) -> None:
        period = 1.0 / self.config.command.rate_hz
        zero_for_fault = False
        while not self._stop.is_set():
            with self._cond:
                deadline = self._watch()
                faulted = self._fault is not None
                twist = self._command if self._engaged and not faulted else Twist()
            now = time.monotonic()
            if now - self._last_write >= period - 1e-4 or (faulted and not zero_for_fault):
                self._write(twist)  # a fault's zero goes out at once, not at the next period
                zero_for_fault = faulted
            wake = self._last_write + period if deadline is None else min(self._last_write + period, deadline + 1e-3)
            self._stop.wait(max(0.001, min(wake - time.monotonic(), period)))
