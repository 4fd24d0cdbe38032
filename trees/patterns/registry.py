"""The pattern registry: patterns by name, and the one place a pattern becomes a mission.

Why: a pattern is a design choice (how the detector and the VLM share the work), and adding
one should mean writing one module and registering it, not editing an if-chain that passes
a dozen positional arguments. Each pattern module gives a :class:`PatternSpec` whose
``build`` turns a :class:`PatternContext` into a :class:`PatternTree`: the perception leaves
it needs and the body that acts on them. :func:`build_pattern` composes every pattern the
same way — perception beside the body (``trees.composition``), inside the mission's
robot-clock budget — and returns a :class:`trees.mission.Mission`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Optional, Sequence

import py_trees

from behaviours.decorators import SimTimeout
from behaviours.phase import MissionPhases, Phase
from behaviours.robot import Robot
from behaviours.opinions import OpinionLedger
from perception.control import ServoGains
from perception.detector import Detector
from perception.vlm import Vlm
from trees.composition import PatternRun, beside_perception, continuous
from trees.mission import Mission
from trees.patterns.settings import PatternSettings


#: Turns a pattern's own explore step into the one the mission uses (see ``PatternContext.explore``).
ExploreWrapper = Callable[[py_trees.behaviour.Behaviour], py_trees.behaviour.Behaviour]


@dataclass
class PatternContext:
    """What a pattern is built from: the robot's parts, the goal, the settings.

    Attributes:
        robot: the robot.
        detector: the detector (None for patterns that use none).
        vlm: the VLM client (None for patterns that use none).
        query: the user's words.
        base_class: the detector class candidates must have.
        vantage_points: where to look from after the first scan.
        settings: the mission's settings.
        explore: given what the pattern does while it has found nothing, returns the step to
            use instead (memory-first missions add "go to the remembered place" before it,
            ``trees.memory.explore_near_first``); None: the pattern's own.
        ledger: the opinions the pattern's verify leaves share (one per built pattern).
    """

    robot: Robot
    detector: Optional[Detector]
    vlm: Optional[Vlm]
    query: Optional[str]
    base_class: Optional[str]
    vantage_points: Sequence[tuple[float, float]]
    settings: PatternSettings
    explore: Optional[ExploreWrapper] = None
    ledger: OpinionLedger = field(default_factory=OpinionLedger)

    @property
    def gains(self) -> ServoGains:
        return self.settings.gains()

    def exploring(self, own: py_trees.behaviour.Behaviour) -> py_trees.behaviour.Behaviour:
        """The explore step to use, given the pattern's ``own``."""
        return own if self.explore is None else self.explore(own)


@dataclass
class PatternTree:
    """What a pattern builds.

    Attributes:
        name: the name of the node that holds perception and body.
        perception: leaves kept running every tick, in order, before the body.
        body: the search / approach / verify logic.
        stages: the subtrees that carry out each phase, for the renderer.
        phases: the phase state machine, for patterns that keep one.
    """

    name: str
    perception: Sequence[py_trees.behaviour.Behaviour]
    body: py_trees.behaviour.Behaviour
    stages: dict[Phase, list[py_trees.behaviour.Behaviour]] = field(default_factory=dict)
    phases: Optional[MissionPhases] = None


@dataclass(frozen=True)
class PatternSpec:
    """A registered pattern.

    Attributes:
        name: its name (``--pattern``, a suite's ``patterns:``).
        build: the factory.
        uses_vlm: it cannot run without a VLM.
        needs_class: it needs a detector class (``base_class``); a pattern that uses the VLM
            falls back to ``vlm_only`` when the query names none.
        verifies: its success is a VLM verification (memory-first needs that to remember).
    """

    name: str
    build: Callable[[PatternContext], PatternTree]
    uses_vlm: bool = True
    needs_class: bool = True
    verifies: bool = True


_REGISTRY: dict[str, PatternSpec] = {}

#: Where a VLM pattern goes when the query names no detector class.
FALLBACK = "vlm_only"


def register(spec: PatternSpec) -> PatternSpec:
    """Adds ``spec`` to the registry (a later registration under the same name replaces it)."""
    _REGISTRY[spec.name] = spec
    return spec


