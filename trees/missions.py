"""Missions: whole trees built from the Search and Approach subtrees.

Why: a mission is what a user loads and runs ("find the ball"). Each factory takes the robot
and the detector (wired by whoever runs it: the ``treehound`` CLI, a scenario test, a ROS 2
node) plus keyword parameters, and returns a :class:`trees.mission.Mission` (the root of a
py_trees tree and what it is). Building one does no heavy work: a memory file is opened,
and the camera read, when the tree is set up.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional, Sequence

import py_trees

from behaviours.decorators import SimTimeout
from behaviours.detect import Detect
from behaviours.select_target import SelectTarget
from perception.detector import Detector
from perception.params import require_query
from perception.vlm.client import Vlm
from perception.vocabulary import detector_class_for
from robot_api.robot import Robot
from trees.composition import continuous
from trees.memory import explore_near_first, memory_first, memory_perception, open_later
from trees.mission import Mission
from trees.patterns import PatternSettings, build_pattern, get_pattern
from trees.search import vantage_ring

if TYPE_CHECKING:  # a type only: importing the store loads the text embedder's dependencies
    from perception.memory import SpatialMemory


def perceive(robot: Robot, detector: Detector, target_class: str, detect_rate_hz: Optional[float] = None,
             min_score: Optional[float] = None) -> py_trees.behaviour.Behaviour:
    """Detect and track: the perception step every mission runs first, every tick.

    ``detect_rate_hz`` and ``min_score`` default to :class:`trees.patterns.PatternSettings`'.
    """
    settings = PatternSettings.from_mapping({k: v for k, v in (("detect_rate_hz", detect_rate_hz),
                                                                ("min_score", min_score)) if v is not None})
    return continuous([Detect(robot, detector, rate_hz=settings.detect_rate_hz),
                       SelectTarget(target_class, min_score=settings.min_score)])


def find_object(robot: Robot, detector: Optional[Detector], target_class: str = "sports ball",
                vantage_points: Optional[Sequence[tuple[float, float]]] = None, query: Optional[str] = None,
                base_class: Optional[str] = None, vlm: Optional[Vlm] = None,
                memory: "SpatialMemory | str | Path | None" = None, settings: Optional[PatternSettings] = None,
                **overrides: Any) -> Mission:
    """Find an object, drive to it and stop in front of it.

    Without a ``query`` the object is simply the first of ``target_class``: the ``yolo_only``
    pattern (``trees.patterns.yolo_only``), reported as ``detector_only``::

        MissionBudget (robot-clock timeout)
          FindObject (parallel: perception beside the mission body, every tick)
            Perceive: Detect -> SelectTarget (kept running)
            SearchThenApproach (sequence, re-evaluated every tick)
              Search:   target selected? else scan, then the next view on the seen map
              Approach: servo until close and centred, then stop

    With a ``query`` ("red ball") the VLM decides which object is meant, following the
    ``pattern`` setting (see ``trees.patterns``: sequential, parallel, adaptive, yolo_only,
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
        vantage_points: where to look from after the first scan with ``search="vantage"``;
            default a ring of six points 2.5 m around the start pose. The default search,
            ``explore``, needs none: it looks from wherever its seen map shows most unseen floor.
        query: the user's description of the object, for the VLM.
        base_class: the detector class candidates must have (default: from the query).
        vlm: the VLM client (needed with a query, except for ``yolo_only``).
        memory: spatial memory, or the path of its file (opened at setup, created when missing).
        settings: the settings as one object (default: the defaults).
        **overrides: settings by name over ``settings`` (``budget_s=60``, ``pattern="parallel"``,
            ``max_speed="0.3"``): the fields of :class:`trees.patterns.PatternSettings`, where
            each is declared with its default, type and check; the keyword form the CLI's
            ``--arg`` and a suite's ``args`` use, converted the same way.

    Returns:
        The :class:`~trees.mission.Mission`.

    Raises:
        ValueError: a keyword that is neither a parameter nor a setting (the settings listed),
            a setting outside its range, a query that is empty, too long or holds a control
            character (``perception.params.require_query``), a base class the detector lacks,
            or a combination that cannot run (memory without a query or with ``yolo_only``).
    """
    settings = PatternSettings.from_mapping(overrides, base=settings, strict=True)
    if query is not None:
        require_query(query)  # the user's words: not empty, no control characters, at most 200 characters
    if vantage_points is None:
        # Only the vantage baseline needs places to look from; exploration chooses its own.
        vantage_points = ()
        if settings.search == "vantage":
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
    classes = list(getattr(detector, "class_names", []) or [])
    if base_class is not None and classes and base_class not in classes:
        raise ValueError(f"base_class {base_class!r} is not a detector class ({', '.join(classes)})")
    detector_class = base_class or detector_class_for(query, classes)
    if memory is None:
        return build_pattern(settings.pattern, robot, detector, vlm, query, detector_class, vantage_points, settings)
    if not get_pattern(settings.pattern).verifies:
        raise ValueError(f"memory needs a verifying pattern: {settings.pattern} never verifies, so it cannot remember")
    store = open_later(memory)
    # The drive to the recalled place goes at the recalled approach's speed: it is a known point
    # on the way to the likeliest place, not a guess to creep up on (its detours scale with it).
    explore = explore_near_first(robot, store, stop_short_m=settings.memory_stop_short_m,
                                 max_yaw_rate=settings.max_yaw_rate,
                                 max_speed=max(settings.max_speed, settings.memory_approach_speed))
    search = build_pattern(settings.pattern, robot, detector, vlm, query, detector_class, vantage_points, settings,
                           explore=explore, ask_on_the_way=True, budget=False,
                           beside=memory_perception(robot, store, query, detector_class or "object", vlm))
    plan = memory_first(robot, store, query, detector_class or "object", search.root,
                        local_budget_s=settings.memory_local_budget_s, local_radius_m=settings.memory_goal_radius_m,
                        full_budget_s=settings.budget_s)
    # The full search has the whole budget from its start (LocalThenFullSearch bounds it); this
    # ceiling adds the local search's own, so a memory never takes time a blind search would have.
    grace_s = settings.memory_local_budget_s
    return Mission(root=SimTimeout(plan, robot, settings.budget_s + grace_s, name="MissionBudget"),
                   pattern=f"{search.pattern}+memory", phases=search.phases, stages=search.stages, memory=store,
                   vlm=vlm, grace_s=grace_s)


# The loader passes the context's ``budget_s`` and the user's settings to ``**overrides``, and no other names.
find_object.keyword_names = PatternSettings.names()  # type: ignore[attr-defined]
