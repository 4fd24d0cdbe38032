"""``treehound run --bag``: a ROS 2 bag that an independent reader reads back as the run was.

Why: ``perceive`` and every perception test read the sim's bags as they would read a robot's,
so the bag must be a real one: rosbags' reader (pure Python, its own CDR and its own Humble
typestore; vision_msgs registered from the released ``.msg`` files in tests/data) must find
the ROS 2 types, one message per tick stamped with the tick's robot time, the frames the run
saw, the trace's poses and truth boxes around the goal; and writing it must not change the run.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rosbags")
pytest.importorskip("cyclonedds")

import numpy as np  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

from tests.bagged_run import bagged_run, cli  # noqa: E402
from trees.driver import trace_poses  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PER_TICK = {"/camera/image_raw/compressed": "sensor_msgs/msg/CompressedImage",
            "/camera/depth/image_raw": "sensor_msgs/msg/Image", "/camera/camera_info": "sensor_msgs/msg/CameraInfo",
            "/odom": "nav_msgs/msg/Odometry", "/cmd_vel": "geometry_msgs/msg/Twist",
            "/clock": "rosgraph_msgs/msg/Clock", "/truth/detections": "vision_msgs/msg/Detection2DArray"}


def _typestore():
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for path in sorted((ROOT / "tests" / "data" / "vision_msgs").glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"vision_msgs/msg/{path.stem}"))
    typestore.register(types)
    return typestore


STORE = _typestore()


def _read(path: Path) -> tuple[dict, dict]:
    """``({topic: msgtype}, {topic: [(log time, message), ...]})`` as rosbags reads them."""
    with Reader(path) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        messages: dict = {topic: [] for topic in types}
        for connection, ns, raw in reader.messages():
            messages[connection.topic].append((ns, STORE.deserialize_cdr(raw, connection.msgtype)))
    return types, messages


@pytest.fixture(scope="module")
def run():
    return bagged_run()


@pytest.fixture(scope="module")
def bag(run):
    return _read(run.path)


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_the_bag_changes_nothing_in_the_run(run):
    for key in ("trace_sha256", "outcome", "ticks", "frames_rendered", "detector_calls"):
        assert run.summary[key] == run.plain_summary[key], key


def test_every_topic_has_its_ros2_type_and_one_message_per_tick(run, bag):
    types, messages = bag
    assert types == {**PER_TICK, "/tf_static": "tf2_msgs/msg/TFMessage"}
    ticks = run.summary["ticks"]
    assert {topic: len(messages[topic]) for topic in PER_TICK} == {topic: ticks for topic in PER_TICK}
    assert len(messages["/tf_static"]) == 1


def test_stamps_are_the_ticks_robot_times_and_log_times_equal_them(run, bag):
    _, messages = bag
    expected = [round(t * 1e9) for t in run.seen.times]
    for topic in PER_TICK:
        log_times = [ns for ns, _ in messages[topic]]
        assert log_times == expected, topic
        assert all(b > a for a, b in zip(log_times, log_times[1:])), topic
        if topic == "/clock":
            assert [_ns(m.clock) for _, m in messages[topic]] == expected
        elif topic != "/cmd_vel":  # a Twist has no header
            assert [_ns(m.header.stamp) for _, m in messages[topic]] == expected, topic
    (ns, tf), = messages["/tf_static"]
    assert ns == expected[0] and tf.transforms[0].child_frame_id == "camera_optical_frame"


def test_images_are_the_frames_the_run_saw(run, bag):
    import cv2

    _, messages = bag
    for i, (_, image) in enumerate(messages["/camera/depth/image_raw"]):
        assert image.encoding == "32FC1"
        depth = np.frombuffer(bytes(image.data), dtype=np.float32).reshape(image.height, image.width)
        np.testing.assert_array_equal(depth, run.seen.depth[i])  # the run's own depth, its noise included
    assert run.seen.rgb
    for i, rgb in run.seen.rgb.items():
        jpeg = messages["/camera/image_raw/compressed"][i][1]
        decoded = cv2.imdecode(np.frombuffer(bytes(jpeg.data), dtype=np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]
        assert decoded.shape == rgb.shape
        assert np.abs(decoded.astype(int) - rgb.astype(int)).mean() < 2.0  # JPEG quality 90
    info = messages["/camera/camera_info"][0][1]
    k = run.intrinsics
    assert (info.width, info.height) == (k.width, k.height)
    np.testing.assert_allclose([info.k[0], info.k[2], info.k[4], info.k[5]], [k.fx, k.cx, k.fy, k.cy])


def test_odometry_is_the_traces_poses(run, bag):
    _, messages = bag
    poses = trace_poses(run.trace)
    assert len(poses) == len(messages["/odom"])
    for (x, y, yaw), (_, odom) in zip(poses, messages["/odom"]):
        p, q = odom.pose.pose.position, odom.pose.pose.orientation
        assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
        assert abs(p.x - x) <= 5e-5 and abs(p.y - y) <= 5e-5  # the trace rounds to 4 decimals
        assert abs(np.arctan2(2 * q.w * q.z, 1 - 2 * q.z * q.z) - yaw) <= 5e-5


def test_truth_boxes_hold_the_goals_projection(run, bag):
    _, messages = bag
    k, seen_goal = run.intrinsics, 0
    for i, (_, array) in enumerate(messages["/truth/detections"]):
        assert all(d.results[0].hypothesis.score == 1.0 and d.id for d in array.detections)
        goal = [d for d in array.detections if d.id == "ball"]
        camera = run.seen.camera[i]
        x, y, z = camera.rotation.T @ (run.seen.goal[i] - camera.position)
        u, v = k.fx * x / z + k.cx, k.fy * y / z + k.cy
        if not goal:
            continue
        seen_goal += 1
        (det,) = goal
        assert det.results[0].hypothesis.class_id == "sports ball"
        c, w, h = det.bbox.center.position, det.bbox.size_x, det.bbox.size_y
        assert abs(u - c.x) <= w / 2 and abs(v - c.y) <= h / 2, (i, u, v, c.x, c.y, w, h)
    assert seen_goal >= len(messages["/truth/detections"]) // 2


def test_the_bags_vision_msgs_definitions_are_the_released_ones():
    from treehound.ros2_bag import VISION_MSGS, bag_typestore

    ours = bag_typestore()
    for name in VISION_MSGS:
        assert ours.hash_rihs01(f"vision_msgs/msg/{name}") == STORE.hash_rihs01(f"vision_msgs/msg/{name}"), name


def test_frame_channels_renders_what_the_run_did_not_and_changes_nothing():
    from sim.robot import SimRobot
    from sim.scenarios import get_scenario
    from treehound.ros2_bag import frame_channels

    with SimRobot(get_scenario("ball_in_view"), seed=3) as robot:
        robot.step(0.1)
        observation = robot.observe()
        rgb = observation.rgb  # what a YOLO run renders: colour and depth, no segmentation
        frames, state = robot.camera.frames, robot._rng.bit_generator.state
        got_rgb, got_depth, seg = frame_channels(robot, np.random.default_rng(0))
        assert (robot.camera.frames, robot._rng.bit_generator.state) == (frames, state)
        assert got_rgb is rgb and got_depth is observation.depth
        np.testing.assert_array_equal(seg, robot.segmentation(observation))


@pytest.mark.parametrize("name, files", [("run.db3", None), ("run", {"metadata.yaml", "run.mcap"})])
def test_the_path_chooses_the_layout(tmp_path, name, files):
    from sim.scenarios import get_scenario
    from treehound.ros2_bag import open_bag

    bag = open_bag(tmp_path / name)
    on_tick, factory = bag.attach(None, None)
    with factory(get_scenario("ball_in_view"), 0) as robot:
        robot.depth = False  # a monocular robot: no depth topic
        for tick in (1, 2, 3):
            robot.step(0.1)
            on_tick(tick, None)
        bag.close()
    assert bag.error is None
    path = tmp_path / name
    assert (path.is_file() if files is None else {p.name for p in path.iterdir()} == files)
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]  # the partial folder is gone
    types, messages = _read(path)
    assert "/camera/depth/image_raw" not in types
    assert [len(messages[t]) for t in ("/camera/image_raw/compressed", "/truth/detections")] == [3, 3]


def test_bad_bag_paths_are_one_line_and_exit_2(tmp_path, capsys):
    existing = tmp_path / "old.mcap"
    existing.write_bytes(b"")
    cases = [(existing, "exists already"), (tmp_path / "missing" / "x.mcap", "does not exist"),
             (Path("/proc/x.mcap"), "cannot create files in /proc")]
    for path, words in cases:
        assert cli(["run", "--scenario", "ball_in_view", "--bag", str(path)])[0] == 2
        err = capsys.readouterr().err
        assert err.startswith("treehound: error: --bag") and words in err and err.count("\n") == 1, err
    assert existing.read_bytes() == b""
    assert cli(["run", "--robot", "ros2", "--bag", str(tmp_path / "r.mcap")])[0] == 2
    err = capsys.readouterr().err
    assert "--bag is for --robot sim" in err and err.count("\n") == 1
    assert not (tmp_path / "r.mcap").exists()


def test_without_rosbags_the_error_names_the_extra(tmp_path):
    code = ("import sys; sys.modules['rosbags'] = None\n"
            "from treehound.ros2_bag import open_bag\n"
            f"try:\n    open_bag({str(tmp_path / 'x.mcap')!r})\n"
            "except ImportError as error:\n    print(error)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True).stdout
    assert "pip install 'treehound[ros2]'" in out
