"""Memory-first missions build their pattern once and run it twice: a local run, then afresh.

What is asserted: a memory mission holds one set of the pattern's leaves (the same as the
plain pattern, plus the memory leaves); LocalSearchFirst tells the leaves where to look,
switches to the full search in the tick the local one ends (failed or out of time), and
each run of the pattern starts with no track, no opinions and the search phase.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import py_trees
import pytest

from behaviours import keys
from behaviours.local_search_first import LocalArea, LocalSearchFirst, LocalSearchReport
from behaviours.phase import MissionPhases, Phase, Trigger
from behaviours.select_target import SelectTarget
from perception.types import Box, CameraIntrinsics, Detection, Observation, Pose3D
from perception.vlm.opinions import Opinion, OpinionLedger, Viewpoint
from tests.test_patterns import BlindRobot, Detector
from trees.composition import PatternRun, beside_perception, continuous
from trees.missions import find_object
from trees.run_state import RunScoped, start_run

S = py_trees.common.Status


class Clock:
    """A robot clock that the test moves by hand."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t


class Scripted(py_trees.behaviour.Behaviour):
    """A leaf that returns the next status of a script each tick and counts its runs."""

    def __init__(self, script: list[S], name: str = "Scripted") -> None:
        super().__init__(name=name)
        self.script = list(script)
        self.runs = 0
        self.ticks = 0

    def new_run(self) -> None:
        self.runs += 1

    def update(self) -> S:
        self.ticks += 1
        return self.script.pop(0) if self.script else S.RUNNING


def _leaf_counts(root: py_trees.behaviour.Behaviour) -> Counter:
    return Counter(type(n).__name__ for n in root.iterate())


@pytest.mark.parametrize("pattern", ["sequential", "parallel", "adaptive", "vlm_only"])
def test_a_memory_mission_holds_one_set_of_the_patterns_leaves(pattern, tmp_path):
    plain = find_object(BlindRobot(), Detector(), query="red ball", vlm=object(), pattern=pattern)
    memory = find_object(BlindRobot(), Detector(), query="red ball", vlm=object(), pattern=pattern,
                         memory=tmp_path / "m.db")
    plain_counts, memory_counts = _leaf_counts(plain.root), _leaf_counts(memory.root)
    assert not plain_counts - memory_counts  # every node of the plain pattern is there ...
    added = memory_counts - plain_counts  # ... once: what memory adds is the memory plan alone
    assert {"Detect", "LocateWithVlm", "SelectTarget", "VerifyTarget", "PatternRun"}.isdisjoint(added), added
    assert (added["LocalSearchFirst"] == added["Recall"] == added["Remember"] == added["MarkStale"]
            == added["NoteSightings"] == added["RememberedDoubt"] == 1)
    # AskAhead is a VerifyTarget of its own kind: it asks without stopping, beside perception; the
    # candidate at the recalled place has a servo of its own (faster), picked by AtRecalledPlace?,
    # and AskedAhead? lets the candidate check leave the questions to AskAhead
    detector_candidates = pattern != "vlm_only"
    assert (added["AskAhead"] == added["ServoToTarget"] == added["AtRecalledPlace"] == added["AskedAhead"]
            == (1 if detector_candidates else 0))
    assert set(added) <= {"MemoryFirst", "FailureIsSuccess", "Recall", "LocalSearchFirst", "Remember", "Selector",
                          "Sequence", "SearchingLocally", "Inverter", "DriveTo", "SimWait", "MarkStale", "Failure",
                          "RecalledPlaceSeen", "Parallel", "NoteSightings", "RememberedDoubt", "SuccessIsRunning",
                          "AskAhead", "AtRecalledPlace", "AskedAhead", "ServoToTarget"}
    assert memory.phases is not None if pattern == "adaptive" else memory.phases is None


def test_start_run_resets_every_run_scoped_node_and_the_shared_state_first():
    order = []

    class Shared:
        def new_run(self) -> None:
            order.append("shared")

    class Leaf(Scripted):
        def new_run(self) -> None:
            order.append(self.name)

    root = py_trees.composites.Sequence("root", memory=False, children=[Leaf([], "a"), Leaf([], "b"),
                                                                       py_trees.behaviours.Running("plain")])
    assert isinstance(Shared(), RunScoped) and not isinstance(py_trees.behaviours.Running("x"), RunScoped)
    start_run(root, [Shared()])
    assert order == ["shared", "a", "b"]


