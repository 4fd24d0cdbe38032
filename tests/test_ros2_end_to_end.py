"""The same trees on a ROS 2 robot: ``sim-robot`` and ``run --robot ros2`` in two processes over
loopback DDS, watched on the wire by the test itself.

What is asserted is what the robot did (the simulator's ground truth at the end: where it
stopped, how far from the goal) and what went over the wire (every command, on which topic),
never only what the mission says about itself.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from pathlib import Path

import pytest
import yaml

pytest.importorskip("cyclonedds")

from ros2 import messages as msg  # noqa: E402
from ros2.qos import DEFAULT, SENSOR_DATA  # noqa: E402
from tests.ros2_processes import SimRobotProcess, WireObserver, dds_env, finish, mission  # noqa: E402

def _zero(twist: msg.Twist) -> bool:
    return twist.linear.x == 0.0 and twist.angular.z == 0.0


def _driving_mission(env: dict, observer: WireObserver, timeout_s: float = 90.0):
    """A mission started on the ``sim`` config, returned once its first motion command is on the wire."""
    run = mission(env, "--robot-config", "sim", "--time-limit", "90")
    deadline = time.monotonic() + timeout_s
    while not any(not _zero(t) for _, t in observer.of("/cmd_vel")):
        assert time.monotonic() < deadline and run.poll() is None, "the mission never drove"
        time.sleep(0.05)
    return run


@pytest.mark.parametrize("scenario", ["ball_in_view", "ball_behind_robot"])
def test_a_mission_over_dds_succeeds_and_leaves_the_robot_stopped(tmp_path: Path, scenario: str) -> None:
    env = dds_env()
    observer = WireObserver(int(env["ROS_DOMAIN_ID"]))
    observer.watch("/cmd_vel", msg.Twist, DEFAULT)
    for topic, kind in (("/treehound/status", msg.String), ("/treehound/detections", msg.Detection2DArray),
                        ("/treehound/target", msg.PointStamped)):
        observer.watch(topic, kind, DEFAULT)
    robot = SimRobotProcess(tmp_path, env, scenario)
    try:
        robot.wait_ready()
        recording = tmp_path / "run.mcap"
        status, summary, err = finish(mission(env, "--robot-config", "sim", "--time-limit", "90",
                                              "--record", str(recording), "--live", "0"))
        time.sleep(1.0)  # the sim runs on: a robot left moving would show it in the truth
        truth = robot.stop()
    finally:
        robot.kill()
        observer.close()
    assert status == 0, err
    assert summary["outcome"] == "success", summary
    assert summary["robot_fault"] is None
    assert truth["within_success_radius"], truth
    assert truth["stopped"], truth
    commands = [twist for _, twist in observer.of("/cmd_vel")]
    assert commands and any(not _zero(t) for t in commands), "the mission drove the robot over /cmd_vel"
    assert _zero(commands[0]) and _zero(commands[-1]), "zero first and zero last on the wire"
    # What the tree saw went out live: its text view, the detector's boxes, the target's point.
    statuses = [m.data for _, m in observer.of("/treehound/status")]
    assert len(statuses) >= summary["ticks"] - 5 and "Search" in statuses[0]
    boxes = [d for _, m in observer.of("/treehound/detections") for d in m.detections]
    assert any(d.results[0].hypothesis.class_id == "sports ball" for d in boxes)
    targets = [m for _, m in observer.of("/treehound/target")]
    assert targets and targets[-1].header.frame_id == "odom"
    # --record (and --live beside it) on a ROS 2 robot: the frames the tree observed and one /tree
    # message per tick.
    from mcap.reader import make_reader

    with open(recording, "rb") as f:
        topics = [channel.topic for _, channel, _ in make_reader(f).iter_messages()]
    assert topics.count("/tree") == summary["ticks"] and topics.count("/camera/image") >= summary["detector_calls"] - 1


def _pupper_config(tmp_path: Path, calibration: dict, **changes: object) -> Path:
    """The shipped Pupper config with this (simulated) robot's calibration, as a user would write it."""
    from ros2.config import shipped_config_path

    data = yaml.safe_load(Path(shipped_config_path("pupper")).read_text())
    data["camera"]["intrinsics"] = calibration["intrinsics"]
    data["mount"].update(calibration["mount"])
    data.update(changes)
    path = tmp_path / "pupper-calibrated.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_the_pupper_config_publishes_only_on_its_own_mux_input(tmp_path: Path) -> None:
    env = dds_env()
    observer = WireObserver(int(env["ROS_DOMAIN_ID"]))
    for topic in ("/cmd_vel", "/llm_cmd_vel", "/teleop_cmd_vel", "/person_following_cmd_vel"):
        observer.watch(topic, msg.Twist, DEFAULT)
    # The Pupper's clock is its messages' stamps, which a real robot makes in real time.
    robot = SimRobotProcess(tmp_path, env, "ball_in_view", "--robot-config", "pupper", "--no-depth",
                            real_time_factor=1.0)
    try:
        calibration = robot.wait_ready()
        config = _pupper_config(tmp_path, calibration)
        status, summary, err = finish(mission(env, "--robot-config", str(config), "--time-limit", "90"))
        truth = robot.stop()
    finally:
        robot.kill()
        observer.close()
    assert status == 0, err
    assert observer.of("/cmd_vel") == [] and observer.of("/teleop_cmd_vel") == [] \
        and observer.of("/person_following_cmd_vel") == []
    assert len(observer.of("/llm_cmd_vel")) > 10
    # Monocular (the Pupper has no depth): it still finds and reaches the ball, and says so.
    assert summary["outcome"] == "success", summary
    assert truth["within_success_radius"] and truth["stopped"], truth
    assert "unavailable" in str(summary.get("obstacle_clearance")), summary


