"""Missions: whole trees built from the Search and Approach subtrees.

Why: a mission is what a user loads and runs ("find the ball"). Each factory takes the robot
and the detector (wired by whoever runs it: the ``treehound`` CLI, a scenario test, a ROS 2
node) plus keyword parameters, and returns a :class:`trees.mission.Mission` (the root of a
py_trees tree and what it is). Building one does no heavy work: a memory file is opened,
and the camera read, when the tree is set up.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Optional, Sequence

import py_trees

from behaviours.decorators import SimTimeout
from behaviours.detect import Detect
from behaviours.robot import Robot
from behaviours.select_target import SelectTarget
from perception.detector import Detector
from perception.vlm.client import Vlm
from perception.vocabulary import detector_class_for
from trees.composition import continuous
from trees.memory import explore_near_first, memory_first, open_later
from trees.mission import Mission
from trees.patterns import PatternSettings, build_pattern, get_pattern
from trees.search import vantage_ring

if TYPE_CHECKING:  # a type only: importing the store loads the text embedder's dependencies
    from perception.memory import SpatialMemory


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
                memory_goal_radius_m: float = 0.8, settings: Optional[PatternSettings] = None) -> Mission:
    """Find an object, drive to it and stop in front of it.

    Without a ``query`` the object is simply the first of ``target_class``: the ``yolo_only``
    pattern (``trees.patterns.yolo_only``), reported as ``detector_only``::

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

    With ``memory`` (a :class:`perception.memory.SpatialMemory` or a file path, opened when
    the tree is set up) the mission is memory-first (``trees.memory``): recall the last
    verified sighting of the query, go there, look, and search everywhere only when it is
    gone (marking the sighting stale); a verified success is remembered. Memory needs a
    query and a verifying pattern.

    Losing the target during the approach makes Search fail its "target selected?" check
    again, which halts the approach (the servo commands zero) and resumes exploring.

    Args:
        robot: the robot.
        detector: the detector (YOLO, ground truth, ...).
        target_class: the detector class to find when there is no query.
        vantage_points: where to look from after the first scan; default a ring of six
            points 2.5 m around the start pose.
        budget_s, detect_rate_hz, stop_distance_m, min_score, max_speed, max_yaw_rate,
            scan_yaw_rate, pattern, vlm_rate_hz, memory_local_budget_s, memory_stop_short_m,
            memory_goal_radius_m: the fields of :class:`trees.patterns.PatternSettings`
            (the keyword form the CLI's ``--arg`` and a suite's ``args`` use).
        query: the user's description of the object, for the VLM.
        base_class: the detector class candidates must have (default: from the query).
        vlm: the VLM client (needed with a query, except for ``yolo_only``).
        memory: spatial memory, or the path of its file (opened at setup, created when missing).
        settings: the settings as one object; the keyword settings given here replace its
            fields only where they differ from their defaults.

    Returns:
        The :class:`~trees.mission.Mission`.

    Raises:
        ValueError: a bad setting, an empty query, a base class the detector lacks, or a
            combination that cannot run (memory without a query or with ``yolo_only``).
    """
    given = dict(pattern=pattern, budget_s=budget_s, stop_distance_m=stop_distance_m, max_speed=max_speed,
                 max_yaw_rate=max_yaw_rate, detect_rate_hz=detect_rate_hz, vlm_rate_hz=vlm_rate_hz,
                 scan_yaw_rate=scan_yaw_rate, min_score=min_score, memory_local_budget_s=memory_local_budget_s,
                 memory_stop_short_m=memory_stop_short_m, memory_goal_radius_m=memory_goal_radius_m)
    if settings is not None:
        defaults = PatternSettings()
        given = {k: v for k, v in given.items() if v != getattr(defaults, k)}
    settings = PatternSettings.from_mapping(given, base=settings)
    if vantage_points is None:
        start = robot.pose()
        vantage_points = vantage_ring((start.x, start.y), 2.5, 6, phase_rad=start.yaw)
    if query is None:
        if memory is not None:
            raise ValueError("memory needs a query (only VLM-verified sightings are remembered); run with --query")
        if detector is None:
            raise ValueError("find_object without a query needs a detector")
        mission = build_pattern("yolo_only", robot, detector, None, None, target_class, vantage_points, settings,
                                name="FindObject")
        return mission.with_root(mission.root, pattern="detector_only")
    if not query.strip():
        raise ValueError("query must not be empty")
    classes = list(getattr(detector, "class_names", []) or [])
    if base_class is not None and classes and base_class not in classes:
        raise ValueError(f"base_class {base_class!r} is not a detector class ({', '.join(classes)})")
    resolved = base_class or detector_class_for(query, classes)
    if memory is None:
        return build_pattern(settings.pattern, robot, detector, vlm, query, resolved, vantage_points, settings)
    if not get_pattern(settings.pattern).verifies:
        raise ValueError(f"memory needs a verifying pattern: {settings.pattern} never verifies, so it cannot remember")
    store = open_later(memory)
    explore = explore_near_first(robot, store, stop_short_m=settings.memory_stop_short_m,
                                 max_yaw_rate=settings.max_yaw_rate)
    search = build_pattern(settings.pattern, robot, detector, vlm, query, resolved, vantage_points, settings,
                           explore=explore, budget=False)
    plan = memory_first(robot, store, query, resolved or "object", search.root,
                        local_budget_s=settings.memory_local_budget_s, local_radius_m=settings.memory_goal_radius_m)
    return Mission(root=SimTimeout(plan, robot, settings.budget_s, name="MissionBudget"),
                   pattern=f"{search.pattern}+memory", phases=search.phases, stages=search.stages, memory=store)