def test_a_pattern_run_starts_afresh_only_when_it_starts_not_every_tick():
    perception = Scripted([S.SUCCESS] * 10, "perceive")
    body = Scripted([S.RUNNING, S.RUNNING, S.FAILURE, S.RUNNING], "body")
    run = beside_perception(continuous([perception]), body, name="Pattern")
    assert isinstance(run, PatternRun)
    for _ in range(3):
        run.tick_once()
    assert run.status == S.FAILURE and (perception.runs, body.runs) == (1, 1)
    run.tick_once()  # entered again after it ended: a new run
    assert (perception.runs, body.runs) == (2, 2)


def _local_first(script: list[S], budget_s: float = 10.0, goal=(2.0, 1.0), full_budget_s=None):
    clock = Clock()
    child = beside_perception(continuous([Scripted([], "perceive")]), Scripted(script, "body"), name="Pattern")
    node = LocalSearchFirst(child, clock, local_budget_s=budget_s, radius_m=0.7, full_budget_s=full_budget_s)
    writer = py_trees.blackboard.Client(name="test")
    writer.register_key(keys.GOAL_POINT.name, access=py_trees.common.Access.WRITE)
    writer.set(keys.GOAL_POINT.name, goal, overwrite=True)
    node.setup()
    return clock, node, child.children[1]


def _local() -> object:
    return py_trees.blackboard.Blackboard.storage.get(keys.LOCAL_SEARCH.name)


def test_a_failed_local_search_becomes_the_full_search_in_the_same_tick():
    clock, node, body = _local_first([S.RUNNING, S.FAILURE, S.RUNNING, S.SUCCESS])
    node.tick_once()
    assert _local() == LocalArea((2.0, 1.0), 0.7) and node.status == S.RUNNING
    clock.t = 1.0
    node.tick_once()  # the local run fails; the full run starts and is ticked at once
    assert _local() is None and node.local_outcome == "not there"
    assert py_trees.blackboard.Blackboard.storage[keys.MEMORY_LOCAL_SEARCH.name] == LocalSearchReport(
        "not there", 1.0, LocalArea((2.0, 1.0), 0.7))  # the area: the full search's first looks are there
    assert (body.runs, body.ticks, node.status) == (2, 3, S.RUNNING)
    node.tick_once()
    assert node.status == S.SUCCESS


def test_a_local_search_out_of_time_is_stopped_and_the_full_search_starts():
    clock, node, body = _local_first([S.RUNNING] * 5, budget_s=10.0)
    node.tick_once()
    clock.t = 9.9
    node.tick_once()
    assert _local() is not None
    clock.t = 10.0
    node.tick_once()
    assert _local() is None and node.local_outcome.startswith("timed out")
    assert body.runs == 2 and node.status == S.RUNNING
    clock.t = 100.0
    node.tick_once()  # the full search has no budget of its own: the mission's bounds it
    assert node.status == S.RUNNING


def test_the_full_search_has_its_whole_budget_from_its_start_whatever_the_local_search_spent():
    clock, node, body = _local_first([S.RUNNING] * 50, budget_s=10.0, full_budget_s=30.0)
    node.tick_once()
    clock.t = 10.0
    node.tick_once()  # the local search ran out of time at t=10: the full search's 30 s start now
    assert _local() is None and node.local_spent_s == pytest.approx(10.0)
    clock.t = 39.9  # a budget counted from the mission's start would have ended at t=30
    node.tick_once()
    assert node.status == S.RUNNING and not node.timed_out
    clock.t = 40.0
    node.tick_once()
    assert node.status == S.FAILURE and node.timed_out and body.status == S.INVALID
    assert "full search timed out after 30s" in node.feedback_message


def test_without_a_recalled_place_the_full_budget_counts_from_the_start():
    clock, node, body = _local_first([S.RUNNING] * 50, goal=None, full_budget_s=30.0)
    node.tick_once()
    clock.t = 30.0
    node.tick_once()
    assert node.status == S.FAILURE and node.timed_out


def test_a_memory_mission_is_bounded_by_its_budget_plus_the_local_search(tmp_path):
    robot = BlindRobot()
    mission = find_object(robot, Detector(), query="red ball", vlm=object(), memory=tmp_path / "m.db", budget_s=40.0,
                          memory_local_budget_s=15.0)
    assert mission.grace_s == 15.0 and mission.root.duration_s == 55.0
    inner = next(n for n in mission.root.iterate() if isinstance(n, LocalSearchFirst))
    assert inner.full_budget_s == 40.0 and inner.local_budget_s == 15.0


