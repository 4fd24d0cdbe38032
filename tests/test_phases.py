"""The adaptive mission's phase machine refuses illegal transitions and keeps its history."""

from __future__ import annotations

import py_trees
import pytest

from behaviours.phase import InPhase, MissionPhases, PhaseTransition


def test_legal_path_and_history():
    t = [0.0]
    phases = MissionPhases(lambda: t[0])
    for trigger, stamp in (("found", 1.0), ("lost", 2.0), ("found", 3.0), ("arrived", 4.0), ("verified", 5.0)):
        t[0] = stamp
        assert phases.fire(trigger)
    assert phases.phase == "done"
    assert [(c.trigger, c.stamp) for c in phases.history] == [("found", 1.0), ("lost", 2.0), ("found", 3.0),
                                                                ("arrived", 4.0), ("verified", 5.0)]


@pytest.mark.parametrize("trigger", ["arrived", "verified", "rejected", "lost"])
def test_illegal_transitions_are_refused(trigger):
    phases = MissionPhases(lambda: 0.0)
    assert not phases.fire(trigger)
    assert phases.phase == "search" and phases.history == []
    assert phases.refused == [(0.0, trigger, "search")]


def test_leaves():
    phases = MissionPhases(lambda: 0.0)
    in_search, in_verify = InPhase(phases, "search"), InPhase(phases, "verify")
    transition = PhaseTransition(phases, "arrived")
    transition.setup()
    for leaf in (in_search, in_verify, transition):
        leaf.tick_once()
    assert in_search.status == py_trees.common.Status.SUCCESS
    assert in_verify.status == py_trees.common.Status.FAILURE
    assert transition.status == py_trees.common.Status.FAILURE  # arrived is illegal from search
    with pytest.raises(ValueError):
        InPhase(phases, "dancing")
