"""The Search subtree: look around, then look from elsewhere, until a target is selected.

Why a subtree factory: every mission pattern (ground truth, YOLO, YOLO+VLM) searches the same
way; only what "a target is selected" means differs, and that lives in the perception
leaves that run before the subtree.
"""

from __future__ import annotations

import math
from typing import Callable, Optional, Sequence, Union

import py_trees

from behaviours import keys
from behaviours.drive_to import DriveTo
from behaviours.follow_path import FollowPath
from behaviours.have_target import HaveTarget
from behaviours.next_view import ChooseNextView
from behaviours.scan import Scan, ScanUnseen
from behaviours.vantage import NextVantage, VantageBook, VantageVisited
from perception.exploration.explorer import Explorer
from perception.vlm.opinions import OpinionLedger
from robot_api.robot import Robot
from trees.verify import CONFIRM_VOTES, REJECT_VOTES


def vantage_ring(center: tuple[float, float], radius: float, count: int = 6,
                 phase_rad: float = 0.0) -> list[tuple[float, float]]:
    """``count`` points evenly spaced on a circle: the default set of places to look from.

    Args:
        center: the circle's centre (e.g. the arena's centre), world frame.
        radius: metres.
        count: how many points.
        phase_rad: angle of the first point.

    Returns:
        The ``(x, y)`` points, counter-clockwise from ``phase_rad``.
    """
    if count < 1 or not (math.isfinite(radius) and radius >= 0.0):
        raise ValueError(f"vantage_ring needs count >= 1 and radius >= 0, got {count!r}, {radius!r}")
    return [(center[0] + radius * math.cos(phase_rad + 2.0 * math.pi * i / count),
             center[1] + radius * math.sin(phase_rad + 2.0 * math.pi * i / count)) for i in range(count)]


def move_to_vantage(robot: Robot, vantage_points: Sequence[tuple[float, float]], arrive_radius_m: float = 0.35,
                    max_speed: float = 0.5, max_yaw_rate: float = 1.0, clearance_m: float = 0.55,
                    robot_half_width_m: float = 0.3, leg_timeout_s: float = 25.0,
                    name: str = "MoveToVantage") -> py_trees.behaviour.Behaviour:
    """Drive to the nearest unvisited vantage point: pick it, drive there, tick it off.

    A leg that runs out of time counts as arrived (look from here). FAILURE once every
    vantage point has been visited.
    """
    book = VantageBook(vantage_points)
    return py_trees.composites.Sequence(name=name, memory=True, children=[
        NextVantage(robot, book),
        DriveTo(robot, keys.VANTAGE, stop_distance_m=0.0, arrive_tolerance_m=arrive_radius_m, max_speed=max_speed,
                max_yaw_rate=max_yaw_rate, clearance_m=clearance_m, half_width_m=robot_half_width_m,
                timeout_s=leg_timeout_s, on_timeout=py_trees.common.Status.SUCCESS, name="DriveToVantage"),
        VantageVisited(book),
    ])


def scan_and_move(robot: Robot, vantage_points: Sequence[tuple[float, float]],
                  scan_yaw_rate: Union[float, Callable[[], float], None] = None) -> py_trees.behaviour.Behaviour:
    """The default explore step: scan a full turn, then go to the nearest unvisited vantage
    point, and again; FAILURE once every vantage point has been scanned from.

    ``scan_yaw_rate`` may be a function the scan asks at setup (see ``behaviours.scan``);
    default the setting's (``trees.patterns.PatternSettings``)."""
    if scan_yaw_rate is None:
        from trees.patterns.settings import setting_default

        scan_yaw_rate = setting_default("scan_yaw_rate")
    return py_trees.decorators.Repeat(name="Explore", num_success=-1, child=py_trees.composites.Sequence(
        name="ScanThenMove", memory=True, children=[Scan(robot, yaw_rate=scan_yaw_rate),
                                                    move_to_vantage(robot, vantage_points)]))


def move_to_next_view(robot: Robot, explorer: Explorer, max_speed: float = 0.5, max_yaw_rate: float = 1.0,
                      clearance_m: float = 0.55, robot_half_width_m: float = 0.3,
                      ledger: Optional[OpinionLedger] = None, budget_s: Optional[float] = None,
                      name: str = "MoveToNextView") -> py_trees.behaviour.Behaviour:
    """Choose the next view on the seen map and drive there round what is in the way.

    With ``ledger``, a candidate lost from sight before its verdict is gone back to first
    (``ChooseNextView``). FAILURE ("searched everything") once no reachable pose would show
    anything unseen. With ``budget_s`` (a run's), the candidates the VLM rejected get their
    second look halfway through it at the latest.
    """
    return py_trees.composites.Sequence(name=name, memory=True, children=[
        ChooseNextView(robot, explorer, ledger=ledger, votes=CONFIRM_VOTES, votes_to_reject=REJECT_VOTES,
                       budget_s=budget_s),
        FollowPath(robot, explorer, max_speed=max_speed, max_yaw_rate=max_yaw_rate, clearance_m=clearance_m,
                   half_width_m=robot_half_width_m)])


def scan_and_explore(robot: Robot, explorer: Explorer,
                     scan_yaw_rate: Union[float, Callable[[], float], None] = None,
                     ledger: Optional[OpinionLedger] = None,
                     budget_s: Optional[float] = None) -> py_trees.behaviour.Behaviour:
    """The exploring search step: turn until every bearing with unseen floor has been in view,
    then go to the view that shows the most unseen floor, and again; FAILURE once everything
    reachable has been seen.

    Needs the explorer's map kept by a ``MapSeen`` leaf beside the body (``trees.patterns``
    adds one with ``search: explore``). ``ledger``, ``budget_s``: see :func:`move_to_next_view`."""
    if scan_yaw_rate is None:
        from trees.patterns.settings import setting_default

        scan_yaw_rate = setting_default("scan_yaw_rate")
    return py_trees.decorators.Repeat(name="Explore", num_success=-1, child=py_trees.composites.Sequence(
        name="ScanThenMove", memory=True, children=[ScanUnseen(robot, explorer, yaw_rate=scan_yaw_rate),
                                                    move_to_next_view(robot, explorer, ledger=ledger,
                                                                      budget_s=budget_s)]))


def search(robot: Robot, vantage_points: Sequence[tuple[float, float]], scan_yaw_rate: Optional[float] = None,
           min_hits: int = 2, name: str = "Search",
           explore: Optional[py_trees.behaviour.Behaviour] = None) -> py_trees.behaviour.Behaviour:
    """Scan in place, then move to the nearest unvisited vantage point and scan again.

    Returns SUCCESS as soon as (and for as long as) a confirmed target is tracked, RUNNING
    while exploring, FAILURE when every vantage point has been scanned from.

    Args:
        robot: the robot.
        vantage_points: where to look from after the first scan.
        scan_yaw_rate: rad/s of the in-place scan (default: the setting's).
        min_hits: detections a track needs to count as a selected target.
        name: the subtree's name.
        explore: what to do while no target is selected, instead of scanning and moving
            between vantage points (memory-first missions go to a remembered place).

    Returns:
        The subtree's root.
    """
    if explore is None:
        explore = scan_and_move(robot, vantage_points, scan_yaw_rate)
    return py_trees.composites.Selector(name=name, memory=False, children=[
        HaveTarget(min_hits=min_hits, name="TargetSelected?"), explore])
