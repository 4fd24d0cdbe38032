"""Mission patterns: the registry, one settings object, the Mission, and no work at build time."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import py_trees
import pytest

from behaviours.phase import MissionPhases, Phase, Trigger
from behaviours.scan import Scan
from behaviours.verify import VerifyTarget
from perception.types import Pose2D
from trees.memory import DeferredMemory, MemoryFirst
from trees.mission import Mission, as_mission
from trees.missions import find_object
from trees.patterns import (PATTERNS, PatternSettings, PatternSpec, PatternTree, build_pattern, pattern_names,
                            register)
from trees.patterns import registry
from trees.render import mission_phase

ROOT = Path(__file__).resolve().parents[1]
CLASSES = ["sports ball", "bottle", "cup", "suitcase"]


class BlindRobot:
    """A robot that may be built for but never looked through or moved."""

    def now(self) -> float:
        return 0.0

    def observe(self):
        raise AssertionError("building a tree must not look through the camera")

    def command(self, twist) -> None:
        raise AssertionError("building a tree must not move the robot")

    def pose(self) -> Pose2D:
        return Pose2D(0.0, 0.0, 0.0)


class Detector:
    class_names = CLASSES

    def detect(self, image):
        return []


def shape(node: py_trees.behaviour.Behaviour) -> list[tuple[str, str]]:
    return [(type(n).__name__, n.name) for n in node.iterate()]


# --------------------------------------------------------------------------- registry


def test_the_built_in_patterns_are_registered_in_order():
    assert PATTERNS == ("sequential", "parallel", "adaptive", "yolo_only", "vlm_only")


@pytest.mark.parametrize("pattern", PATTERNS)
def test_every_pattern_builds_without_looking_or_moving(pattern):
    # parallel and adaptive scan at a rate that depends on the camera's field of view: it is
    # asked when the tree is set up, not while it is built.
    mission = build_pattern(pattern, BlindRobot(), Detector(), object(), "red ball", "sports ball", [(1.0, 0.0)])
    assert isinstance(mission, Mission) and mission.pattern == pattern
    assert mission.root.name == "MissionBudget"
    assert not hasattr(mission.root, "pattern") and not hasattr(mission.root, "phases")


def test_the_camera_rate_is_read_at_setup():
    class Intrinsics:
        horizontal_fov = 1.0

    class Frame:
        intrinsics = Intrinsics()

    class LookingRobot(BlindRobot):
        looks = 0

        def observe(self):
            self.looks += 1
            return Frame()

    robot = LookingRobot()
    mission = build_pattern("parallel", robot, Detector(), object(), "red ball", "sports ball", [(1.0, 0.0)],
                            vlm_rate_hz=0.3, scan_yaw_rate=0.6)
    assert robot.looks == 0
    (scan,) = [n for n in mission.root.iterate() if isinstance(n, Scan)]
    scan.setup()
    assert robot.looks == 1 and scan.yaw_rate == pytest.approx(min(0.6, 0.8 * 1.0 * 0.3))


def test_unknown_pattern_is_one_clear_error():
    with pytest.raises(ValueError, match=r"unknown pattern 'telepathy' \(known: sequential, parallel, adaptive, "
                                         r"yolo_only, vlm_only\)"):
        build_pattern("telepathy", BlindRobot(), Detector(), object(), "red ball", "sports ball", [])
    with pytest.raises(ValueError, match="unknown pattern 'telepathy'"):
        find_object(BlindRobot(), Detector(), query="red ball", vlm=object(), pattern="telepathy")


def test_a_registered_pattern_is_built_like_the_others():
    def build(ctx):
        return PatternTree("Idle", [], py_trees.behaviours.Running(name="Idle"))

    register(PatternSpec("idle", build, needs_class=False))
    try:
        assert "idle" in pattern_names()
        mission = find_object(BlindRobot(), Detector(), query="red ball", vlm=object(), pattern="idle")
        assert mission.pattern == "idle"
        assert mission.root.name == "MissionBudget" and mission.root.decorated.name == "Idle"
    finally:
        del registry._REGISTRY["idle"]
    assert "idle" not in pattern_names()


def test_without_a_vlm_or_a_class():
    with pytest.raises(ValueError, match="the parallel pattern needs a VLM"):
        build_pattern("parallel", BlindRobot(), Detector(), None, "red ball", "sports ball", [])
    with pytest.raises(ValueError, match="yolo_only needs a detector class; 'red thing' names none"):
        build_pattern("yolo_only", BlindRobot(), Detector(), None, "red thing", None, [])
    fallback = build_pattern("adaptive", BlindRobot(), Detector(), object(), "red thing", None, [])
    assert fallback.pattern == "vlm_only"


def test_find_object_without_a_query_is_the_yolo_only_tree():
    robot = BlindRobot()
    plain = find_object(robot, Detector(), target_class="cup", vantage_points=[(1.0, 0.0)])
    yolo = build_pattern("yolo_only", robot, Detector(), None, None, "cup", [(1.0, 0.0)], name="FindObject")
    assert plain.pattern == "detector_only"
    assert shape(plain.root) == shape(yolo.root)


def test_adaptive_verifies_with_the_shared_steps():
    def verify_leaves(pattern):
        mission = build_pattern(pattern, BlindRobot(), Detector(), object(), "red ball", "sports ball", [])
        (steps,) = mission.stages[Phase.VERIFY]
        return shape(steps), [n for n in steps.iterate() if isinstance(n, VerifyTarget)]

    adaptive_shape, (final,) = verify_leaves("adaptive")
    assert adaptive_shape == verify_leaves("sequential")[0]
    assert final.name == "FinalVerify"


# --------------------------------------------------------------------------- settings


def test_settings_are_checked_once_with_the_shared_words():
    with pytest.raises(ValueError, match=r"budget_s must be in \[1, 86400\] s, got -5"):
        PatternSettings(budget_s=-5)
    with pytest.raises(ValueError, match=r"budget_s must be in \[1, 86400\] s, got inf"):
        PatternSettings(budget_s=float("inf"))
    with pytest.raises(ValueError, match="detect_rate_hz must be a number, got True"):
        PatternSettings(detect_rate_hz=True)
    with pytest.raises(ValueError, match="scan_yaw_rate must be a non-zero number"):
        PatternSettings(scan_yaw_rate=0.0)
    with pytest.raises(ValueError, match=r"max_speed must be in \[0.05, 1.5\] m/s, got 0.0"):
        find_object(BlindRobot(), Detector(), max_speed=0.0)
    assert PatternSettings(scan_yaw_rate=-0.6).scan_yaw_rate == -0.6  # the sign is the direction


def test_settings_from_a_mapping_ignore_other_keys_and_keep_the_base():
    base = PatternSettings(pattern="parallel", max_speed=0.3)
    settings = PatternSettings.from_mapping({"budget_s": 40, "query": "red ball"}, base=base)
    assert (settings.pattern, settings.max_speed, settings.budget_s) == ("parallel", 0.3, 40)


def test_find_object_takes_the_settings_object():
    settings = PatternSettings(pattern="vlm_only", budget_s=33.0)
    mission = find_object(BlindRobot(), Detector(), query="red ball", vlm=object(), settings=settings)
    assert mission.pattern == "vlm_only" and mission.root.duration_s == 33.0
    # a keyword given beside it wins where it differs from its default
    assert find_object(BlindRobot(), Detector(), query="red ball", vlm=object(), settings=settings,
                       budget_s=20.0).root.duration_s == 20.0


def test_the_suite_file_refuses_what_the_mission_would(tmp_path):
    from treehound.evaluation.suite import SuiteError, suite_from_dict

    world = {"scenario": "ball_in_view"}
    with pytest.raises(SuiteError, match="unknown pattern 'telepathy'"):
        suite_from_dict({"name": "s", "worlds": [world], "patterns": ["telepathy"]}, base=tmp_path)
    with pytest.raises(SuiteError, match=r"budget_s must be in \[1, 86400\] s"):
        suite_from_dict({"name": "s", "worlds": [world], "args": {"budget_s": -1}}, base=tmp_path)


# --------------------------------------------------------------------------- memory-first, build-time work


def test_building_with_a_memory_path_opens_nothing(tmp_path):
    path = tmp_path / "memory.db"
    mission = find_object(BlindRobot(), Detector(), query="red ball", vlm=object(), memory=path)
    assert mission.pattern == "sequential+memory"
    assert isinstance(mission.memory, DeferredMemory) and not mission.memory.is_open
    assert not path.exists()  # neither created nor migrated by building
    (plan,) = [n for n in mission.root.iterate() if isinstance(n, MemoryFirst)]
    plan.setup()
    try:
        assert mission.memory.is_open and path.exists()
    finally:
        mission.memory.close()


def test_building_a_memory_mission_loads_no_model(tmp_path):
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(ROOT)!r})
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_patterns import BlindRobot, Detector
        from trees.missions import find_object
        find_object(BlindRobot(), Detector(), query="red ball", vlm=object(), pattern="parallel",
                    memory={str(tmp_path / 'm.db')!r})
        heavy = sorted(m for m in ("torch", "sentence_transformers", "onnxruntime") if m in sys.modules)
        print("heavy:", heavy)
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "heavy: []" in out.stdout


def test_memory_needs_a_verifying_pattern(tmp_path):
    path = tmp_path / "x.db"
    with pytest.raises(ValueError, match="yolo_only never verifies"):
        find_object(BlindRobot(), Detector(), query="red ball", vlm=object(), pattern="yolo_only", memory=path)
    assert not path.exists()


# --------------------------------------------------------------------------- the mission and its phase


def test_the_phase_comes_from_the_mission_not_from_node_names():
    mission = build_pattern("sequential", BlindRobot(), Detector(), object(), "red ball", "sports ball", [])
    (search,) = mission.stages[Phase.SEARCH]
    search.name = "Explore the room"  # a renamed stage is still the search
    search.status = py_trees.common.Status.RUNNING
    mission.root.status = py_trees.common.Status.RUNNING
    assert mission_phase(mission) == "Search"
    assert mission_phase(mission.root) == "Search"  # the root finds its mission
    impostor = py_trees.composites.Sequence(name="Search", memory=False, children=[])
    impostor.status = py_trees.common.Status.RUNNING
    assert mission_phase(impostor) == "idle"  # a node merely named like a phase is none


def test_as_mission_wraps_a_bare_root():
    root = py_trees.behaviours.Success(name="mine")
    mission = as_mission(root)
    assert mission.pattern == "custom" and mission.root is root and as_mission(mission) is mission


def test_phases_are_typed():
    phases = MissionPhases(lambda: 1.0)
    assert phases.phase is Phase.SEARCH
    assert phases.fire(Trigger.FOUND) and phases.phase is Phase.APPROACH
    (change,) = phases.history
    assert (change.trigger, change.source, change.dest) == (Trigger.FOUND, Phase.SEARCH, Phase.APPROACH)
    assert phases.phase == "approach" and str(phases.phase) == "approach"  # the machine's and a log's word
