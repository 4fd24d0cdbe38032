"""The mission object: a tree's root together with what a person or a report asks about it.

Why: the runner ticks a root, but the summary wants the pattern's name, the renderer wants
to know which subtree is the search, the approach or the verification, and a memory-first
mission owns a spatial memory. Patching those onto a py_trees node (``root.pattern = ...``)
hides them from type checkers and from readers, and silently loses them when a decorator is
added on top. A :class:`Mission` carries them beside the root instead; factories return one,
and the runner, the episode and the renderer accept a Mission or a bare root (a user's
mission function may return either).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from typing import Any, Mapping, Optional, Sequence, Union

import py_trees

from behaviours import keys
from behaviours.phase import MissionPhases, Phase
from perception.exploration.explorer import SEARCHED_EVERYTHING

#: The pattern name of a tree that did not say what it is (a user's function returning a root).
CUSTOM = "custom"

# Which Mission a root belongs to, so that code handed only the root (a per-tick callback)
# can still find it. Weak both ways: a Mission holds its root, so a Mission stored here as a
# value would keep its own key alive and no mission (world, GL context, detector threads)
# would ever be freed; a mission dropped by its caller is not kept alive here.
_BY_ROOT: "weakref.WeakKeyDictionary[py_trees.behaviour.Behaviour, weakref.ref[Mission]]" = \
    weakref.WeakKeyDictionary()


@dataclass(eq=False)
class Mission:
    """A mission tree and what it is.

    Attributes:
        root: the root behaviour the runner ticks.
        pattern: the pattern's name (``"sequential"``, ``"vlm_only+memory"``, ``"stop"``,
            ``"detector_only"``, or :data:`CUSTOM`).
        phases: the phase state machine, for patterns that keep one (``adaptive``).
        stages: the subtrees that carry out each phase (search, approach, verify), in tree
            order; the renderer reports the last one RUNNING as the active phase.
        memory: the spatial memory a memory-first mission reads and writes (opened at setup).
        command: the commander's tool that built this mission (``"find_object"``, ``"stop"``).
        command_verdict: the commander's validated verdict, when a sentence built it.
        mux: the velocity mux the mission drives through, set by whoever runs it (the text
            view shows who drives); None when not known.
        vlm: the VLM client the mission's leaves ask (``perception.vlm.client.Vlm``), or None;
            the driver reads its ``health`` and ends the run when the VLM is down.
        grace_s: robot seconds the mission may run beyond its ``budget_s`` setting: a memory-first
            mission's local search, whose time is not counted against the budget. A runner's
            time limit sized for the budget adds it.
    """

    root: py_trees.behaviour.Behaviour
    pattern: str = CUSTOM
    phases: Optional[MissionPhases] = None
    stages: Mapping[Phase, Sequence[py_trees.behaviour.Behaviour]] = field(default_factory=dict)
    memory: Any = None
    command: Optional[str] = None
    command_verdict: Any = None
    mux: Any = None
    vlm: Any = None
    grace_s: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.root, py_trees.behaviour.Behaviour):
            raise TypeError(f"a Mission's root must be a py_trees behaviour, got {type(self.root).__name__}")
        _BY_ROOT[self.root] = weakref.ref(self)

    def report(self) -> dict:
        """What the tree did, read from the blackboard's declared keys (see :func:`tree_report`);
        with memory, what it recalled, marked stale and remembered."""
        return tree_report(with_memory=self.memory is not None)

    def with_root(self, root: py_trees.behaviour.Behaviour, pattern: Optional[str] = None) -> "Mission":
        """The same mission under a new root (e.g. wrapped in a budget), optionally renamed."""
        return Mission(root=root, pattern=self.pattern if pattern is None else pattern, phases=self.phases,
                       stages=self.stages, memory=self.memory, command=self.command,
                       command_verdict=self.command_verdict, mux=self.mux, vlm=self.vlm, grace_s=self.grace_s)


def as_mission(tree: Union[Mission, py_trees.behaviour.Behaviour]) -> Mission:
    """``tree`` as a Mission: itself, the Mission its root was built into, or a custom one.

    Raises:
        TypeError: neither a Mission nor a py_trees behaviour.
    """
    if isinstance(tree, Mission):
        return tree
    if isinstance(tree, py_trees.behaviour.Behaviour):
        ref = _BY_ROOT.get(tree)
        known = ref() if ref is not None else None
        return known if known is not None else Mission(root=tree)
    raise TypeError(f"expected a Mission or a py_trees behaviour, got {type(tree).__name__}")


def root_of(tree: Union[Mission, py_trees.behaviour.Behaviour]) -> py_trees.behaviour.Behaviour:
    """The behaviour to tick: a Mission's root, or ``tree`` itself."""
    return tree.root if isinstance(tree, Mission) else tree


