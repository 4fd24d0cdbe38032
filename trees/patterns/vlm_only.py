"""The ``vlm_only`` pattern (a baseline): no detector; the VLM looks while the robot turns and explores.

Why: the VLM alone can find what no detector class names, so this is also where every VLM
pattern goes when the query names none of the detector's classes. It searches as the others do
(``trees.patterns.common.explore_step``: scan, then the next view on the seen map), turning no
faster than the VLM can look (a field of view per request), so it asks while it turns rather
than stopping to ask; its seen map counts floor as seen within ``vlm_seen_range_m``, nearer
than the detector patterns' range (the VLM looks at one frame in several, and misses small,
far objects more often than a detector that sees every frame). It drives to a sighting and
verifies close up; a decision needs agreeing
opinions from distinct viewpoints, as in the other patterns, except that the locate sighting
that brought it there was already the VLM's "yes" from another viewpoint, so one close-up "yes"
decides, while a rejection takes two "no"s. When the close-up look leaves it undecided (one
"no", or no view of the sighting from where it stands within :data:`LOOK_LIMIT_S`), it backs
off and asks from there (a little farther each round, never twice from one place: the same
view gives the same answer), so it never waits where it stands; after :data:`FARTHER_LOOKS`
rounds still undecided it sets the candidate aside and searches on. Each look asks about the
sighting's box carried into the current frame (``perception.vlm.subject.carried_box``), so it
need not wait for a fresh locate from every pose; and a "yes" drives it back in front of the
object it was about (its place on ``/verified_points``: the VLM's latest sighting may since have boxed
something else, a look-alike beside it).
"""

from __future__ import annotations

import math

import py_trees

from behaviours import keys
from behaviours.back_off import BackOff
from behaviours.decorators import SimTimeout
from behaviours.drive_to import DriveTo
from behaviours.have_sighting import HaveSighting
from behaviours.locate import LocateWithVlm
from behaviours.phase import Phase
from behaviours.set_aside import SetAsideSighting
from behaviours.stop import Stop
from behaviours.verify import VerifyTarget
from trees.patterns.common import explore_step, lazy_vlm_scan_rate
from trees.patterns.context import PatternContext, PatternTree
from trees.patterns.registry import PatternSpec, register
from trees.verify import REJECT_VOTES

#: Its own VLM rate: it asks while it turns, as often as the latency allows.
VLM_RATE_HZ = 0.5
#: Robot seconds a look from one place may take: two locate periods and the slowest answer of
#: the realistic latency model (``../shared/VLM_FIGURES.md``), before the robot looks from elsewhere.
LOOK_LIMIT_S = 12.0
#: Rounds of backing off and looking again before a candidate still undecided is set aside:
#: with the close-up look and the locate sighting, up to five views of it, near the ledger's
#: six opinions that set a candidate aside anyway (``perception.vlm.opinions.MAX_OPINIONS``).
FARTHER_LOOKS = 3


def _verify_here(ctx: PatternContext, name: str) -> py_trees.behaviour.Behaviour:
    """Stop and judge the sighting from where the robot stands, within :data:`LOOK_LIMIT_S`."""
    return SimTimeout(py_trees.composites.Sequence(name=name, memory=True, children=[
        Stop(ctx.robot),
        VerifyTarget(ctx.robot, ctx.vlm, ctx.query, min_confidence=0.7, votes=1, source="sighting",
                     votes_to_reject=REJECT_VOTES, ledger=ctx.ledger, confirms=True, name=f"{name}Target")]),
        ctx.robot, LOOK_LIMIT_S, name=f"{name}Limit")


def build(ctx: PatternContext) -> PatternTree:
    """See the module docstring."""
    s = ctx.settings
    explore = explore_step(ctx, lazy_vlm_scan_rate(ctx.robot, s.scan_yaw_rate, VLM_RATE_HZ))
    searching = py_trees.composites.Selector(name="Search", memory=False, children=[HaveSighting(), explore])
    going = py_trees.composites.Sequence(name="Approach", memory=True, children=[
        DriveTo(ctx.robot, keys.VLM_SIGHTING, stop_distance_m=s.stop_distance_m, facing_rad=math.radians(8),
                max_speed=s.max_speed, clearance_m=0.45, goal_clear_radius_m=0.5, turn_in_place_when_close=False,
                name="GoToSighting"),
        Stop(ctx.robot)])
    from_farther = py_trees.composites.Sequence(name="StepBackForAnotherView", memory=True, children=[
        BackOff(ctx.robot), _verify_here(ctx, "VerifyFromFarther")])
    # The close-up look once, then each round from a little farther back, never from where the
    # last look was (the same view gives the same answer) and never driving back in (the
    # approach is done once per engagement); SUCCESS only when confirmed.
    # After :data:`FARTHER_LOOKS` rounds still undecided, the candidate is set aside and the
    # search goes on: a reached candidate is judged within a bounded number of views.
    verifying = py_trees.composites.Selector(name="Verify", memory=True, children=[
        _verify_here(ctx, "VerifyCloseUp"),
        py_trees.decorators.Retry(name="FartherUntilDecided", child=from_farther, num_failures=FARTHER_LOOKS),
        SetAsideSighting(ctx.ledger)])
    # One engagement per sighting: drive there once, then verify; losing the sighting (rejected,
    # expired) pre-empts it from the search above.
    # A "yes" from farther ends back in front of the object, where a mission ends: the object
    # verified (/verified_points), not the latest sighting, which may since have boxed another.
    back_in = DriveTo(ctx.robot, keys.VERIFIED_POINTS, stop_distance_m=s.stop_distance_m, facing_rad=math.radians(8),
                      max_speed=s.max_speed, clearance_m=0.45, goal_clear_radius_m=0.5,
                      turn_in_place_when_close=False, name="BackToTheObject")
    engage = py_trees.composites.Sequence(name="ApproachThenVerify", memory=True, children=[
        going, verifying, back_in, Stop(ctx.robot)])
    perception = [LocateWithVlm(ctx.robot, ctx.vlm, ctx.query, rate_hz=VLM_RATE_HZ, pause_while_tracking=False,
                                ledger=ctx.ledger)]
    body = py_trees.composites.Sequence(name="SearchApproachVerify", memory=False,
                                        children=[searching, HaveSighting(name="StillASighting?"), engage])
    return PatternTree("VlmOnly", perception, body, stages={
        Phase.SEARCH: [searching], Phase.APPROACH: [going], Phase.VERIFY: [verifying]})


SPEC = register(PatternSpec("vlm_only", build, needs_class=False, seen_range_setting="vlm_seen_range_m"))