def pattern_names() -> tuple[str, ...]:
    """The registered patterns, in registration order."""
    import trees.patterns  # noqa: F401  (the built-in patterns register on import)

    return tuple(_REGISTRY)


def check_pattern_name(name: Any) -> str:
    """Returns ``name`` if it is a registered pattern.

    Raises:
        ValueError: ``"unknown pattern 'x' (known: sequential, ...)"``.
    """
    known = pattern_names()
    if not isinstance(name, str) or name not in known:
        raise ValueError(f"unknown pattern {name!r} (known: {', '.join(known)})")
    return name


def get_pattern(name: str) -> PatternSpec:
    """The registered pattern ``name``.

    Raises:
        ValueError: unknown name (see :func:`check_pattern_name`).
    """
    return _REGISTRY[check_pattern_name(name)]


def resolve_pattern(name: str, vlm: Optional[Vlm], base_class: Optional[str], query: Optional[str]) -> PatternSpec:
    """The pattern that will run: ``name``, or :data:`FALLBACK` when the query names no class.

    Raises:
        ValueError: unknown pattern, a pattern that needs a VLM without one, or one that
            needs a detector class and cannot fall back.
    """
    spec = get_pattern(name)
    if spec.uses_vlm and vlm is None:
        raise ValueError(f"the {spec.name} pattern needs a VLM (run with --vlm sim or --vlm openai)")
    if base_class is None and spec.needs_class:
        if not spec.uses_vlm:
            raise ValueError(f"{spec.name} needs a detector class; {query!r} names none")
        spec = get_pattern(FALLBACK)
    return spec


def compose(tree: PatternTree, ledger: OpinionLedger, name: Optional[str] = None) -> PatternRun:
    """Perception beside the body (its node named ``name`` or the pattern's), each run afresh."""
    shared = [ledger] + ([tree.phases] if tree.phases is not None else [])
    return beside_perception(continuous(list(tree.perception)), tree.body, name=name or tree.name, shared=shared)


def build_pattern(pattern: str, robot: Robot, detector: Optional[Detector], vlm: Optional[Vlm], query: Optional[str],
                  base_class: Optional[str], vantage_points: Sequence[tuple[float, float]],
                  settings: Optional[PatternSettings] = None, *, explore: Optional[ExploreWrapper] = None,
                  name: Optional[str] = None, budget: bool = True, **overrides: Any) -> Mission:
    """Builds a registered pattern, by default inside the mission's robot-clock budget.

    Args:
        pattern: a registered name (:func:`pattern_names`).
        robot, detector, vlm, query, base_class, vantage_points: see :class:`PatternContext`.
        settings: the mission's settings (default: the defaults).
        explore: see :class:`PatternContext` (memory-first missions pass
            ``trees.memory.explore_near_first``).
        name: the name of the pattern's node (default: the pattern's own).
        budget: wrap the pattern in a ``MissionBudget`` of ``settings.budget_s`` (a caller
            that wraps the pattern further adds its own).
        **overrides: settings fields (``budget_s=60.0``) over ``settings``.

    Returns:
        The :class:`Mission` (root: ``MissionBudget``, or the pattern's
        :class:`~trees.composition.PatternRun` without a budget; its ``pattern`` is the one
        that runs, after a fall-back to ``vlm_only``).

    Raises:
        ValueError: bad settings, unknown pattern, a pattern that needs a VLM without one,
            or ``yolo_only`` without a detector class.
    """
    unknown = sorted(set(overrides) - set(PatternSettings.names()))
    if unknown:
        raise TypeError(f"build_pattern got unknown settings {', '.join(unknown)} "
                        f"(known: {', '.join(PatternSettings.names())})")
    settings = PatternSettings.from_mapping({"pattern": pattern, **overrides}, base=settings)
    spec = resolve_pattern(settings.pattern, vlm, base_class, query)
    context = PatternContext(robot=robot, detector=detector, vlm=vlm, query=query, base_class=base_class,
                             vantage_points=vantage_points, settings=settings, explore=explore)
    tree = spec.build(context)
    root: py_trees.behaviour.Behaviour = compose(tree, context.ledger, name)
    if budget:
        root = SimTimeout(root, robot, settings.budget_s, name="MissionBudget")
    return Mission(root=root, pattern=spec.name, phases=tree.phases, stages=tree.stages)