def tree_report(with_memory: bool = False) -> dict:
    """What the tree that ran last did, from the blackboard's declared keys alone.

    Why not from the leaves: an application that reads leaf attributes must know which leaf
    classes a tree holds; the keys are the tree's published contract (``behaviours.keys``).

    Args:
        with_memory: add ``memory_recalled`` (the recalled sighting with its evidence tier,
            or None), ``memory_marked_stale`` (ids), ``memory_remembered`` (the verified target:
            ids and positions), ``memory_noted`` (what was remembered of what the robot saw
            on the way, counted by tier) and ``memory_effect`` (:func:`memory_effect`).

    Returns:
        ``detector_calls`` and ``detector_frames_reused`` (of those, identical frames that
        reused the last boxes); ``obstacle_clearance``: ``"available (depth)"``, or on a robot without
        depth ``"unavailable: no depth; forward speed capped at 0.25 m/s"`` (its cap), as the
        frames the detector (else the VLM) saw show it, or None before any frame; and the memory
        fields when asked; with ``search: explore``, ``exploration`` (views, area seen, frames,
        result) and, once no reachable place is left unseen, ``search_result: "searched everything"``.
    """
    clearance = next((value for value in (keys.peek(key) for key in keys.CLEARANCE_KEYS) if value is not None), None)
    report: dict = {"detector_calls": int(keys.peek(keys.DETECTOR_CALLS, 0)),
                    "detector_frames_reused": int(keys.peek(keys.DETECTOR_REUSED, 0)),
                    "obstacle_clearance": None if clearance is None else str(clearance)}
    exploration = keys.peek(keys.EXPLORATION)
    if exploration is not None:  # a search that explores: its views, what it saw, what it concluded
        report["exploration"] = exploration.as_dict()
        if exploration.searched_everything:
            report["search_result"] = SEARCHED_EVERYTHING
    if with_memory:
        hit = keys.peek(keys.MEMORY_HIT)
        report["memory_recalled"] = None if hit is None else {
            "id": hit.observation.id, "description": hit.observation.description,
            "position": [round(v, 3) for v in hit.observation.position], "similarity": round(hit.similarity, 3),
            "source": hit.observation.source}
        report["memory_marked_stale"] = list(keys.peek(keys.MEMORY_MARKED_STALE, ()))
        report["memory_remembered"] = [{"id": o.id, "position": [round(v, 3) for v in o.position]}
                                       for o in keys.peek(keys.MEMORY_REMEMBERED, ())]
        noted = keys.peek(keys.MEMORY_NOTED, ())
        report["memory_noted"] = {tier: sum(o.source == tier for o in noted) for tier in ("yolo", "vlm_named")}
        report["memory_effect"] = memory_effect(hit, keys.peek(keys.MEMORY_LOCAL_SEARCH),
                                                report["memory_marked_stale"], report["memory_remembered"],
                                                report["memory_noted"])
    return report


def memory_effect(hit: Any, local: Any, marked_stale: list, remembered: list, noted: dict) -> dict:
    """What memory did in one mission, in a few fields (``memory_effect`` of the summary).

    ``time_lost_s`` is the time the search at the recalled place took when the object was not
    found there (or found elsewhere on the way): what memory cost against the plan without it,
    at most (the full search starts with the map that search made, so some of it was not
    lost). When it was found there, the time it saved is not estimated here: what a blind
    search would have taken depends on the world; ``bench/bench_memory.py`` measures it side
    by side.
    """
    outcome = "nothing recalled" if hit is None else ("search still on" if local is None else local.outcome)
    spent = 0.0 if local is None else float(local.spent_s)
    return {"recalled": None if hit is None else hit.observation.source,
            "local_search": outcome, "local_search_s": round(spent, 3),
            "confirmed": outcome == "found there", "found_stale": bool(marked_stale),
            "time_lost_s": round(spent, 3) if outcome in ("not there", "timed out", "found elsewhere") else 0.0,
            "records_written": {"vlm_verified": len(remembered), **noted}}