def test_a_local_search_that_finds_it_reports_so_and_memory_effect_says_what_memory_did():
    from trees.mission import memory_effect

    clock, node, body = _local_first([S.RUNNING, S.SUCCESS, S.RUNNING, S.SUCCESS])
    verified = py_trees.blackboard.Client(name="verifier")
    verified.register_key(keys.VERIFIED_POINTS.name, access=py_trees.common.Access.WRITE)
    verified.set(keys.VERIFIED_POINTS.name, ((2.3, 1.2, 0.1),), overwrite=True)  # 0.36 m from the place
    node.tick_once()
    clock.t = 4.5
    node.tick_once()
    report = py_trees.blackboard.Blackboard.storage[keys.MEMORY_LOCAL_SEARCH.name]
    assert node.status == S.SUCCESS and report == LocalSearchReport("found there", 4.5, LocalArea((2.0, 1.0), 0.7))
    verified.set(keys.VERIFIED_POINTS.name, ((5.0, -1.0, 0.1),), overwrite=True)  # seen on the way, moved
    node.tick_once()
    clock.t = 9.0
    node.tick_once()
    assert py_trees.blackboard.Blackboard.storage[keys.MEMORY_LOCAL_SEARCH.name].outcome == "found elsewhere"
    hit = type("Hit", (), {"observation": type("Record", (), {"source": "vlm_named"})()})()
    found = memory_effect(hit, report, [], [{"id": 3}], {"yolo": 4, "vlm_named": 1})
    assert found == {"recalled": "vlm_named", "local_search": "found there", "local_search_s": 4.5,
                     "confirmed": True, "found_stale": False, "time_lost_s": 0.0,
                     "records_written": {"vlm_verified": 1, "yolo": 4, "vlm_named": 1}}
    gone = memory_effect(hit, LocalSearchReport("not there", 7.25), [9], [], {"yolo": 0, "vlm_named": 0})
    assert gone["found_stale"] and gone["time_lost_s"] == 7.25 and not gone["confirmed"]
    assert memory_effect(None, None, [], [], {})["local_search"] == "nothing recalled"


def test_without_a_recalled_place_there_is_no_local_search_and_a_failure_is_final():
    clock, node, body = _local_first([S.FAILURE], goal=None)
    node.tick_once()
    assert _local() is None and body.runs == 1 and node.status == S.FAILURE


def _observation(stamp: float) -> Observation:
    intrinsics = CameraIntrinsics(width=64, height=48, fx=50.0, fy=50.0, cx=32.0, cy=24.0)
    depth = np.full((48, 64), 2.0, dtype=np.float32)
    return Observation(stamp=stamp, camera_pose=Pose3D(np.zeros(3), np.eye(3)), intrinsics=intrinsics,
                       rgb=np.zeros((48, 64, 3), np.uint8), depth=depth)


def test_select_target_takes_up_only_candidates_near_the_local_place_and_needs_no_sighting_there():
    select = SelectTarget("sports ball", require_sighting=True)
    select.setup()
    board = py_trees.blackboard.Client(name="test")
    for key in (keys.OBSERVATION, keys.DETECTIONS, keys.LOCAL_SEARCH, keys.VLM_SIGHTING):
        board.register_key(key.name, access=py_trees.common.Access.WRITE)
    board.set(keys.VLM_SIGHTING.name, None, overwrite=True)
    ball = Detection(Box(28.0, 20.0, 36.0, 28.0), "sports ball", 0.9)
    board.set(keys.DETECTIONS.name, (ball,), overwrite=True)
    observation = _observation(1.0)
    point = select._point_of(ball, observation)
    assert point is not None

    def track_after(local, stamp):
        select.new_run()
        board.set(keys.LOCAL_SEARCH.name, local, overwrite=True)
        board.set(keys.OBSERVATION.name, _observation(stamp), overwrite=True)
        select.tick_once()
        return py_trees.blackboard.Blackboard.storage[keys.TARGET_TRACK.name]

    assert track_after(None, 1.0) is None  # no sighting, no local search: nothing may start
    assert track_after(LocalArea((point[0] + 3.0, point[1]), 0.8), 2.0) is None  # far from the place
    near = track_after(LocalArea((point[0] + 0.3, point[1]), 0.8), 3.0)
    assert near is not None and near.label == "sports ball"


