"""The ``yolo_only`` pattern (a baseline): no semantics, the first ``base_class`` object is the target.

Why: the figure every hybrid pattern is measured against, and the whole of a find mission
without a query (``trees.missions.find_object`` builds this tree for ``target_class``).
"""

from __future__ import annotations

import py_trees

from behaviours.detect import Detect
from behaviours.phase import Phase
from behaviours.select_target import SelectTarget
from trees.approach import approach
from trees.patterns.context import PatternContext, PatternTree
from trees.patterns.registry import PatternSpec, register
from trees.patterns.common import explore_step
from trees.search import search


def build(ctx: PatternContext) -> PatternTree:
    """See the module docstring (``explore`` does not apply: it never verifies, so memory-first never wraps it)."""
    s = ctx.settings
    perception = [Detect(ctx.robot, ctx.detector, rate_hz=s.detect_rate_hz),
                  SelectTarget(ctx.base_class, min_score=s.min_score)]
    searching = search(ctx.robot, ctx.vantage_points, scan_yaw_rate=s.scan_yaw_rate,
                       explore=explore_step(ctx, s.scan_yaw_rate))
    approaching = approach(ctx.robot, stop_distance_m=s.stop_distance_m, gains=ctx.gains)
    body = py_trees.composites.Sequence(name="SearchThenApproach", memory=False, children=[searching, approaching])
    return PatternTree("YoloOnly", perception, body,
                       stages={Phase.SEARCH: [searching], Phase.APPROACH: [approaching]})


SPEC = register(PatternSpec("yolo_only", build, uses_vlm=False, verifies=False))
