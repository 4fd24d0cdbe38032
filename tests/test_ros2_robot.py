"""The ROS 2 robot's own rules, against a robot played by the test on a loopback DDS domain:
its clock, the camera pose at a frame's stamp, commands at the configured rate, and zero on
the wire when the clock jumps back, when the camera stops, and on close."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

from perception.types import CameraIntrinsics, Pose2D, Pose3D, Twist  # noqa: E402
from ros2 import convert, messages as msg  # noqa: E402
from ros2.config import load_robot_config  # noqa: E402
from ros2.qos import CLOCK, DEFAULT, SENSOR_DATA, TF_STATIC  # noqa: E402
from ros2.robot import Ros2Robot, clamp_command, interpolate_pose, mount_from_tf  # noqa: E402
from tests.ros2_processes import WireObserver, dds_env  # noqa: E402

INTRINSICS = CameraIntrinsics(64, 48, 50.0, 50.0, 32.0, 24.0)
MOUNT = Pose3D(np.array([0.1, 0.0, 0.3]), np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]))


class PlayedRobot:
    """The robot's side of the wire, played by the test: /clock, camera, depth, info, odom, tf."""

    def __init__(self, domain: int, speed: float = 0.0) -> None:
        self.observer = WireObserver(domain)
        link = self.observer.link
        self.clock_w = link.writer("/clock", msg.Clock, CLOCK)
        self.camera_w = link.writer("/camera/image_raw/compressed", msg.CompressedImage, SENSOR_DATA)
        self.depth_w = link.writer("/camera/depth/image_raw", msg.Image, SENSOR_DATA)
        self.info_w = link.writer("/camera/camera_info", msg.CameraInfo, SENSOR_DATA)
        self.odom_w = link.writer("/odom", msg.Odometry, SENSOR_DATA)
        tf = link.writer("/tf_static", msg.TFMessage, TF_STATIC)
        tf.write(msg.TFMessage([convert.transform_stamped(MOUNT, 0.0, "base_link", "camera_optical_frame")]))
        self.observer.watch("/cmd_vel", msg.Twist, DEFAULT)
        self.t, self.speed = 100.0, speed
        self.camera_on = True
        self.dead = False  # every stream silent at once, as when the robot's process dies
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def pose_at(self, t: float) -> Pose2D:
        return Pose2D(self.speed * (t - 100.0), 0.0, 0.0)

    def _run(self) -> None:
        rgb = np.zeros((48, 64, 3), np.uint8)
        depth = np.full((48, 64), 2.0, np.float32)
        while not self.stop.is_set():
            if self.dead:
                time.sleep(0.02)
                continue
            self.t += 0.02
            self.clock_w.write(msg.Clock(convert.seconds_to_stamp(self.t)))
            self.odom_w.write(convert.odometry_message(self.pose_at(self.t), Twist(self.speed, 0.0), self.t))
            if self.camera_on and round(self.t * 50) % 3 == 0:
                self.camera_w.write(convert.encode_compressed(rgb, self.t, "camera_optical_frame"))
                self.depth_w.write(convert.encode_depth(depth, self.t, "camera_optical_frame"))
                self.info_w.write(convert.camera_info_from_intrinsics(INTRINSICS, self.t, "camera_optical_frame"))
            time.sleep(0.02)

    def commands(self) -> list[tuple[float, Twist]]:
        return [(t, Twist(m.linear.x, m.angular.z)) for t, m in self.observer.of("/cmd_vel")]

    def close(self) -> None:
        self.stop.set()
        self.thread.join()
        self.observer.close()


@pytest.fixture
def played():
    env = dds_env()
    robot = PlayedRobot(int(env["ROS_DOMAIN_ID"]), speed=0.5)
    yield robot, int(env["ROS_DOMAIN_ID"])
    robot.close()


def test_the_robot_reads_its_clock_pose_camera_and_mount_from_the_wire(played) -> None:
    played_robot, domain = played
    with Ros2Robot(load_robot_config("sim"), domain=domain) as robot:
        t0 = robot.now()
        robot.step(0.2)
        assert robot.now() - t0 >= 0.2 - 1e-6 and robot.now() > 100.0
        observation = robot.observe()
        assert observation.intrinsics == INTRINSICS
        assert observation.depth.shape == (48, 64) and float(observation.depth[0, 0]) == pytest.approx(2.0)
        assert observation.rgb.shape == (48, 64, 3)
        # The camera pose is the base at the frame's stamp composed with the mount from /tf_static.
        expected = played_robot.pose_at(observation.stamp)
        assert observation.camera_pose.position[0] == pytest.approx(expected.x + 0.1, abs=0.02)
        assert observation.camera_pose.position[2] == pytest.approx(0.3)
        assert np.allclose(observation.camera_pose.rotation, MOUNT.rotation, atol=1e-9)
        assert robot.observe() is observation or robot.observe().stamp > observation.stamp
        assert robot.fault() is None


