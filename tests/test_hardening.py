"""Hardening: every bad scenario file, command line or servo input is a clear error or a zero
command; never a traceback, a hang, a runaway allocation or a move."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap
import tracemalloc

import pytest

from perception.control import (ServoError, ServoGains, check_limits, clamp_twist, drive_to_point, pd_law,
                                range_error_from_box, servo_error)
from perception.types import Box, CameraIntrinsics, Twist
from sim.scenario_file import MAX_FILE_BYTES, quote
from sim.scenarios import ScenarioError, load_scenario_file, scenario_from_dict

BASE = {"name": "mine", "objects": [{"name": "ball", "class": "sports ball", "color": "red", "x": 1.0, "y": 0.0}],
        "goal": "ball"}

#: Nine levels of nine aliases: 9**9 (387 million) strings standing behind 400 bytes.
ALIAS_BOMB = textwrap.dedent("""\
    a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]
    b: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]
    c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]
    d: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c]
    e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d]
    f: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e]
    g: &g [*f, *f, *f, *f, *f, *f, *f, *f, *f]
    h: &h [*g, *g, *g, *g, *g, *g, *g, *g, *g]
    i: &i [*h, *h, *h, *h, *h, *h, *h, *h, *h]
    name: bomb
    objects: []
    description: *i
    """)


def treehound(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "treehound", *args], capture_output=True, text=True, timeout=300)


def assert_one_line_error(proc: subprocess.CompletedProcess, message: str = "") -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("treehound: error:"), proc.stderr[-2000:]
    assert message in lines[0], lines[0]


# --------------------------------------------------------------------------- unbounded parsing

def test_alias_bomb_is_refused_before_it_expands(tmp_path):
    path = tmp_path / "bomb.yaml"
    path.write_text(ALIAS_BOMB)
    tracemalloc.start()
    try:
        with pytest.raises(ScenarioError, match="aliases expanded") as info:
            load_scenario_file(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 50 * 2**20  # the expansion would need gigabytes
    assert len(str(info.value)) < 300


def test_alias_bomb_at_the_cli_is_one_line(tmp_path):
    path = tmp_path / "bomb.yaml"
    path.write_text(ALIAS_BOMB)
    assert_one_line_error(treehound("run", "--scenario", str(path), "--quiet"), "YAML nodes")


def test_too_many_aliases_and_too_deep_are_refused(tmp_path):
    many = tmp_path / "many.yaml"
    many.write_text("name: x\nobjects: []\nanchor: &v 1\nlist: [" + ", ".join(["*v"] * 101) + "]\n")
    with pytest.raises(ScenarioError, match="aliases"):
        load_scenario_file(many)
    deep = tmp_path / "deep.yaml"
    deep.write_text("name: x\nobjects: []\nnest: " + "[" * 40 + "]" * 40 + "\n")
    with pytest.raises(ScenarioError, match="nested deeper"):
        load_scenario_file(deep)


@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_a_huge_file_is_refused_by_its_size(tmp_path, suffix):
    path = tmp_path / f"huge{suffix}"
    with open(path, "wb") as handle:
        handle.write(b"name: x\nobjects: []\n")
        handle.truncate(50 * 2**20)  # 50 MB (sparse: costs no disk)
    with pytest.raises(ScenarioError, match=f"more than the limit of {MAX_FILE_BYTES} bytes"):
        load_scenario_file(path)


def test_a_file_just_over_the_limit_is_refused_and_one_under_loads(tmp_path):
    path = tmp_path / "s.yaml"
    head = "name: x\nobjects: []\n"
    path.write_text(head + "#" * (MAX_FILE_BYTES - len(head) - 1) + "\n")
    assert load_scenario_file(path).name == "x"
    path.write_text(head + "#" * (MAX_FILE_BYTES - len(head)) + "\n")
    with pytest.raises(ScenarioError, match="limit"):
        load_scenario_file(path)


def test_error_messages_quote_little_of_a_huge_value():
    huge = ["word"] * 100_000
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(dict(BASE, goal=huge))
    assert len(str(info.value)) < 200
    recursive: list = []
    recursive.append(recursive)
    assert len(quote(recursive)) <= 60 and len(quote("x" * 10**6)) <= 60


# --------------------------------------------------------------------------- tracebacks -> exit 2

@pytest.mark.parametrize("patch, field", [
    ({"goal": ["ball"]}, "scenario.goal"),
    ({"goal": {"a": 1}}, "scenario.goal"),
    ({"objects": [{"name": "b", "class": ["sports ball"], "x": 0, "y": 0}], "goal": None}, "objects[0].class"),
    ({"objects": [{"name": "b", "class": "cup", "x": 10**400, "y": 0}], "goal": None}, "objects[0].x"),
    ({"time_limit_s": 1e308}, "scenario.time_limit_s"),
    ({"arena": {"width": 1e308}}, "arena.width"),
    ({"robot": {"yaw_deg": 1e308}}, "robot.yaw_deg"),
    ({"objects": [{"name": "b", "class": "cup", "x": 0, "y": 0, "size": 1e308}], "goal": None}, "objects[0].size"),
    ({"obstacles": [{"name": "o", "x": 3, "y": 3, "size": [1e308, 1, 1]}]}, "obstacles[0].size"),
    ({"obstacles": [{"name": "o", "x": 3, "y": 3, "size": [1, 1, 1], "yaw_deg": 1e308}]}, "obstacles[0].yaw_deg"),
    ({"obstacles": [{"name": "o", "x": 4.8, "y": 0, "size": [1, 1, 1]}]}, "outside the 10 x 10 m arena"),
    ({"obstacles": [{"name": "o", "x": 40, "y": 0, "size": [1, 1, 1]}]}, "obstacles[0]"),
    ({"obstacles": [{"name": "o", "x": 0.2, "y": 0.1, "size": [0.5, 0.5, 1]}]}, "covers the robot's start"),
    ({"description": ["not", "text"]}, "scenario.description"),
    ({"name": 'a"b<c>'}, "scenario.name"),
    ({1: 2}, "unknown field"),
])
def test_nonsense_in_a_scenario_is_named(patch, field):
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict({**BASE, **patch})
    assert field in str(info.value)


def test_yaml_12_floats_are_numbers(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("name: x\nobjects: [{name: b, class: cup, x: 2e0, y: -1.5e-1}]\ntime_limit_s: 1.2e2\n")
    scenario = load_scenario_file(path)
    assert scenario.objects[0].x == 2.0 and scenario.objects[0].y == -0.15 and scenario.time_limit_s == 120.0
    path.write_text("name: x\nobjects: []\ntime_limit_s: 1e308\n")
    with pytest.raises(ScenarioError, match="time_limit_s: must be <= 86400"):
        load_scenario_file(path)


def _file(tmp_path, name: str, text: str) -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


CLI_CASES = {
    "goal list": (lambda t: ["--scenario", _file(t, "g.yaml", "name: x\nobjects: []\ngoal: [ball]\n")], "scenario.goal"),
    "goal map": (lambda t: ["--scenario", _file(t, "g.yaml", "name: x\nobjects: []\ngoal: {a: 1}\n")], "scenario.goal"),
    "class list": (lambda t: ["--scenario", _file(t, "c.yaml", "name: x\nobjects: [{name: b, class: [sports ball], "
                                                               "x: 1, y: 1}]\n")], "objects[0].class"),
    "huge int": (lambda t: ["--scenario", _file(t, "i.json", json.dumps(
        {"name": "x", "objects": [{"name": "b", "class": "cup", "x": 10**400, "y": 0}]}))], "objects[0].x"),
    "time limit": (lambda t: ["--scenario", _file(t, "t.json", '{"name": "x", "objects": [], "time_limit_s": 1e308}')],
                   "time_limit_s"),
    "wide arena": (lambda t: ["--scenario", _file(t, "a.json", '{"name": "x", "objects": [], "arena": {"width": 1e308}}'),
                              "--detector", "truth"], "arena.width"),
    "seed": (lambda t: ["--seed", "abc"], "argument --seed: invalid int value: 'abc'"),
    "memory under a file": (lambda t: ["--query", "red ball", "--memory", _file(t, "f", "") + "/m.db"],
                            "cannot create the folder"),
    "factory raises": (lambda t: [_file(t, "tree.py", "def tree(robot):\n    raise RuntimeError('kaput')\n")
                                  + ":tree"], "raised RuntimeError: kaput"),
    "import exits": (lambda t: [_file(t, "tree.py", "import sys\nsys.exit(0)\n") + ":tree"], "sys.exit(0)"),
    "factory exits": (lambda t: [_file(t, "tree.py", "import sys\ndef tree():\n    sys.exit(0)\n") + ":tree"],
                      "called sys.exit(0)"),
    "tick raises": (lambda t: [_file(t, "tree.py", textwrap.dedent("""\
        import py_trees
        class Boom(py_trees.behaviour.Behaviour):
            def update(self):
                raise KeyError("no such thing")
        def tree():
            return Boom("Boom")
        """)) + ":tree", "--detector", "truth"], "raised KeyError"),
    "save at a file": (lambda t: ["--save", _file(t, "out.png", "x"), "--detector", "truth"], "not a directory"),
    "bool for a number": (lambda t: ["--arg", "budget_s=true"], "--arg budget_s: expected a number"),
}


@pytest.mark.parametrize("case", list(CLI_CASES))
def test_bad_input_at_the_cli_is_one_line_and_exit_2(tmp_path, case, detector_choice_made):
    make_args, message = CLI_CASES[case]
    proc = treehound("run", *make_args(tmp_path))
    assert_one_line_error(proc, message)
    if case in ("save at a file", "time limit", "memory under a file"):
        assert proc.stdout == ""  # refused before the mission ran


def test_yaml_12_floats_in_args(tmp_path):
    from treehound.cli import parse_args_kv

    assert parse_args_kv(["budget_s=1e3", "speed=0.5", "flag=true"]) == {"budget_s": 1000.0, "speed": 0.5,
                                                                          "flag": True}


# --------------------------------------------------------------------------- servo edges

K = CameraIntrinsics.from_vertical_fov(320, 240, 60.0)


@pytest.mark.parametrize("box", [Box(100, 100, 100, 100), Box(100, 100, 100, 140), Box(120, 120, 100, 100),
                                 Box(math.nan, 0, 10, 10), Box(0, 0, math.inf, 10)])
def test_a_box_with_no_area_commands_zero(box):
    error = servo_error(box, K, desired_range_m=0.65)
    assert pd_law(error, None, 0.1, ServoGains()) == Twist.zero()
    assert pd_law(error, ServoError(0.1, 1.0), 0.1, ServoGains()) == Twist.zero()


@pytest.mark.parametrize("fraction", [-0.04, 0.0, math.nan, math.inf])
def test_a_bad_desired_area_commands_zero_and_does_not_raise(fraction):
    error = servo_error(Box(150, 110, 170, 130), K, desired_range_m=0.65, desired_area_fraction=fraction)
    assert pd_law(error, None, 0.1, ServoGains()) == Twist.zero()
    assert math.isnan(range_error_from_box(Box(0, 0, 10, 10), 320, 240, fraction, 1.0))


@pytest.mark.parametrize("pose", [(0.0, 0.0, math.inf), (0.0, 0.0, math.nan), (math.nan, 0.0, 0.0),
                                  (0.0, -math.inf, 0.0)])
def test_drive_to_point_with_a_broken_pose_stops(pose):
    assert drive_to_point(*pose, 2.0, 1.0, 0.5, 1.0) == Twist.zero()
    assert drive_to_point(0.0, 0.0, 0.0, math.inf, 1.0, 0.5, 1.0) == Twist.zero()


def test_drive_to_point_with_unknown_clearance_does_not_drive():
    assert drive_to_point(0.0, 0.0, 0.0, 3.0, 0.0, 0.5, 1.0, clearance_m=math.nan).vx == 0.0


@pytest.mark.parametrize("limits", [(math.nan, 1.0), (0.4, math.nan), (-0.5, 1.0), (0.4, -1.0), (math.inf, 1.0)])
def test_bad_limits_are_refused(limits):
    with pytest.raises(ValueError, match=r"max_(vx|wz) must be (finite|>= 0)"):
        clamp_twist(Twist(50.0, 50.0), *limits)
    with pytest.raises(ValueError, match=r"max_(vx|wz) must be (finite|>= 0)"):
        drive_to_point(0.0, 0.0, 0.0, 3.0, 0.0, *limits)
    with pytest.raises(ValueError):
        check_limits(*limits)


def test_servo_leaf_refuses_bad_configuration():
    from behaviours.servo import ServoToTarget

    with pytest.raises(ValueError, match="max_vx"):
        ServoToTarget(robot=None, gains=ServoGains(max_vx=-0.4))
    with pytest.raises(TypeError, match="ServoGains"):
        ServoToTarget(robot=None, gains={"max_vx": 0.4})


# --------------------------------------------------------------------------- memory over time

def _threads() -> int:
    import os

    return len(os.listdir("/proc/self/task"))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="counts threads in /proc")
def test_back_to_back_episodes_free_their_worlds_and_threads():
    """Each episode's YOLO session owns an onnxruntime thread pool; its tree (a web of reference
    cycles) used to keep it, the MuJoCo world and the GL context until a late gen-2 collection."""
    import weakref

    from sim.episode import run_episode

    threads, roots = [], []
    for seed in range(3):
        episode = run_episode("ball_in_view", seed=seed, detector="yolo")
        roots.append(weakref.ref(episode.root))
        del episode
        threads.append(_threads())
    assert threads[2] == threads[0], threads
    assert roots[0]() is None and roots[1]() is None  # freed by the end of the next episode
