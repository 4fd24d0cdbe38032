"""The ``sequential`` pattern (the default): YOLO candidates, each judged by the VLM.

Why: the detector is fast and the VLM knows words, so the detector finds ``base_class``
candidates and the VLM judges each once its box is large enough; the approach servoes on
the detector's track, and a close-up opinion that agrees with the mid-range one ends the
mission (``trees.verify``: opinions count only from distinct viewpoints). With
``goal_radius_m`` (a memory-first local search) only candidates near ``/goal_point``, where
the query was verified before, are taken up.
"""

from __future__ import annotations

import py_trees

from behaviours.detect import Detect
from behaviours.phase import Phase
from behaviours.select_target import SelectTarget
from trees.approach import approach
from trees.patterns.registry import PatternContext, PatternSpec, PatternTree, register
from trees.search import search
from trees.verify import check_candidate, verify


def build(ctx: PatternContext) -> PatternTree:
    """See the module docstring."""
    s = ctx.settings
    check = check_candidate(ctx.robot, ctx.vlm, ctx.query, ctx.ledger, stop_distance_m=s.stop_distance_m)
    perception = [Detect(ctx.robot, ctx.detector, rate_hz=s.detect_rate_hz),
                  SelectTarget(ctx.base_class, min_score=s.min_score, near_goal_m=ctx.goal_radius_m)]
    searching = search(ctx.robot, ctx.vantage_points, scan_yaw_rate=s.scan_yaw_rate, explore=ctx.explore)
    approaching = approach(ctx.robot, stop_distance_m=s.stop_distance_m, gains=ctx.gains, check=check)
    verifying = verify(ctx.robot, ctx.vlm, ctx.query, ledger=ctx.ledger)
    body = py_trees.composites.Sequence(name="SearchApproachVerify", memory=False,
                                        children=[searching, approaching, verifying])
    return PatternTree("Sequential", perception, body, stages={
        Phase.SEARCH: [searching], Phase.APPROACH: [approaching], Phase.VERIFY: [verifying.decorated]})


SPEC = register(PatternSpec("sequential", build))