def test_a_candidate_where_memory_knows_something_else_is_taken_up_only_when_no_other_is_in_view():
    select = SelectTarget("sports ball")  # the sequential pattern's: no sighting needed
    select.setup()
    board = py_trees.blackboard.Client(name="test")
    for key in (keys.OBSERVATION, keys.DETECTIONS, keys.LOCAL_SEARCH, keys.VLM_SIGHTING, keys.DOUBTED_PLACES):
        board.register_key(key.name, access=py_trees.common.Access.WRITE)
    board.set(keys.VLM_SIGHTING.name, None, overwrite=True)
    board.set(keys.LOCAL_SEARCH.name, None, overwrite=True)
    left = Detection(Box(4.0, 20.0, 12.0, 28.0), "sports ball", 0.95)
    right = Detection(Box(50.0, 20.0, 58.0, 28.0), "sports ball", 0.6)
    board.set(keys.DOUBTED_PLACES.name, (select._point_of(left, _observation(1.0)),), overwrite=True)

    def track_after(detections, stamp):
        select.new_run()
        board.set(keys.DETECTIONS.name, tuple(detections), overwrite=True)
        board.set(keys.OBSERVATION.name, _observation(stamp), overwrite=True)
        select.tick_once()
        return py_trees.blackboard.Blackboard.storage[keys.TARGET_TRACK.name]

    assert track_after([left, right], 1.0).box.center[0] > 32  # the weaker one: the other is doubted
    alone = track_after([left], 2.0)  # alone in view, a doubted candidate is judged as always
    assert alone is not None and alone.box.center[0] < 32


def test_new_runs_forget_the_track_the_opinions_and_the_phase_but_not_the_track_ids():
    select = SelectTarget("sports ball")
    select.tracker.step(0.0, Box(0.0, 0.0, 10.0, 10.0))
    select._track_id = 4
    assert select.tracker.active
    select.new_run()
    assert not select.tracker.active and select._track_id == 4

    ledger = OpinionLedger()
    opinion = Opinion(True, 0.9, "red", Viewpoint(0.0, 0.0, 20.0, 1.0))
    ledger.add(1, (1.0, 1.0, 0.0), opinion)
    ledger.new_run()
    assert ledger.opinions(1, (1.0, 1.0, 0.0)) == []

    clock = Clock()
    phases = MissionPhases(clock.now)
    phases.new_run()
    assert phases.history == []  # already searching: nothing to restart
    assert phases.fire(Trigger.FOUND) and phases.fire(Trigger.ARRIVED)
    phases.new_run()
    assert phases.phase is Phase.SEARCH and phases.history[-1].trigger is Trigger.RESTART


def test_the_memory_mission_tree_text_names_the_local_then_full_search(tmp_path):
    mission = find_object(BlindRobot(), Detector(), query="red ball", vlm=object(), memory=tmp_path / "m.db")
    names = [n.name for n in mission.root.iterate()]
    for name in ("MemoryFirst", "Recall", "LocalThenFullSearch", "ExploreNearFirst", "NearRecalled", "GoThere",
                 "Everywhere", "Remember"):
        assert name in names, name
    assert "LocalSearch" not in names and "FullSearch" not in names


def test_a_recalled_place_counts_as_looked_at_only_while_in_the_cameras_view():
    import math

    from behaviours.place_seen import in_view
    from perception.types import Pose2D

    intrinsics = CameraIntrinsics(width=320, height=240, fx=277.0, fy=277.0, cx=160.0, cy=120.0)
    half = 0.5 * intrinsics.horizontal_fov
    assert math.degrees(half) == pytest.approx(30.0, abs=0.1)
    assert in_view(Pose2D(0.0, 0.0, 0.0), (2.0, 0.5), half, 3.0)            # ahead, 14 deg off the axis
    assert not in_view(Pose2D(0.0, 0.0, math.pi), (2.0, 0.5), half, 3.0)    # behind the camera
    assert not in_view(Pose2D(0.0, 0.0, 0.0), (2.0, 1.4), half, 3.0)        # 35 deg: outside the frame
    assert not in_view(Pose2D(0.0, 0.0, 0.0), (3.5, 0.0), half, 3.0)        # beyond the seen range
