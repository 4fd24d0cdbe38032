"""The robot config: the shipped ones load, every kind of mistake is one line naming the field.

Why: a robot config decides which topics a mission publishes on and how fast the robot may
go; a mistake must stop the run before a DDS participant exists, with the file and the
field in one line, never reach the wire. No DDS library is needed here.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from perception.input_files import MAX_FILE_BYTES
from ros2.config import (CONFIGS_DIR, ROBOT_CONFIGS, RobotConfig, RobotConfigError, load_robot_config,
                         optical_on_base, robot_config_from_dict, rpy_matrix, shipped_config_path, topic_name_problem)


def shipped(name: str) -> dict:
    return yaml.safe_load((CONFIGS_DIR / f"{name}.yaml").read_text())


def refusal(tmp_path: Path, data, suffix: str = ".yaml") -> str:
    """The one line a config file is refused with."""
    path = tmp_path / f"robot{suffix}"
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    with pytest.raises(RobotConfigError) as caught:
        load_robot_config(path)
    message = str(caught.value)
    assert "\n" not in message and str(path) in message, message
    return message


# ----------------------------------------------------------------------------- the shipped configs

def test_the_shipped_names_are_the_shipped_files():
    assert sorted(ROBOT_CONFIGS) == sorted(p.stem for p in CONFIGS_DIR.glob("*.yaml"))
    for name in ROBOT_CONFIGS:
        config = load_robot_config(name)
        assert isinstance(config, RobotConfig) and config.name == name
        assert load_robot_config(shipped_config_path(name)) == config


def test_pupper_publishes_only_on_its_own_mux_input_and_is_monocular():
    config = load_robot_config("pupper")
    assert config.command.topic == "/llm_cmd_vel" and config.command.rate_hz == 10.0
    assert {"/cmd_vel", "/teleop_cmd_vel", "/person_following_cmd_vel"} <= set(config.forbidden_topics)
    published = {config.command.topic, config.outputs.detections_topic, config.outputs.target_topic,
                 config.outputs.status_topic}
    assert not published & set(config.forbidden_topics)
    assert config.camera.topic == "/camera/image_raw/compressed" and config.camera.encoding == "compressed"
    assert (config.camera.intrinsics.width, config.camera.intrinsics.height) == (1400, 1050)
    assert config.monocular and config.limits.monocular_max_vx <= config.limits.max_vx
    assert config.detections.topic == "/detections" and config.clock.source == "stamps"
    assert config.mount.camera_on_base() is not None


def test_generic_is_rgbd_on_cmd_vel_with_the_mount_on_tf_static():
    config = load_robot_config("generic")
    assert (config.camera.topic, config.camera.encoding, config.camera.info_topic) == (
        "/camera/color/image_raw", "raw", "/camera/color/camera_info")
    assert config.camera.depth_topic == "/camera/depth/image_raw" and not config.monocular
    assert (config.command.topic, config.command.rate_hz) == ("/cmd_vel", 20.0)
    assert (config.mount.source, config.mount.camera_frame) == ("tf_static", "camera_color_optical_frame")
    assert config.mount.camera_on_base() is None
    assert config.clock.source == "clock" and config.clock.topic == "/clock" and config.detections is None


def test_sim_matches_what_the_served_world_publishes():
    config = load_robot_config("sim")
    assert (config.camera.topic, config.camera.encoding) == ("/camera/image_raw/compressed", "compressed")
    assert (config.camera.info_topic, config.camera.depth_topic) == ("/camera/camera_info", "/camera/depth/image_raw")
    assert (config.odometry_topic, config.command.topic, config.clock.source) == ("/odom", "/cmd_vel", "clock")
    assert (config.mount.source, config.mount.base_frame, config.mount.camera_frame) == (
        "tf_static", "base_link", "camera_optical_frame")


def test_defaults_fill_what_a_config_leaves_out():
    config = load_robot_config("generic")
    assert (config.timeouts.camera_stale_s, config.timeouts.odometry_stale_s, config.timeouts.startup_s,
            config.timeouts.clock_jump_back_s) == (0.5, 0.5, 15.0, 0.05)
    assert config.outputs.status_topic == "/treehound/status" and config.command.stamped is False
    assert config.limits.monocular_max_vx == 0.25 and config.domain_id is None
    slow = shipped("generic")
    slow["limits"]["max_vx"] = 0.1  # the default monocular cap never exceeds the robot's own limit
    assert robot_config_from_dict(slow).limits.monocular_max_vx == 0.1


def test_a_json_config_reads_as_the_same_yaml_one(tmp_path):
    path = tmp_path / "pupper.json"
    path.write_text(json.dumps(shipped("pupper")))
    assert load_robot_config(path) == load_robot_config("pupper")


def test_the_domain_id_comes_from_the_config_else_the_environment_else_zero():
    config = load_robot_config("generic")
    assert config.resolved_domain_id({}) == 0 and config.resolved_domain_id({"ROS_DOMAIN_ID": "42"}) == 42
    data = shipped("generic")
    data["domain_id"] = 7
    assert robot_config_from_dict(data).resolved_domain_id({"ROS_DOMAIN_ID": "42"}) == 7
    for bad in ("x", "233", "-1", "1e2"):
        with pytest.raises(RobotConfigError, match=r"^ROS_DOMAIN_ID: expected an integer in \[0, 232\]"):
            config.resolved_domain_id({"ROS_DOMAIN_ID": bad})


# ----------------------------------------------------------------------------- every kind of mistake

def _set(path: str, value):
    """A mutation of a config: ``camera.intrinsics.fx`` set to ``value`` (``...`` deletes it)."""
    def mutate(data: dict) -> None:
        *head, last = path.split(".")
        node = data
        for key in head:
            node = node[key]
        if value is ...:
            del node[last]
        else:
            node[last] = value
    return mutate


#: (base config, mutation, the field named, words of the message).
MISTAKES = [
    ("pupper", _set("camera", ...), "camera", "required field missing"),
    ("pupper", _set("limits.max_wz", ...), "limits.max_wz", "required field missing"),
    ("pupper", _set("camra", {}), "camra", "did you mean 'camera'?"),
    ("pupper", _set("command.rate_hx", 10), "command.rate_hx", "did you mean 'rate_hz'?"),
    ("pupper", _set("timeouts.startup", 3), "timeouts.startup", "unknown field"),
    ("pupper", _set("command.rate_hz", "10"), "command.rate_hz", "expected a finite number, got '10' (a number in quotes"),
    ("pupper", _set("command.stamped", "yes"), "command.stamped", "expected true or false"),
    ("pupper", _set("forbidden_topics", "/cmd_vel"), "forbidden_topics", "expected a list"),
    ("pupper", _set("camera.frame_rate_hz", math.nan), "camera.frame_rate_hz", "expected a finite number, got nan"),
    ("pupper", _set("command.rate_hz", math.inf), "command.rate_hz", "expected a finite number, got inf"),
    ("pupper", _set("command.rate_hz", -10), "command.rate_hz", "must be in [1, 100] Hz, got -10"),
    ("pupper", _set("command.rate_hz", 1000), "command.rate_hz", "must be in [1, 100] Hz, got 1000"),
    ("pupper", _set("timeouts.camera_stale_s", 0.0), "timeouts.camera_stale_s", "must be in [0.05, 10] s"),
    ("pupper", _set("timeouts.odometry_stale_s", -1), "timeouts.odometry_stale_s", "must be in [0.05, 10] s"),
    ("pupper", _set("timeouts.startup_s", math.nan), "timeouts.startup_s", "expected a finite number"),
    ("pupper", _set("timeouts.clock_jump_back_s", 60), "timeouts.clock_jump_back_s", "must be in [0, 10] s"),
    ("pupper", _set("timeouts.camera_stale_s", 0.1), "timeouts.camera_stale_s", "at least two frame periods"),
    ("pupper", _set("detections.max_age_s", 0), "detections.max_age_s", "must be in [0.01, 10] s"),
    ("pupper", _set("limits.max_vx", 50), "limits.max_vx", "must be in [0.01, 5] m/s"),
    ("pupper", _set("limits.monocular_max_vx", 0.5), "limits.monocular_max_vx", "must be <= limits.max_vx (0.3)"),
    ("pupper", _set("command.topic", "llm_cmd_vel"), "command.topic", "must start with '/'"),
    ("pupper", _set("odometry_topic", "/odom/"), "odometry_topic", "must not end with '/'"),
    ("pupper", _set("camera.topic", "/camera//image"), "camera.topic", "must not contain '//'"),
    ("pupper", _set("detections.topic", "/yolo-detections"), "detections.topic", "got '-' at index 5"),
    ("pupper", _set("outputs", {"target_topic": "/treehound/2d"}), "outputs.target_topic", "may start with a digit"),
    ("pupper", _set("forbidden_topics", ["/cmd_vel", ""]), "forbidden_topics[1]", "must not be empty"),
    ("pupper", _set("forbidden_topics", ["/cmd_vel", "/cmd_vel"]), "forbidden_topics[1]", "listed twice"),
    ("pupper", _set("camera.info_topic", "/camera/camera_info"), "camera", "exactly one of info_topic"),
    ("pupper", _set("camera.intrinsics", ...), "camera", "got neither"),
    ("pupper", _set("camera.intrinsics.fx", 0), "camera.intrinsics.fx", "must be in [1, 100000] px, got 0"),
    ("pupper", _set("camera.intrinsics.cx", 1500.0), "camera.intrinsics.cx", "must be in [0, 1400] px (width)"),
    ("pupper", _set("camera.intrinsics.width", 1400.5), "camera.intrinsics.width", "expected an integer"),
    ("pupper", _set("camera.intrinsics.cy", ...), "camera.intrinsics.cy", "required field missing"),
    ("pupper", _set("command.topic", "/cmd_vel"), "command.topic", "/cmd_vel is in forbidden_topics"),
    ("pupper", _set("outputs", {"status_topic": "/teleop_cmd_vel"}), "outputs.status_topic", "in forbidden_topics"),
    ("pupper", _set("odometry_topic", "/detections"), "detections.topic", "already odometry_topic: one topic, one role"),
    ("generic", _set("camera.depth_topic", "/camera/color/image_raw"), "camera.depth_topic", "already camera.topic"),
    ("generic", _set("command.topic", "/clock"), "clock.topic", "already command.topic"),
    ("generic", _set("odometry_topic", "/tf_static"), "odometry_topic", "reserved for ROS 2 itself"),
    ("pupper", _set("domain_id", 233), "domain_id", "must be in [0, 232], got 233"),
    ("pupper", _set("domain_id", -1), "domain_id", "must be in [0, 232]"),
    ("pupper", _set("domain_id", 3.0), "domain_id", "expected an integer or null, got 3.0"),
    ("pupper", _set("domain_id", True), "domain_id", "expected an integer or null, got True"),
    ("pupper", _set("camera.encoding", "jpeg"), "camera.encoding", "unknown encoding 'jpeg' (known: compressed, raw)"),
    ("pupper", _set("clock.source", "wall"), "clock.source", "known: clock, stamps"),
    ("pupper", _set("clock.topic", "/clock"), "clock.topic", "only for clock.source clock"),
    ("pupper", _set("mount.xyz", [0.1, 0.0]), "mount.xyz", "expected [x, y, z] in metres, got 2 entries"),
    ("pupper", _set("mount.rpy", [0.0, math.nan, 0.0]), "mount.rpy[1]", "expected a finite number"),
    ("pupper", _set("mount.rpy", ...), "mount.rpy", "required when mount.source is fixed"),
    ("pupper", _set("mount.camera_frame", "/camera"), "mount.camera_frame", "expected a frame id"),
    ("pupper", _set("mount.camera_frame", "base_link"), "mount.camera_frame", "must differ from mount.base_frame"),
    ("generic", _set("mount.xyz", [0.0, 0.0, 0.3]), "mount.xyz", "only for mount.source fixed"),
    ("generic", _set("mount.camera_frame", ...), "mount.camera_frame", "required when mount.source is tf_static"),
    ("pupper", _set("detections", 5), "detections", "expected a mapping or null, got 5"),
    ("pupper", _set("detections.topic", ...), "detections.topic", "required field missing"),
    ("pupper", _set("detections.labels", ["ball", ""]), "detections.labels[1]", "expected a label of 1-100"),
    ("pupper", _set("detections.image_size", [640, 0]), "detections.image_size[1]", "must be in [1, 16384] px"),
    ("pupper", _set("name", "my robot"), "name", "expected a name of 1-64 letters"),
]


@pytest.mark.parametrize("base, mutate, field, words", MISTAKES, ids=[f"{m[2]}:{m[3][:24]}" for m in MISTAKES])
def test_a_mistake_is_one_line_naming_the_file_and_the_field(tmp_path, base, mutate, field, words):
    data = copy.deepcopy(shipped(base))
    mutate(data)
    message = refusal(tmp_path, data)
    assert message.startswith(f"{tmp_path / 'robot.yaml'}: {field}: "), message
    assert words in message, message


@pytest.mark.parametrize("text, words", [
    ("- name: pupper\n", "robot config: expected a mapping, got list"),
    ("", "robot config: expected a mapping, got None"),
    ("just text\n", "robot config: expected a mapping, got 'just text'"),
    ("name: [pupper\ncamera: {}\n", "malformed robot config: not valid YAML: expected ',' or ']'"),
    ("name: pupper\n\tcamera: {}\n", "not valid YAML: found character '\\t' that cannot start any token (line 2"),
])
def test_a_file_that_is_no_config_mapping_is_one_line(tmp_path, text, words):
    assert words in refusal(tmp_path, text)


def test_an_alias_bomb_stops_before_it_is_built(tmp_path):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 9)]
    assert "more than 20000 YAML nodes (aliases expanded)" in refusal(tmp_path, "\n".join(lines) + "\n")


def test_a_file_too_large_is_refused_before_it_is_read(tmp_path):
    text = yaml.safe_dump(shipped("pupper")) + "#" * MAX_FILE_BYTES + "\n"
    assert f"more than the limit of {MAX_FILE_BYTES} bytes" in refusal(tmp_path, text)


def test_a_missing_file_a_directory_and_another_suffix_are_named(tmp_path):
    with pytest.raises(RobotConfigError, match=r"^robot config not found: .*missing\.yaml$"):
        load_robot_config(tmp_path / "missing.yaml")
    with pytest.raises(RobotConfigError, match=r"is a directory, not a file$"):
        load_robot_config(tmp_path)
    (tmp_path / "robot.txt").write_text("name: x\n")
    with pytest.raises(RobotConfigError, match=r"robot\.txt: expected a \.yaml, \.yml or \.json file$"):
        load_robot_config(str(tmp_path / "robot.txt"))
    (tmp_path / "robot.yaml").write_bytes(b"name: \xff\n")
    with pytest.raises(RobotConfigError, match=r"not UTF-8 text"):
        load_robot_config(tmp_path / "robot.yaml")


def test_an_unknown_shipped_name_lists_the_known_ones():
    for load in (load_robot_config, shipped_config_path):
        with pytest.raises(RobotConfigError) as caught:
            load("puppy")
        assert str(caught.value) == ("unknown robot config 'puppy' (shipped: generic, pupper, sim; "
                                     "or a .yaml, .yml or .json file)")


def test_an_error_is_a_value_error_and_quotes_no_huge_value(tmp_path):
    data = shipped("pupper")
    data["x" * 10_000] = 1
    message = refusal(tmp_path, data)
    assert issubclass(RobotConfigError, ValueError) and len(message) < 400


# ----------------------------------------------------------------------------- topic names

@pytest.mark.parametrize("name", ["/cmd_vel", "/camera/image_raw/compressed", "/a", "/_private/x1", "/A/b_2"])
def test_ros2_topic_names_that_are_valid(name):
    assert topic_name_problem(name) is None


@pytest.mark.parametrize("name", ["", "cmd_vel", "/", "/a/", "//a", "/a//b", "/a b", "/a-b", "/~/x", "/1a",
                                  "/a/2b", "/" + "a" * 247])
def test_ros2_topic_names_that_are_not(name):
    assert topic_name_problem(name)


# ----------------------------------------------------------------------------- the mount's maths

def test_a_level_camera_looking_forward_has_optical_z_forward_and_x_right():
    pose = optical_on_base((0.1, 0.0, 0.2), (0.0, 0.0, 0.0))
    x_opt, y_opt, z_opt = pose.rotation.T  # columns: the optical axes in the base frame
    np.testing.assert_allclose(z_opt, [1, 0, 0], atol=1e-12)   # forward: base +x
    np.testing.assert_allclose(x_opt, [0, -1, 0], atol=1e-12)  # right: base -y
    np.testing.assert_allclose(y_opt, [0, 0, -1], atol=1e-12)  # down: base -z
    np.testing.assert_allclose(pose.transform([0.0, 0.0, 2.0]), [2.1, 0.0, 0.2], atol=1e-12)


def test_the_body_to_optical_turn_is_the_one_ros_camera_drivers_publish():
    # camera_link -> camera_optical_frame in ROS drivers: rpy (-pi/2, 0, -pi/2).
    np.testing.assert_allclose(optical_on_base((0, 0, 0), (0, 0, 0)).rotation,
                               rpy_matrix(-math.pi / 2, 0.0, -math.pi / 2), atol=1e-12)


def test_a_positive_pitch_looks_down_and_a_positive_yaw_looks_left():
    down = optical_on_base((0, 0, 0.3), (0.0, 0.4, 0.0)).rotation[:, 2]
    assert down[2] == pytest.approx(-math.sin(0.4)) and down[0] == pytest.approx(math.cos(0.4))
    left = optical_on_base((0, 0, 0.3), (0.0, 0.0, 0.5)).rotation[:, 2]
    assert left[1] == pytest.approx(math.sin(0.5)) and left[2] == pytest.approx(0.0, abs=1e-12)
    rotation = optical_on_base((0, 0, 0), (0.3, -0.2, 1.1)).rotation
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
    assert np.linalg.det(rotation) == pytest.approx(1.0)


def test_the_mount_gives_the_optical_frame_only_when_fixed():
    assert load_robot_config("sim").mount.camera_on_base() is None
    pose = load_robot_config("pupper").mount.camera_on_base()
    np.testing.assert_allclose(pose.position, [0.12, 0.0, 0.16])
    np.testing.assert_allclose(pose.rotation[:, 2], [1, 0, 0], atol=1e-12)


# ----------------------------------------------------------------------------- the schema, the code and the doc

DOC = Path(__file__).resolve().parent.parent / "docs" / "robot_config.md"


def _dataclass_paths(cls, prefix: str = "") -> set[str]:
    """Every field of a config dataclass as a dotted path (``camera.intrinsics.fx``)."""
    import dataclasses
    import typing

    paths: set[str] = set()
    hints = typing.get_type_hints(cls)
    for item in dataclasses.fields(cls):
        path = prefix + item.name
        paths.add(path)
        inner = [a for a in typing.get_args(hints[item.name]) if dataclasses.is_dataclass(a)] or \
            ([hints[item.name]] if dataclasses.is_dataclass(hints[item.name]) else [])
        for sub in inner:
            paths |= _dataclass_paths(sub, path + ".")
    return paths


def _schema_paths(schema: dict, prefix: str = "") -> set[str]:
    paths: set[str] = set()
    for branch in schema.get("anyOf", [schema]):
        for name, sub in branch.get("properties", {}).items():
            paths |= {prefix + name} | _schema_paths(sub, prefix + name + ".")
    return paths


def test_the_schema_the_dataclasses_and_the_doc_name_the_same_fields():
    from ros2.config_schema import ROBOT_CONFIG_SCHEMA

    fields = _dataclass_paths(RobotConfig)
    assert fields == _schema_paths(ROBOT_CONFIG_SCHEMA)
    text = DOC.read_text()
    assert not [f for f in sorted(fields) if f"`{f}`" not in text], "fields missing from docs/robot_config.md"


def test_the_doc_quotes_the_code_s_ranges_and_shipped_names():
    from perception.params import span
    from ros2 import config_schema as cs

    text = DOC.read_text()
    ranges = [(cs.DOMAIN_ID_RANGE, ""), (cs.FRAME_RATE_RANGE_HZ, "Hz"), (cs.COMMAND_RATE_RANGE_HZ, "Hz"),
              (cs.STALE_RANGE_S, "s"), (cs.STARTUP_RANGE_S, "s"), (cs.CLOCK_JUMP_RANGE_S, "s"),
              (cs.SPEED_RANGE_MPS, "m/s"), (cs.YAW_RATE_RANGE_RADPS, "rad/s"), (cs.DETECTION_AGE_RANGE_S, "s"),
              (cs.IMAGE_SIDE_RANGE_PX, "px"), (cs.FOCAL_RANGE_PX, "px"), (cs.OFFSET_RANGE_M, "m"),
              (cs.ANGLE_RANGE_RAD, "rad")]
    assert not [span(*r, unit) for r, unit in ranges if span(*r, unit) not in text]
    assert all(f"**`{name}`**" in text for name in ROBOT_CONFIGS)
