"""The Approach subtree: servo to the tracked target and stop in front of it.

Why a subtree factory: every mission ends its approach the same way (close enough and facing
the target, then a stop), whatever found the target.
"""

from __future__ import annotations

import math
from typing import Optional

import py_trees

from behaviours.at_recalled_place import AtRecalledPlace
from behaviours.have_target import HaveTarget
from behaviours.servo import ServoToTarget
from behaviours.stop import Stop
from behaviours.target_close import TargetClose
from perception.control import ServoGains
from robot_api.robot import Robot


def approach(robot: Robot, stop_distance_m: Optional[float] = None, gains: Optional[ServoGains] = None,
             watchdog_s: float = 1.0, max_bearing_deg: float = 8.0, min_hits: int = 2,
             check: Optional[py_trees.behaviour.Behaviour] = None, recalled_gains: Optional[ServoGains] = None,
             name: str = "Approach") -> py_trees.behaviour.Behaviour:
    """Servo until the target is close and centred, then stop.

    Returns FAILURE at once when no confirmed target is tracked (so a caller can fall back to
    search), RUNNING while servoing, SUCCESS once stopped at the target.

    Args:
        robot: the robot.
        stop_distance_m: planar distance from the base to the target's surface to stop at
            (default: the setting's, ``trees.patterns.PatternSettings``).
        gains: servo gains and clamps (default: the settings' ``max_speed`` and ``max_yaw_rate``).
        watchdog_s: robot seconds without a detection before the servo commands zero.
        max_bearing_deg: how centred the target must be to count as reached.
        min_hits: detections a track needs to count.
        check: an optional subtree ticked before each servo step (e.g. the VLM's candidate
            check, which stops the robot and verifies once the target is large enough).
        recalled_gains: a memory-first mission's clamps for the candidate at the recalled
            place (``PatternSettings.recalled_gains``): a servo of its own drives that
            candidate (``AtRecalledPlace?``), the usual one every other; None: one servo.
        name: the subtree's name.

    Returns:
        The subtree's root.
    """
    if stop_distance_m is None or gains is None:
        from trees.patterns.settings import PatternSettings

        defaults = PatternSettings()
        stop_distance_m = defaults.stop_distance_m if stop_distance_m is None else stop_distance_m
        gains = defaults.gains() if gains is None else gains
    recalled = []
    if recalled_gains is not None:
        recalled = [py_trees.composites.Sequence(name="CruiseToRecalled", memory=False, children=[
            AtRecalledPlace(),
            ServoToTarget(robot, gains=recalled_gains, stop_distance_m=stop_distance_m, watchdog_s=watchdog_s,
                          name="ServoToRecalled")])]
    reached = py_trees.composites.Selector(name="ServoUntilClose", memory=False, children=[
        TargetClose(robot, stop_distance_m=stop_distance_m, max_bearing_rad=math.radians(max_bearing_deg)),
        *recalled,
        ServoToTarget(robot, gains=gains, stop_distance_m=stop_distance_m, watchdog_s=watchdog_s),
    ])
    children = [HaveTarget(min_hits=min_hits)] + ([check] if check is not None else []) + [reached, Stop(robot)]
    return py_trees.composites.Sequence(name=name, memory=False, children=children)
