"""Run state: what a pattern remembers for one run of it, and how a new run starts afresh.

Why: a memory-first mission runs its one pattern twice — first at the remembered place,
then, if the object is not there, everywhere — and the second run must start as a pattern
that never ran: no track, no tally of VLM opinions, a detector and a VLM that may fire at
once, the search phase. py_trees' own reset hook, ``initialise()``, cannot carry that: a
perception leaf kept running beside the body returns SUCCESS and is entered again on every
tick, so its ``initialise()`` runs every tick. Anything whose state lasts one run of its
pattern is :class:`RunScoped`; the pattern's root calls :func:`start_run` when it starts.

What lasts the whole mission is not run state and is kept: the blackboard (rejected and
verified points, the latest sighting), counters a summary reads, track ids (so a verdict on
a track of the first run can never be taken for one on a track of the second).
"""

from __future__ import annotations

from typing import Iterable, Protocol, runtime_checkable

import py_trees


@runtime_checkable
class RunScoped(Protocol):
    """Something that holds state for one run of its pattern."""

    def new_run(self) -> None:
        """Forgets what the previous run of the pattern left behind."""


def start_run(root: py_trees.behaviour.Behaviour, shared: Iterable[RunScoped] = ()) -> None:
    """Starts a new run of the pattern under ``root``.

    Args:
        root: the pattern's root; every node under it (itself included) that is
            :class:`RunScoped` starts afresh.
        shared: run-scoped objects the pattern's leaves share (its opinion ledger, its
            phase machine); they start afresh first, so a leaf that publishes their state
            publishes the new one.
    """
    for item in shared:
        item.new_run()
    for node in root.iterate():
        if isinstance(node, RunScoped):
            node.new_run()
