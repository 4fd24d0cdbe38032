"""What a pattern is built from and what it builds.

Why: every pattern module takes the same inputs (the robot's parts, the goal, the settings)
and hands back the same kind of result (perception leaves, a body, the stages a person
reads), so a mission can be composed from any of them without knowing which it is.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import py_trees

from behaviours.phase import MissionPhases, Phase
from perception.control import ServoGains
from perception.detector import Detector
from perception.exploration.explorer import Explorer
from perception.vlm.client import Vlm
from perception.vlm.opinions import OpinionLedger
from robot_api.robot import Robot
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
        ask_on_the_way: the candidate check asks without stopping while a memory-first
            mission searches at the recalled place (``trees.verify.check_candidate``).
        ledger: the opinions the pattern's verify leaves share (one per built pattern).
        explorer: the seen map and views the search's leaves share, with ``search: explore``
            (one per built pattern; None with ``search: vantage``).
    """

    robot: Robot
    detector: Optional[Detector]
    vlm: Optional[Vlm]
    query: Optional[str]
    base_class: Optional[str]
    vantage_points: Sequence[tuple[float, float]]
    settings: PatternSettings
    explore: Optional[ExploreWrapper] = None
    ask_on_the_way: bool = False
    ledger: OpinionLedger = field(default_factory=OpinionLedger)
    explorer: Optional[Explorer] = None

    @property
    def gains(self) -> ServoGains:
        return self.settings.gains()

    @property
    def recalled_gains(self) -> Optional[ServoGains]:
        """The clamps towards the candidate at a recalled place: a memory-first mission's
        (``ask_on_the_way``) only; None otherwise."""
        return self.settings.recalled_gains() if self.ask_on_the_way else None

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