def test_a_robot_that_dies_mid_mission_is_commanded_zero_within_half_a_second(tmp_path: Path) -> None:
    env = dds_env()
    observer = WireObserver(int(env["ROS_DOMAIN_ID"]))
    observer.watch("/cmd_vel", msg.Twist, DEFAULT)
    observer.watch("/camera/image_raw/compressed", msg.CompressedImage, SENSOR_DATA)
    robot = SimRobotProcess(tmp_path, env, "ball_behind_robot")
    try:
        robot.wait_ready()
        run = _driving_mission(env, observer)
        robot.kill()
        status, summary, err = finish(run)
    finally:
        robot.kill()
        observer.close()
    last_frame = observer.of("/camera/image_raw/compressed")[-1][0]
    after = [(t, twist) for t, twist in observer.of("/cmd_vel") if t > last_frame]
    # From the last motion command on, only zero: and that point is within 0.5 s of the last frame.
    moving = [t for t, twist in after if not _zero(twist)]
    stop_at = max(moving, default=last_frame)
    zeros = [t for t, twist in after if t > stop_at]
    assert zeros, "zero was published after the robot went silent"
    assert zeros[0] - last_frame <= 0.5 + 0.05, f"zero {zeros[0] - last_frame:.3f} s after the last frame"
    assert status == 0, err
    assert summary["outcome"] == "failure" and "camera" in summary["robot_fault"], summary


def test_sigterm_to_the_mission_leaves_zero_as_the_last_command_on_the_wire(tmp_path: Path) -> None:
    env = dds_env()
    observer = WireObserver(int(env["ROS_DOMAIN_ID"]))
    observer.watch("/cmd_vel", msg.Twist, DEFAULT)
    robot = SimRobotProcess(tmp_path, env, "ball_behind_robot")
    try:
        robot.wait_ready()
        run = _driving_mission(env, observer)
        run.send_signal(signal.SIGTERM)
        status, _, err = finish(run)
        time.sleep(0.5)
        truth = robot.stop()
    finally:
        robot.kill()
        observer.close()
    assert status == 143, err
    assert "SIGTERM" in err
    commands = [twist for _, twist in observer.of("/cmd_vel")]
    assert _zero(commands[-1]) and any(not _zero(t) for t in commands)
    assert truth["stopped"], truth


def test_the_topic_detector_drives_a_mission_from_detections_published_by_another_process(tmp_path: Path) -> None:
    """The test is the robot's accelerator: it runs YOLO on the camera topic and publishes
    Detection2DArray stamped like the frames; the mission runs no model of its own."""
    from perception.yolo import DEFAULT_MODEL, YoloOnnxDetector
    from ros2 import convert
    from ros2.config import shipped_config_path

    env = dds_env()
    domain = int(env["ROS_DOMAIN_ID"])
    observer = WireObserver(domain)
    detections = observer.link.writer("/detections", msg.Detection2DArray, SENSOR_DATA)
    yolo = YoloOnnxDetector(DEFAULT_MODEL)
    published: list = []
    newest: dict = {}
    arrived, done = threading.Event(), threading.Event()

    def on_frame(frame: msg.CompressedImage) -> None:
        newest["frame"] = frame  # the DDS thread only hands the frame over (Cyclone's listener rule)
        arrived.set()

    def accelerator() -> None:
        # Like a robot's accelerator: always the newest frame, never a backlog of old ones.
        while not done.is_set():
            if not arrived.wait(0.1):
                continue
            arrived.clear()
            frame = newest["frame"]
            stamp = convert.stamp_to_seconds(frame.header.stamp)
            boxes = yolo.detect(convert.decode_compressed(frame))
            detections.write(convert.detections_message(boxes, stamp, frame.header.frame_id))
            published.append(stamp)

    worker = threading.Thread(target=accelerator, daemon=True)
    worker.start()
    observer.link.reader("/camera/image_raw/compressed", msg.CompressedImage, SENSOR_DATA, on_frame)
    data = yaml.safe_load(Path(shipped_config_path("sim")).read_text())
    data["detections"] = {"topic": "/detections", "max_age_s": 0.3}
    config = tmp_path / "sim-with-detections.yaml"
    config.write_text(yaml.safe_dump(data))
    # At real time, as the robot's accelerator runs: its answers must come within max_age_s.
    robot = SimRobotProcess(tmp_path, env, "ball_in_view", real_time_factor=1.0)
    try:
        robot.wait_ready()
        status, summary, err = finish(mission(env, "--robot-config", str(config), "--detector", "topic",
                                              "--time-limit", "90"))
        truth = robot.stop()
    finally:
        done.set()
        worker.join()
        robot.kill()
        observer.close()
    assert status == 0, err
    assert summary["outcome"] == "success" and summary["detector"] == "topic", summary
    assert truth["within_success_radius"] and truth["stopped"], truth
    assert len(published) > 20


