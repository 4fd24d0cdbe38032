"""Missions: whole trees built from the Search and Approach subtrees.

Why: a mission is what a user loads and runs ("find the ball"). Each factory takes the robot
and the detector (wired by whoever runs it: the ``treehound`` CLI, a scenario test, a ROS 2
node) plus keyword parameters, and returns the root of a py_trees tree.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional, Sequence

import py_trees

from behaviours.decorators import SimTimeout
from behaviours.detect import Detect
from behaviours.robot import Robot
from behaviours.select_target import SelectTarget
from perception.control import ServoGains
from perception.detector import Detector
from perception.memory import SpatialMemory
from perception.vlm import Vlm
from perception.vocabulary import detector_class_for
from trees.approach import approach
from trees.composition import beside_perception, continuous
from trees.memory import go_there, memory_first
from trees.patterns import build_pattern
from trees.search import search, vantage_ring


def perceive(robot: Robot, detector: Detector, target_class: str, detect_rate_hz: float = 10.0,
             min_score: float = 0.35) -> py_trees.behaviour.Behaviour:
    """Detect and track: the perception step every mission runs first, every tick."""
    return continuous([Detect(robot, detector, rate_hz=detect_rate_hz), SelectTarget(target_class, min_score=min_score)])


def find_object(robot: Robot, detector: Optional[Detector], target_class: str = "sports ball",
                vantage_points: Optional[Sequence[tuple[float, float]]] = None,
                budget_s: float = 150.0, detect_rate_hz: float = 10.0, stop_distance_m: float = 0.65,
                min_score: float = 0.35, max_speed: float = 0.4, max_yaw_rate: float = 1.0,
                scan_yaw_rate: float = 0.6, query: Optional[str] = None, base_class: Optional[str] = None,
                vlm: Optional[Vlm] = None, pattern: str = "sequential",
                vlm_rate_hz: float = 0.3, memory: "SpatialMemory | str | Path | None" = None,
                memory_local_budget_s: float = 60.0,
                memory_stop_short_m: float = 1.5,
                memory_goal_radius_m: float = 0.8) -> py_trees.behaviour.Behaviour:
    """Find an object, drive to it and stop in front of it.

    Without a ``query`` the object is simply the first of ``target_class`` (YOLO only)::

        MissionBudget (robot-clock timeout)
          FindObject (parallel: perception beside the mission body, every tick)
            Perceive: Detect -> SelectTarget (kept running)
            SearchThenApproach (sequence, re-evaluated every tick)
              Search:   target selected? else scan, then the nearest unvisited vantage point
              Approach: servo until close and centred, then stop

    With a ``query`` ("red ball") the VLM decides which object is meant, following
    ``pattern`` (see ``trees.patterns``: sequential, parallel, adaptive, yolo_only,
    vlm_only). ``base_class`` is the detector class to look for; when not given it is mapped
    from the query (``perception.vocabulary``), and a query outside the detector's classes
    falls back to VLM locate.

    With ``memory`` (a :class:`perception.memory.SpatialMemory` or a file path) the mission is
    memory-first (``trees.memory``): recall the last verified sighting of the query, go
    there, look, and search everywhere only when it is gone (marking the sighting stale);
    a verified success is remembered. Memory needs a query and a verifying pattern.

    Losing the target during the approach makes Search fail its "target selected?" check
    again, which halts the approach (the servo commands zero) and resumes exploring.

    Args:
        robot: the robot.
        detector: the detector (YOLO, ground truth, ...).
        target_class: the detector class to find when there is no query.
        vantage_points: where to look from after the first scan; default a ring of six
            points 2.5 m around the start pose.
        budget_s: robot seconds before the mission fails (robot stopped).
        detect_rate_hz: detector rate in robot-clock Hz.
        stop_distance_m: planar distance from the base to the target's surface to stop at.
        min_score: detections below this score are ignored.
        max_speed: servo clamp on forward speed, m/s.
        max_yaw_rate: servo clamp on yaw rate, rad/s.
        scan_yaw_rate: rad/s of the in-place scan.
        query: the user's description of the object, for the VLM.
        base_class: the detector class candidates must have (default: from the query).
        vlm: the VLM client (needed with a query, except for ``yolo_only``).
        pattern: the hybrid pattern used with a query.
        vlm_rate_hz: VLM locate rate of the parallel and adaptive patterns.
        memory: spatial memory, or the path of its file (opened, created when missing).
        memory_local_budget_s: robot seconds for going to and looking at the recalled place.
        memory_stop_short_m: how far from the recalled point the robot stops to look.
        memory_goal_radius_m: at the recalled place, only candidates this near it count
            (the object may have been nudged; the depth point is noisy at range).

    Returns:
        The mission's root behaviour.
    """
    if not (math.isfinite(budget_s) and budget_s > 0):
        raise ValueError(f"budget_s must be > 0, got {budget_s!r}")
    if vantage_points is None:
        start = robot.pose()
        vantage_points = vantage_ring((start.x, start.y), 2.5, 6, phase_rad=start.yaw)
    if query is not None:
        if not query.strip():
            raise ValueError("query must not be empty")
        classes = list(getattr(detector, "class_names", []) or [])
        if base_class is not None and classes and base_class not in classes:
            raise ValueError(f"base_class {base_class!r} is not a detector class ({', '.join(classes)})")
        resolved = base_class or detector_class_for(query, classes)

        def pattern_tree(points: Sequence[tuple[float, float]], budget: float,
                         explore: Optional[py_trees.behaviour.Behaviour] = None,
                         goal_radius_m: Optional[float] = None) -> py_trees.behaviour.Behaviour:
            return build_pattern(pattern, robot, detector, vlm, query, resolved, points, budget,
                                 stop_distance_m=stop_distance_m, max_speed=max_speed, max_yaw_rate=max_yaw_rate,
                                 detect_rate_hz=detect_rate_hz, vlm_rate_hz=vlm_rate_hz,
                                 scan_yaw_rate=scan_yaw_rate, min_score=min_score, explore=explore,
                                 goal_radius_m=goal_radius_m)

        if memory is None:
            return pattern_tree(vantage_points, budget_s)
        if pattern == "yolo_only":
            raise ValueError("memory needs a verifying pattern: yolo_only never verifies, so it cannot remember")
        if not (math.isfinite(memory_local_budget_s) and memory_local_budget_s > 0):
            raise ValueError(f"memory_local_budget_s must be > 0, got {memory_local_budget_s!r}")
        store = memory if isinstance(memory, SpatialMemory) else SpatialMemory(memory)
        local = pattern_tree((), memory_local_budget_s, goal_radius_m=memory_goal_radius_m,
                             explore=go_there(robot, store, stop_short_m=memory_stop_short_m,
                                              max_yaw_rate=max_yaw_rate))
        local.name = "LocalSearch"
        full = pattern_tree(vantage_points, budget_s)
        full.name = "FullSearch"
        plan = memory_first(robot, store, query, resolved or "object", local, full)
        root = SimTimeout(plan, robot, budget_s, name="MissionBudget")
        root.pattern = f"{full.pattern}+memory"  # type: ignore[attr-defined]
        root.memory = store  # type: ignore[attr-defined]
        return root
    if memory is not None:
        raise ValueError("memory needs a query (only VLM-verified sightings are remembered); run with --query")
    if detector is None:
        raise ValueError("find_object without a query needs a detector")
    gains = ServoGains(max_vx=max_speed, max_wz=max_yaw_rate)
    mission = beside_perception(perceive(robot, detector, target_class, detect_rate_hz, min_score),
                                py_trees.composites.Sequence(name="SearchThenApproach", memory=False, children=[
                                    search(robot, vantage_points, scan_yaw_rate=scan_yaw_rate),
                                    approach(robot, stop_distance_m=stop_distance_m, gains=gains),
                                ]), name="FindObject")
    root = SimTimeout(mission, robot, budget_s, name="MissionBudget")
    root.pattern = "detector_only"  # type: ignore[attr-defined]
    return root
