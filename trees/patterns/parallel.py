"""The ``parallel`` pattern: YOLO at 10 Hz and VLM locate at ~0.3 Hz side by side.

Why: a VLM that looks while the robot searches finds the object before the detector can
say which candidate is meant. A track starts on the YOLO candidate near the VLM's latest
(grounded) sighting when there is one, merged on the blackboard by world position, and
otherwise on the best candidate, as ``sequential`` takes it (the VLM looks at one frame every
few seconds and may miss the ball in it; the detector sees it in every frame); where the VLM
sights the object and the detector sees nothing there, the search drives towards the sighting
until the detector can judge it. The same candidate check and close-up verification as
``sequential``. During a memory-first local search (``/local_search``) the remembered,
verified place stands in for the VLM's sighting: a track may start near it without one.
"""

from __future__ import annotations

from behaviours.detect import Detect
from behaviours.locate import LocateWithVlm
from behaviours.select_target import SelectTarget
from trees.patterns.common import lazy_vlm_scan_rate, search_approach_verify, search_with_sightings
from trees.patterns.context import PatternContext, PatternTree
from trees.patterns.registry import PatternSpec, register


def build(ctx: PatternContext) -> PatternTree:
    """See the module docstring."""
    s = ctx.settings
    perception = [Detect(ctx.robot, ctx.detector, rate_hz=s.detect_rate_hz),
                  LocateWithVlm(ctx.robot, ctx.vlm, ctx.query, rate_hz=s.vlm_rate_hz, ledger=ctx.ledger),
                  SelectTarget(ctx.base_class, min_score=s.min_score, prefer_sighting=True, ledger=ctx.ledger)]
    searching = search_with_sightings(ctx, lazy_vlm_scan_rate(ctx.robot, s.scan_yaw_rate, s.vlm_rate_hz))
    return search_approach_verify(ctx, "Parallel", perception, searching)


SPEC = register(PatternSpec("parallel", build))
