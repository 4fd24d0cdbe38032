"""Composition helpers shared by every mission: perception that runs beside the mission body.

Why: perception leaves (the detector, the VLM locate, the tracker) must run every tick for
the whole mission, before the leaves that act on their output. py_trees composites that are
not RUNNING invalidate their children at the start of every tick, which would cancel a VLM
request in flight each tick, so perception is kept RUNNING inside a parallel beside the body.
"""

from __future__ import annotations

from typing import Sequence

import py_trees

from trees.run_state import RunScoped, start_run


def continuous(children: Sequence[py_trees.behaviour.Behaviour], name: str = "Perceive") -> py_trees.behaviour.Behaviour:
    """Leaves that run every tick for the whole mission (perception), in order.

    Why not a plain sequence: a composite that is not RUNNING invalidates its children at the
    start of every tick, which would cancel a VLM request in flight each tick. Here each leaf
    is kept RUNNING, so its ``terminate()`` runs only when the mission ends or halts it.
    A leaf that fails (a broken detector) fails the whole step.
    """
    return py_trees.composites.Parallel(
        name=name, policy=py_trees.common.ParallelPolicy.SuccessOnAll(synchronise=False),
        children=[py_trees.decorators.SuccessIsRunning(name=f"Keep{c.name}", child=c) for c in children])


class PatternRun(py_trees.composites.Parallel):
    """Perception beside the body, every tick; each time it starts, the pattern's run starts afresh.

    Why a node of its own: the parallel is the one place that knows when a run of the pattern
    begins (it is entered while not RUNNING), so it is where the run state of every leaf
    under it and of what they share is reset (``trees.run_state``).

    Args:
        name: the node's name (the pattern's).
        perception: leaves kept running every tick (see :func:`continuous`).
        body: the search / approach / verify logic; its result is the run's.
        shared: run-scoped objects the leaves share (opinion ledger, phase machine).
    """

    def __init__(self, name: str, perception: py_trees.behaviour.Behaviour, body: py_trees.behaviour.Behaviour,
                 shared: Sequence[RunScoped] = ()) -> None:
        policy = py_trees.common.ParallelPolicy.SuccessOnSelected(children=[body], synchronise=False)
        super().__init__(name=name, policy=policy, children=[perception, body])
        self.shared = tuple(shared)

    def initialise(self) -> None:
        start_run(self, self.shared)


def beside_perception(perception: py_trees.behaviour.Behaviour, body: py_trees.behaviour.Behaviour,
                      name: str, shared: Sequence[RunScoped] = ()) -> PatternRun:
    """Ticks ``perception`` then ``body`` every tick; the result is the body's (or a perception failure)."""
    return PatternRun(name, perception, body, shared)
