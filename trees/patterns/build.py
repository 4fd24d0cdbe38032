"""The one place a pattern becomes a mission.

Why: every pattern is composed the same way — perception beside the body
(``trees.composition.PatternRun``, which starts each run of the pattern afresh), inside the
mission's robot-clock budget — so that is written once, here, and returns a
:class:`trees.mission.Mission`.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Optional, Sequence

import py_trees

from behaviours.decorators import SimTimeout
from behaviours.map_seen import MapSeen
from perception.detector import Detector
from perception.exploration import ExplorePlan, SeenMap
from perception.exploration.explorer import Explorer
from perception.params import require_query
from perception.vlm.client import Vlm
from perception.vlm.opinions import OpinionLedger
from robot_api.robot import Robot
from trees.composition import PatternRun, beside_perception, continuous
from trees.mission import Mission
from trees.patterns.context import ExploreWrapper, PatternContext, PatternTree
from trees.patterns.registry import PatternSpec, resolve_pattern
from trees.patterns.settings import PatternSettings


def compose(tree: PatternTree, ledger: OpinionLedger, name: Optional[str] = None) -> PatternRun:
    """Perception beside the body (its node named ``name`` or the pattern's), each run afresh."""
    shared = [ledger] + ([tree.phases] if tree.phases is not None else [])
    return beside_perception(continuous(list(tree.perception)), tree.body, name=name or tree.name, shared=shared)


def make_explorer(settings: PatternSettings, spec: PatternSpec) -> Optional[Explorer]:
    """The exploration state of a pattern with ``search: explore`` (None with ``vantage``): a
    seen map at the range of the pattern's ``seen_range_setting`` (``seen_range_m``, or
    ``vlm_seen_range_m`` where the VLM alone searches), views planned with one scan turn's time."""
    if settings.search != "explore":
        return None
    turn_s = 2.0 * math.pi / abs(settings.scan_yaw_rate)
    return Explorer(SeenMap(seen_range_m=getattr(settings, spec.seen_range_setting)), ExplorePlan(turn_s=turn_s))


def build_pattern(pattern: str, robot: Robot, detector: Optional[Detector], vlm: Optional[Vlm], query: Optional[str],
                  base_class: Optional[str], vantage_points: Sequence[tuple[float, float]],
                  settings: Optional[PatternSettings] = None, *, explore: Optional[ExploreWrapper] = None,
                  ask_on_the_way: bool = False,
                  beside: Optional[Callable[[PatternContext], Sequence[py_trees.behaviour.Behaviour]]] = None,
                  name: Optional[str] = None, budget: bool = True, **overrides: Any) -> Mission:
    """Builds a registered pattern, by default inside the mission's robot-clock budget.

    Args:
        pattern: a registered name (:func:`pattern_names`).
        robot, detector, vlm, query, base_class, vantage_points: see :class:`PatternContext`.
        settings: the mission's settings (default: the defaults).
        explore: see :class:`PatternContext` (memory-first missions pass
            ``trees.memory.explore_near_first``).
        ask_on_the_way: see :class:`PatternContext` (memory-first missions pass True).
        beside: more leaves kept running beside the pattern's perception, built from its
            context (its ledger): a memory-first mission's (``trees.memory.memory_perception``).
        name: the name of the pattern's node (default: the pattern's own).
        budget: wrap the pattern in a ``MissionBudget`` of ``settings.budget_s`` (a caller
            that wraps the pattern further adds its own).
        **overrides: settings fields (``budget_s=60.0``) over ``settings``, converted and
            checked by :meth:`PatternSettings.from_mapping`.

    Returns:
        The :class:`Mission` (root: ``MissionBudget``, or the pattern's
        :class:`~trees.composition.PatternRun` without a budget; its ``pattern`` is the one
        that runs, after a fall-back to ``vlm_only``).

    Raises:
        ValueError: bad or unknown settings, unknown pattern, a query that
            ``perception.params.require_query`` refuses, a pattern that needs a VLM without one,
            or ``yolo_only`` without a detector class.
    """
    settings = PatternSettings.from_mapping({"pattern": pattern, **overrides}, base=settings, strict=True)
    if query is not None:
        require_query(query)
    spec = resolve_pattern(settings.pattern, vlm, base_class, query)
    context = PatternContext(robot=robot, detector=detector, vlm=vlm, query=query, base_class=base_class,
                             vantage_points=vantage_points, settings=settings, explore=explore,
                             ask_on_the_way=ask_on_the_way and spec.needs_class,  # detector candidates to ask about
                             explorer=make_explorer(settings, spec))
    tree = spec.build(context)
    if context.explorer is not None:  # the map is kept whatever the body does, beside the other perception
        tree.perception = [*tree.perception, MapSeen(robot, context.explorer)]
    if beside is not None:
        tree.perception = [*tree.perception, *beside(context)]
    root: py_trees.behaviour.Behaviour = compose(tree, context.ledger, name)
    if budget:
        root = SimTimeout(root, robot, settings.budget_s, name="MissionBudget")
    return Mission(root=root, pattern=spec.name, phases=tree.phases, stages=tree.stages, vlm=vlm)
