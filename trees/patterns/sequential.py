"""The ``sequential`` pattern (the default): YOLO candidates, each judged by the VLM.

Why: the detector is fast and the VLM knows words, so the detector finds ``base_class``
candidates and the VLM judges each once its box is large enough; the approach servoes on
the detector's track, and a close-up opinion that agrees with the mid-range one ends the
mission (``trees.verify``: opinions count only from distinct viewpoints). During a
memory-first local search (``/local_search``) only candidates near the place where the query
was verified before are taken up (``SelectTarget``).
"""

from __future__ import annotations

from behaviours.detect import Detect
from behaviours.select_target import SelectTarget
from trees.patterns.common import explore_step, search_approach_verify
from trees.patterns.context import PatternContext, PatternTree
from trees.patterns.registry import PatternSpec, register
from trees.search import search


def build(ctx: PatternContext) -> PatternTree:
    """See the module docstring."""
    s = ctx.settings
    perception = [Detect(ctx.robot, ctx.detector, rate_hz=s.detect_rate_hz),
                  SelectTarget(ctx.base_class, min_score=s.min_score, ledger=ctx.ledger)]
    searching = search(ctx.robot, ctx.vantage_points, scan_yaw_rate=s.scan_yaw_rate,
                       explore=explore_step(ctx, s.scan_yaw_rate))
    return search_approach_verify(ctx, "Sequential", perception, searching)


SPEC = register(PatternSpec("sequential", build))
