"""Missions: whole trees built from the Search and Approach subtrees.

Why: a mission is what a user loads and runs ("find the ball"). Each factory takes the robot
and the detector (wired by whoever runs it: the ``treehound`` CLI, a scenario test, a ROS 2
node) plus keyword parameters, and returns the root of a py_trees tree.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import py_trees

from behaviours.decorators import SimTimeout
from behaviours.detect import Detect
from behaviours.robot import Robot
from behaviours.select_target import SelectTarget
from perception.control import ServoGains
from perception.detector import Detector
from trees.approach import approach
from trees.search import search, vantage_ring


def perceive(robot: Robot, detector: Detector, target_class: str, detect_rate_hz: float = 10.0,
             min_score: float = 0.35) -> py_trees.behaviour.Behaviour:
    """Detect and track: the perception step every mission runs first, every tick."""
    return py_trees.composites.Sequence(name="Perceive", memory=False, children=[
        Detect(robot, detector, rate_hz=detect_rate_hz),
        SelectTarget(target_class, min_score=min_score),
    ])


def find_object(robot: Robot, detector: Detector, target_class: str = "sports ball",
                vantage_points: Optional[Sequence[tuple[float, float]]] = None,
                budget_s: float = 150.0, detect_rate_hz: float = 10.0, stop_distance_m: float = 0.65,
                min_score: float = 0.35, max_speed: float = 0.4, max_yaw_rate: float = 1.0,
                scan_yaw_rate: float = 0.6) -> py_trees.behaviour.Behaviour:
    """Find an object of ``target_class``, drive to it and stop in front of it.

    The tree::

        MissionBudget (robot-clock timeout)
          FindObject (sequence, re-evaluated every tick)
            Perceive: Detect -> SelectTarget
            Search:   target selected? else scan, then the nearest unvisited vantage point
            Approach: servo until close and centred, then stop

    Losing the target during the approach makes Search fail its "target selected?" check
    again, which halts the approach (the servo commands zero) and resumes exploring.

    Args:
        robot: the robot.
        detector: the detector (YOLO, ground truth, ...).
        target_class: the detector class to find.
        vantage_points: where to look from after the first scan; default a ring of six
            points 2.5 m around the start pose.
        budget_s: robot seconds before the mission fails (robot stopped).
        detect_rate_hz: detector rate in robot-clock Hz.
        stop_distance_m: planar distance from the base to the target's surface to stop at.
        min_score: detections below this score are ignored.
        max_speed: servo clamp on forward speed, m/s.
        max_yaw_rate: servo clamp on yaw rate, rad/s.
        scan_yaw_rate: rad/s of the in-place scan.

    Returns:
        The mission's root behaviour.
    """
    if not (math.isfinite(budget_s) and budget_s > 0):
        raise ValueError(f"budget_s must be > 0, got {budget_s!r}")
    if vantage_points is None:
        start = robot.pose()
        vantage_points = vantage_ring((start.x, start.y), 2.5, 6, phase_rad=start.yaw)
    gains = ServoGains(max_vx=max_speed, max_wz=max_yaw_rate)
    mission = py_trees.composites.Sequence(name="FindObject", memory=False, children=[
        perceive(robot, detector, target_class, detect_rate_hz, min_score),
        search(robot, vantage_points, scan_yaw_rate=scan_yaw_rate),
        approach(robot, stop_distance_m=stop_distance_m, gains=gains),
    ])
    return SimTimeout(mission, robot, budget_s, name="MissionBudget")