def test_no_robot_on_the_domain_is_a_clear_error_naming_what_is_missing(tmp_path: Path) -> None:
    from ros2.config import shipped_config_path

    env = dds_env()
    data = yaml.safe_load(Path(shipped_config_path("sim")).read_text())
    data["timeouts"] = {**data.get("timeouts", {}), "startup_s": 1.0}
    config = tmp_path / "impatient.yaml"
    config.write_text(yaml.safe_dump(data))
    status, summary, err = finish(mission(env, "--robot-config", str(config)), timeout_s=60)
    assert status == 1 and summary is None
    assert err.startswith("treehound: error: the robot is not ready") and "/camera/image_raw/compressed" in err
    assert f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("argv, words", [
    (["--robot-config", "nope"], "nope"),
    (["--robot-config", "sim", "--detector", "truth"], "ground truth"),
    (["--robot-config", "sim", "--query", "red ball"], "--vlm openai"),
    (["--robot-config", "sim", "--memory", "m.sqlite"], "--memory"),
    (["--robot-config", "sim", "--time-limit", "nan"], "--time-limit"),
    ([], "--robot-config"),
])
def test_bad_robot_arguments_are_one_line_and_exit_2_before_any_robot(argv: list, words: str, capsys) -> None:
    from treehound.cli import main

    status = main(["run", "--robot", "ros2", "--quiet", *argv])
    line = capsys.readouterr().err
    assert status == 2
    assert line.startswith("treehound: error:") and words in line and len(line.strip().splitlines()) == 1


def test_robot_flags_on_the_simulated_robot_are_refused(capsys) -> None:
    from treehound.cli import main

    assert main(["run", "--robot-config", "sim", "--quiet"]) == 2
    assert "--robot ros2" in capsys.readouterr().err


def test_the_sim_robots_calibration_describes_its_camera(tmp_path: Path) -> None:
    env = dds_env()
    robot = SimRobotProcess(tmp_path, env, "ball_in_view", "--duration", "0.5")
    try:
        calibration = robot.wait_ready()
        robot.stop()
    finally:
        robot.kill()
    assert calibration["intrinsics"]["width"] == 320 and calibration["intrinsics"]["fx"] > 0
    assert math.isfinite(calibration["mount"]["xyz"][2]) and calibration["mount"]["xyz"][2] > 0


def test_ask_drives_the_ros2_robot_through_the_same_validated_chain(tmp_path: Path) -> None:
    import subprocess

    from tests.ros2_processes import ROOT, treehound

    env = dds_env()
    robot = SimRobotProcess(tmp_path, env, "ball_in_view")
    try:
        robot.wait_ready()
        run = subprocess.Popen(treehound("ask", "Follow the ball.", "--robot", "ros2", "--robot-config", "sim",
                                         "--time-limit", "90", "--quiet", "--json"),
                               cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        status, summary, err = finish(run)
        truth = robot.stop()
    finally:
        robot.kill()
    assert status == 0, err
    assert summary["verdict"]["accepted"] and summary["tool_call"]["name"] == "follow_object" and summary["sentence"] == "Follow the ball."
    assert summary["outcome"] == "success" and truth["within_success_radius"] and truth["stopped"], (summary, truth)


@pytest.mark.parametrize("argv", [["run", "--robot", "ros2", "--robot-config", "sim"], ["sim-robot"]])
def test_without_the_dds_binding_the_robot_commands_say_which_extra_to_install(argv: list) -> None:
    import subprocess
    import sys

    from tests.ros2_processes import ROOT

    hide = ("import sys; sys.modules['cyclonedds'] = None; from treehound.cli import main; "
            f"sys.exit(main({argv!r}))")
    done = subprocess.run([sys.executable, "-c", hide], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stderr.startswith("treehound: error:") and "pip install 'treehound[ros2]'" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
