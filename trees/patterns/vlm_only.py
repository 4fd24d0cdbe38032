"""The ``vlm_only`` pattern (a baseline): no detector; turn, stand and ask, go to the sighting.

Why: the VLM alone can find what no detector class names, so this is also where every VLM
pattern goes when the query names none of the detector's classes. It turns a field of view,
stands still while the VLM looks, drives to a sighting, and verifies close up. Its close-up
verification decides alone: the locate sighting that brought it there was the VLM's opinion
from another viewpoint.
"""

from __future__ import annotations

import math

import py_trees

from behaviours import keys
from behaviours.drive_to import DriveTo
from behaviours.have_sighting import HaveSighting
from behaviours.locate import LocateWithVlm
from behaviours.phase import Phase
from behaviours.scan import Scan
from behaviours.stop import Stop
from behaviours.wait import SimWait
from trees.patterns.common import move_step
from trees.patterns.context import PatternContext, PatternTree
from trees.patterns.registry import PatternSpec, register
from trees.verify import verify

#: Its own VLM rate: it stands still while asking, so it can ask more often than a moving search.
VLM_RATE_HZ = 0.5
#: Robot seconds it stands still at each sixth of a turn.
LOOK_WAIT_S = 4.0


def build(ctx: PatternContext) -> PatternTree:
    """See the module docstring."""
    s = ctx.settings
    look_step = py_trees.composites.Sequence(name="TurnAndLook", memory=True, children=[
        Scan(ctx.robot, yaw_rate=s.scan_yaw_rate, sweep_rad=math.radians(60.0)),
        SimWait(ctx.robot, LOOK_WAIT_S, name="LookWait")])
    look_then_move = py_trees.composites.Sequence(name="LookAroundThenMove", memory=True, children=[
        py_trees.decorators.Repeat(name="LookAround", num_success=6, child=look_step),
        move_step(ctx)])
    explore = ctx.exploring(py_trees.decorators.Repeat(name="Explore", num_success=-1, child=look_then_move))
    searching = py_trees.composites.Selector(name="Search", memory=False, children=[HaveSighting(), explore])
    going = py_trees.composites.Sequence(name="Approach", memory=False, children=[
        HaveSighting(),
        DriveTo(ctx.robot, keys.VLM_SIGHTING, stop_distance_m=s.stop_distance_m, facing_rad=math.radians(8),
                max_speed=s.max_speed, clearance_m=0.45, goal_clear_radius_m=0.5, turn_in_place_when_close=False,
                name="GoToSighting"),
        Stop(ctx.robot)])
    verifying = verify(ctx.robot, ctx.vlm, ctx.query, source="sighting", votes=1, votes_to_reject=1)
    perception = [LocateWithVlm(ctx.robot, ctx.vlm, ctx.query, rate_hz=VLM_RATE_HZ, pause_while_tracking=False)]
    body = py_trees.composites.Sequence(name="SearchApproachVerify", memory=False,
                                        children=[searching, going, verifying])
    return PatternTree("VlmOnly", perception, body, stages={
        Phase.SEARCH: [searching], Phase.APPROACH: [going], Phase.VERIFY: [verifying.decorated]})


SPEC = register(PatternSpec("vlm_only", build, needs_class=False))