def test_commands_go_out_at_the_configured_rate_and_zero_on_close(played) -> None:
    played_robot, domain = played
    robot = Ros2Robot(load_robot_config("sim"), domain=domain)
    robot.start()
    robot.command(Twist(0.3, 0.1))
    time.sleep(1.0)  # no new command: the held one is republished at 10 Hz
    robot.close()
    time.sleep(0.3)
    commands = played_robot.commands()
    moving = [t for t, c in commands if c == Twist(0.3, 0.1)]
    assert commands[0][1] == Twist() and commands[-1][1] == Twist()
    assert 8 <= len(moving) <= 13, len(moving)
    gaps = np.diff(moving)
    assert float(np.max(gaps)) < 0.2


def test_a_clock_that_jumps_back_faults_the_robot_and_zero_goes_out(played) -> None:
    played_robot, domain = played
    with Ros2Robot(load_robot_config("sim"), domain=domain) as robot:
        robot.command(Twist(0.3, 0.0))
        time.sleep(0.2)
        played_robot.t -= 5.0  # the robot's clock goes back five seconds
        deadline = time.monotonic() + 2.0
        while robot.fault() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert "jumped back" in (robot.fault() or "")
        time.sleep(0.3)
        robot.command(Twist(0.3, 0.0))  # a faulted robot puts nothing but zero on the wire
        time.sleep(0.3)
        assert played_robot.commands()[-1][1] == Twist()
        robot.step(0.1)  # returns at once: a faulted robot does not wait for its clock


def _fault_when_silenced(played, silence: str) -> str:
    """Drives, silences the played robot's ``silence`` attribute, and returns the fault, which
    must come within the 0.5 s stale time (and a wake-up's slack) and leave zero on the wire."""
    played_robot, domain = played
    with Ros2Robot(load_robot_config("sim"), domain=domain) as robot:
        robot.command(Twist(0.3, 0.0))
        time.sleep(0.2)
        setattr(played_robot, silence, silence == "dead")
        stopped = time.monotonic()
        while robot.fault() is None and time.monotonic() - stopped < 2.0:
            time.sleep(0.005)
        fault = robot.fault() or ""
        assert time.monotonic() - stopped <= 0.5 + 0.1, fault
        time.sleep(0.2)
        assert played_robot.commands()[-1][1] == Twist()
    return fault


def test_a_camera_that_stops_faults_the_robot_within_its_stale_time(played) -> None:
    fault = _fault_when_silenced(played, "camera_on")
    assert "no camera frame" in fault and "no odometry" not in fault, fault


def test_a_robot_gone_silent_is_faulted_naming_every_stream_it_stopped(played) -> None:
    # Which limit passes first depends on the last message's jitter: both are named.
    fault = _fault_when_silenced(played, "dead")
    assert "no camera frame" in fault and "no odometry" in fault, fault


def test_interpolated_pose_clamped_command_and_mount_chain() -> None:
    from collections import deque

    history = deque([(0.0, Pose2D(0.0, 0.0, math.pi - 0.1)), (1.0, Pose2D(1.0, 2.0, -math.pi + 0.1))])
    mid = interpolate_pose(history, 0.5)
    assert (mid.x, mid.y) == pytest.approx((0.5, 1.0)) and abs(abs(mid.yaw) - math.pi) < 1e-9
    assert interpolate_pose(history, -1.0) == history[0][1] and interpolate_pose(deque(), 0.0) is None
    assert clamp_command(Twist(5.0, -9.0), 1.0, 2.0) == Twist(1.0, -2.0)
    assert clamp_command(Twist(math.nan, 1.0), 1.0, 2.0) == Twist()
    link = Pose3D(np.array([0.0, 0.0, 0.2]), np.eye(3))
    optical = Pose3D(np.array([0.1, 0.0, 0.0]), MOUNT.rotation)
    chain = mount_from_tf({"camera_link": ("base_link", link), "camera_optical_frame": ("camera_link", optical)},
                          "base_link", "camera_optical_frame")
    assert chain.position == pytest.approx([0.1, 0.0, 0.2])
    assert mount_from_tf({"camera_link": ("base_link", link)}, "base_link", "camera_optical_frame") is None
