"""Pieces more than one pattern shares: the explore step, the VLM's scan rate, sighting search.

Why: the patterns differ in who searches (the detector, the VLM, or both by phase), not in
how a robot looks around or drives towards a VLM sighting; those steps are written once here.
"""

from __future__ import annotations

import functools
from typing import Callable, Sequence, Union

import py_trees

from behaviours.approach_sighting import ApproachSighting
from behaviours.have_sighting import HaveSighting
from behaviours.have_target import HaveTarget
from behaviours.phase import Phase
from robot_api.robot import Robot
from trees.approach import approach
from trees.patterns.context import PatternContext, PatternTree
from trees.search import move_to_next_view, move_to_vantage, scan_and_explore, scan_and_move
from trees.verify import check_candidate, verify


def explore_step(ctx: PatternContext, scan_yaw_rate: Union[float, Callable[[], float]]) -> py_trees.behaviour.Behaviour:
    """Scan a full turn and move to the next view (``search: explore``) or the nearest unvisited
    vantage point (``search: vantage``), as the context's ``explore`` wraps it."""
    if ctx.explorer is not None:
        own = scan_and_explore(ctx.robot, ctx.explorer, scan_yaw_rate, ledger=ctx.ledger,
                               budget_s=ctx.settings.budget_s)
    else:
        own = scan_and_move(ctx.robot, ctx.vantage_points, scan_yaw_rate)
    return ctx.exploring(own)


def move_step(ctx: PatternContext) -> py_trees.behaviour.Behaviour:
    """Go to the next place to look from: the next view on the seen map, or the nearest
    unvisited vantage point (FAILURE when there is none left)."""
    if ctx.explorer is not None:
        return move_to_next_view(ctx.robot, ctx.explorer, ledger=ctx.ledger, budget_s=ctx.settings.budget_s)
    return move_to_vantage(ctx.robot, ctx.vantage_points)


def vlm_scan_rate(robot: Robot, scan_yaw_rate: float, vlm_rate_hz: float) -> float:
    """The scan rate when the VLM searches: at most 0.8 of a field of view per VLM period.

    Why: the VLM sees one frame per request; turning faster than a field of view per request
    leaves gaps the VLM never looks at. It reads the camera's intrinsics, so a tree asks for
    it when it is set up (:func:`lazy_vlm_scan_rate`), never while it is being built.
    """
    hfov = robot.observe().intrinsics.horizontal_fov  # lazy: reads intrinsics, renders nothing
    return min(scan_yaw_rate, 0.8 * hfov * vlm_rate_hz)


def lazy_vlm_scan_rate(robot: Robot, scan_yaw_rate: float, vlm_rate_hz: float) -> Callable[[], float]:
    """:func:`vlm_scan_rate` as a function the scan leaf calls in its ``setup()``."""
    return functools.partial(vlm_scan_rate, robot, scan_yaw_rate, vlm_rate_hz)


def search_with_sightings(ctx: PatternContext, scan_yaw_rate: Union[float, Callable[[], float]],
                          name: str = "Search") -> py_trees.behaviour.Behaviour:
    """Search that drives towards a VLM sighting until the detector can judge it."""
    return py_trees.composites.Selector(name=name, memory=False, children=[
        HaveTarget(name="TargetSelected?"),
        py_trees.composites.Sequence(name="TowardsSighting", memory=False, children=[
            HaveSighting(), ApproachSighting(ctx.robot, ledger=ctx.ledger)]),
        explore_step(ctx, scan_yaw_rate),
    ])


def search_approach_verify(ctx: PatternContext, name: str, perception: Sequence[py_trees.behaviour.Behaviour],
                           searching: py_trees.behaviour.Behaviour) -> PatternTree:
    """A pattern whose body is search, then approach with a candidate check, then close-up verify.

    Why: ``sequential`` and ``parallel`` differ in how they perceive and search (the VLM looks
    alongside the detector in ``parallel``), not in how they approach and verify a candidate.

    Args:
        ctx: the pattern's context (its ledger is shared by the check and the verification).
        name: the pattern's node name.
        perception: the leaves kept running beside the body.
        searching: the search subtree.
    """
    s = ctx.settings
    check = check_candidate(ctx.robot, ctx.vlm, ctx.query, ctx.ledger, stop_distance_m=s.stop_distance_m,
                            ask_on_the_way=ctx.ask_on_the_way)
    approaching = approach(ctx.robot, stop_distance_m=s.stop_distance_m, gains=ctx.gains, check=check,
                           recalled_gains=ctx.recalled_gains)
    verifying = verify(ctx.robot, ctx.vlm, ctx.query, ledger=ctx.ledger)
    body = py_trees.composites.Sequence(name="SearchApproachVerify", memory=False,
                                        children=[searching, approaching, verifying])
    return PatternTree(name, perception, body, stages={
        Phase.SEARCH: [searching], Phase.APPROACH: [approaching], Phase.VERIFY: [verifying.decorated]})
