"""The MuJoCo world served as a ROS 2 robot, in a process of its own (SIMULATION).

Why: it is how the ROS 2 robot is tested here, and how a user rehearses a deployment on one
laptop: ``treehound sim-robot --scenario NAME`` in one terminal, ``treehound run --robot ros2
--robot-config sim`` in another, and the mission drives the simulated base over DDS exactly as
it would drive the real one. It publishes what a ROS 2 camera base publishes, on the topics a
robot config names (the shipped ``sim`` config by default): the camera (JPEG
``CompressedImage``, or a raw ``Image``), depth (``Image``, 32FC1 metres; ``--no-depth``
withholds it, a monocular robot), ``CameraInfo``, ``Odometry``, the camera's transform on
``/tf_static`` and ``/clock``, and obeys ``Twist`` on the command topic.

Like a real base it drops a command source that has been silent for 500 ms of its own clock
(the Pupper's ``cmd_vel_mux`` does the same), so a mission process that dies leaves the robot
stopped within half a second. The simulator's ground truth (where the robot ended, how far
from the goal) is written to ``--truth-out`` when it stops: a test judges the run by it.

This module joins the two robots' rooms (it imports ``sim`` and ``ros2``), so it belongs to the
application.
"""

from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from perception.types import Twist
from ros2 import convert, messages as msg
from ros2.config import RobotConfig, mount_fields
from ros2.link import DdsLink
from ros2.qos import CLOCK, DEFAULT, SENSOR_DATA, TF_STATIC, domain_id as env_domain_id
from sim.robot import SimRobot
from sim.scenarios import Scenario

#: A command source silent this long (robot seconds) is dropped, as the Pupper's mux does.
COMMAND_TIMEOUT_S = 0.5
#: Physics chunk between two /clock messages, robot seconds.
CLOCK_PERIOD_S = 0.01
ODOMETRY_HZ = 50.0


class _Commands:
    """The base's own command input: the newest Twist, dropped after :data:`COMMAND_TIMEOUT_S`."""

    def __init__(self, clock: Callable[[], float]) -> None:
        self._clock, self._lock = clock, threading.Lock()
        self._twist, self._stamp = Twist(), -math.inf
        self.received = 0
        self.last: Optional[Twist] = None

    def on_message(self, message: Any) -> None:
        twist = convert.twist_from_message(getattr(message, "twist", message))
        with self._lock:
            self._twist, self._stamp = twist, self._clock()
            self.received += 1
            self.last = twist

    def current(self) -> Twist:
        with self._lock:
            return self._twist if self._clock() - self._stamp <= COMMAND_TIMEOUT_S else Twist()


