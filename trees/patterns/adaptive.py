"""The ``adaptive`` pattern: the strategy follows the mission phase.

Why: each sensor is best at one phase — the VLM at finding what the words mean from afar,
the detector at a fast, steady track to servo on, the VLM again at judging a close view. The
phase is kept by a ``transitions`` state machine (``behaviours.phase``), so an illegal jump
is refused and the history says how the mission went: VLM locate searches, YOLO approaches,
VLM verifies. Where the VLM sights the object and the detector sees nothing there, the
search drives towards the sighting until the detector can judge it; a detector candidate near
the sighting is taken first, and one the VLM has not sighted is taken too, to be judged on the
way in (``SelectTarget``'s ``prefer_sighting``).
"""

from __future__ import annotations

import py_trees

from behaviours.approach_sighting import ApproachSighting
from behaviours.detect import Detect
from behaviours.have_sighting import HaveSighting
from behaviours.have_target import HaveTarget
from behaviours.locate import LocateWithVlm
from behaviours.phase import InPhase, MissionPhases, Phase, PhaseTransition, Trigger
from behaviours.select_target import SelectTarget
from trees.approach import approach
from trees.patterns.common import explore_step, lazy_vlm_scan_rate
from trees.patterns.context import PatternContext, PatternTree
from trees.patterns.registry import PatternSpec, register
from trees.verify import check_candidate, verify_steps


def build(ctx: PatternContext) -> PatternTree:
    """See the module docstring."""
    s, robot = ctx.settings, ctx.robot
    phases = MissionPhases(robot.now)

    def then(trigger: Trigger) -> py_trees.behaviour.Behaviour:
        # A transition changes the phase; the branch reports RUNNING so the tree re-plans next tick.
        return py_trees.decorators.SuccessIsRunning(name=f"Then:{trigger}", child=PhaseTransition(phases, trigger))

    vlm_in_search = py_trees.composites.Selector(name="VlmWhileSearching", memory=False, children=[
        py_trees.decorators.Inverter(name="NotSearching", child=InPhase(phases, Phase.SEARCH)),
        LocateWithVlm(robot, ctx.vlm, ctx.query, rate_hz=s.vlm_rate_hz, ledger=ctx.ledger),
    ])
    searching = py_trees.composites.Selector(name="Search", memory=False, children=[
        py_trees.composites.Sequence(name="Found", memory=False, children=[HaveTarget(), then(Trigger.FOUND)]),
        py_trees.composites.Sequence(name="TowardsSighting", memory=False, children=[
            HaveSighting(), ApproachSighting(robot, ledger=ctx.ledger)]),
        explore_step(ctx, lazy_vlm_scan_rate(robot, s.scan_yaw_rate, s.vlm_rate_hz)),
    ])
    search_phase = py_trees.composites.Sequence(name="SearchPhase", memory=False, children=[
        InPhase(phases, Phase.SEARCH), searching])
    approaching = approach(robot, stop_distance_m=s.stop_distance_m, gains=ctx.gains,
                           check=check_candidate(robot, ctx.vlm, ctx.query, ctx.ledger,
                                                 stop_distance_m=s.stop_distance_m,
                                                 ask_on_the_way=ctx.ask_on_the_way),
                           recalled_gains=ctx.recalled_gains)
    approach_phase = py_trees.composites.Sequence(name="ApproachPhase", memory=False, children=[
        InPhase(phases, Phase.APPROACH),
        py_trees.composites.Selector(name="ApproachOrLost", memory=False, children=[
            py_trees.composites.Sequence(name="Lost", memory=False, children=[
                py_trees.decorators.Inverter(name="NoTarget", child=HaveTarget()), then(Trigger.LOST)]),
            py_trees.composites.Sequence(name="Arrive", memory=False, children=[
                approaching, then(Trigger.ARRIVED)]),
        ]),
    ])
    # The same close-up steps as every pattern's; here a failure is a phase change, not a re-plan.
    verifying = verify_steps(robot, ctx.vlm, ctx.query, ledger=ctx.ledger)
    verify_phase = py_trees.composites.Sequence(name="VerifyPhase", memory=False, children=[
        InPhase(phases, Phase.VERIFY),
        py_trees.composites.Selector(name="VerifiedOrRejected", memory=False, children=[
            py_trees.composites.Sequence(name="Confirm", memory=False, children=[
                verifying, then(Trigger.VERIFIED)]),
            then(Trigger.REJECTED),
        ]),
    ])
    perception = [Detect(robot, ctx.detector, rate_hz=s.detect_rate_hz), vlm_in_search,
                  SelectTarget(ctx.base_class, min_score=s.min_score, prefer_sighting=True, ledger=ctx.ledger)]
    body = py_trees.composites.Selector(name="ByPhase", memory=False, children=[
        search_phase, approach_phase, verify_phase, InPhase(phases, Phase.DONE, name="Done?")])
    return PatternTree("Adaptive", perception, body, phases=phases, stages={
        Phase.SEARCH: [searching], Phase.APPROACH: [approaching], Phase.VERIFY: [verifying]})


SPEC = register(PatternSpec("adaptive", build))