def serve(scenario: Scenario, config: RobotConfig, real_time_factor: float = 1.0, camera_hz: float = 15.0,
          depth: bool = True, seed: int = 0, duration_s: Optional[float] = None,
          stop: Optional[threading.Event] = None, domain: Optional[int] = None,
          on_ready: Optional[Callable[[dict], None]] = None, wall_clock: bool = False) -> dict:
    """Serves ``scenario`` as a ROS 2 robot until ``stop`` is set or ``duration_s`` robot seconds pass.

    Args:
        scenario: the world.
        config: the topics to serve (a robot config; its mount and limits are the sim's own).
        real_time_factor: robot seconds per wall second (> 0); the sim runs as fast as it can
            when it cannot keep up.
        camera_hz: camera (and depth, camera info) rate, robot Hz.
        depth: publish depth (False: a monocular robot).
        seed: the sim robot's seed.
        duration_s: robot seconds to serve (None: until stopped).
        stop: set it to stop serving.
        domain: the DDS domain (default the config's, else ``ROS_DOMAIN_ID``, else 0).
        on_ready: called once the topics are up, with the camera's intrinsics and mount.
        wall_clock: start the robot clock at this host's wall time instead of 0, as a real
            robot's stamps are (at a real-time factor of 1 a stamp is then a wall time, which is
            what a stamp-to-wire latency figure needs).

    Returns:
        The ground truth at the end: robot pose and velocity, distance to the goal, and counts.
    """
    stop = stop or threading.Event()
    robot = SimRobot(scenario, seed=seed, clock_start_s=time.time() if wall_clock else 0.0)
    domain_id = domain if domain is not None else config.domain_id if config.domain_id is not None else env_domain_id()
    link = DdsLink(domain_id)
    c = config
    commands = _Commands(robot.now)
    try:
        link.reader(c.command.topic, msg.TwistStamped if c.command.stamped else msg.Twist, DEFAULT, commands.on_message)
        compressed = c.camera.encoding == "compressed"
        camera_writer = link.writer(c.camera.topic, msg.CompressedImage if compressed else msg.Image, SENSOR_DATA)
        depth_writer = link.writer(c.camera.depth_topic, msg.Image, SENSOR_DATA) if depth and c.camera.depth_topic else None
        info_writer = link.writer(c.camera.info_topic, msg.CameraInfo, SENSOR_DATA) if c.camera.info_topic else None
        odometry_writer = link.writer(c.odometry_topic, msg.Odometry, SENSOR_DATA)
        clock_writer = link.writer(c.clock.topic, msg.Clock, CLOCK)
        tf_writer = link.writer("/tf_static", msg.TFMessage, TF_STATIC)
        frame_id = c.mount.camera_frame or "camera_optical_frame"
        mount = robot.camera_on_base()
        tf_writer.write(msg.TFMessage([convert.transform_stamped(mount, robot.now(), c.mount.base_frame, frame_id)]))
        if on_ready is not None:
            i = robot.intrinsics
            on_ready({"intrinsics": {"width": i.width, "height": i.height, "fx": i.fx, "fy": i.fy, "cx": i.cx, "cy": i.cy},
                      "mount": mount_fields(mount), "domain_id": domain_id})
        if wall_clock:  # the setup took time: the clock starts at the wall time the loop starts
            robot.clock_start_s += time.time() - robot.now()
        start_sim, start_wall = robot.now(), time.monotonic()
        next_camera = next_odometry = start_sim
        frames, behind = 0, 0.0  # behind: robot seconds the sim fell behind the real-time factor, at most
        while not stop.is_set() and (duration_s is None or robot.now() - start_sim < duration_s - 1e-9):
            robot.command(commands.current())
            robot.step(CLOCK_PERIOD_S)
            now = robot.now()
            clock_writer.write(msg.Clock(convert.seconds_to_stamp(now)))
            if now >= next_odometry - 1e-9:
                odometry_writer.write(convert.odometry_message(robot.pose(), robot.velocity(), now))
                next_odometry += 1.0 / ODOMETRY_HZ
            if now >= next_camera - 1e-9:
                observation = robot.observe()
                rgb = observation.rgb
                camera_writer.write(convert.encode_compressed(rgb, now, frame_id) if compressed
                                    else convert.encode_rgb(rgb, now, frame_id))
                if depth_writer is not None:
                    depth_writer.write(convert.encode_depth(np.asarray(observation.depth, dtype=np.float32), now, frame_id))
                if info_writer is not None:
                    info_writer.write(convert.camera_info_from_intrinsics(robot.intrinsics, now, frame_id))
                frames += 1
                next_camera += 1.0 / camera_hz
            lag = start_wall + (now - start_sim) / real_time_factor - time.monotonic()
            if lag > 0:
                stop.wait(lag)
            else:
                behind = max(behind, -lag * real_time_factor)
        return {**ground_truth(robot, scenario, commands, frames), "max_behind_s": round(behind, 3)}
    finally:
        link.close()
        robot.close()


def ground_truth(robot: SimRobot, scenario: Scenario, commands: _Commands, frames: int) -> dict:
    """Where the simulated robot ended, judged against the scenario (SIMULATION knows it)."""
    pose, velocity = robot.pose(), robot.velocity()
    goal = scenario.goal_object
    distance = None
    if goal is not None:
        gx, gy = robot.object_position(goal.name)[:2]
        distance = round(pose.distance_to(float(gx), float(gy)), 3)
    return {"scenario": scenario.name, "sim_time_s": round(robot.now() - robot.clock_start_s, 3),
            "pose": [round(pose.x, 4), round(pose.y, 4), round(pose.yaw, 4)],
            "stopped": abs(velocity.vx) < 0.02 and abs(velocity.wz) < 0.02,
            "final_distance_m": distance, "success_radius_m": scenario.success_radius_m,
            "within_success_radius": distance is not None and distance <= scenario.success_radius_m,
            "commands_received": commands.received, "frames_published": frames,
            "last_command": None if commands.last is None else [commands.last.vx, commands.last.wz]}


def write_truth(path: Optional[Path], truth: dict) -> None:
    """Writes the ground truth as JSON (nothing without a path)."""
    if path is not None:
        Path(path).write_text(json.dumps(truth, sort_keys=True) + "\n")
