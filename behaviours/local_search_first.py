"""LocalSearchFirst: run a pattern at the remembered place first, then, if need be, everywhere.

Why: a memory-first mission should not build its pattern twice (two sets of perception
leaves writing the same blackboard keys, two trackers, two ledgers). It runs the one
pattern twice instead: first as a local search — only candidates near the place memory
recalled count, and exploring means going there and looking — within its own robot-clock
budget; when that run fails (the object is not there) or its budget is spent, the pattern
is stopped (its leaves stop the robot) and started again, in the same tick, as the plain
search. The plain search then has the mission's whole budget of its own
(``full_budget_s``): what the local search spent is never the reason a mission fails, so a
memory never makes a mission fail that would have succeeded without it. The pattern's root
starts each run afresh (``trees.run_state``); what is searched, and where, is told to its
leaves through ``/local_search``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterator, Optional, Sequence

import py_trees

from behaviours import keys
from perception.geometry import near_any
from perception.params import require_positive_finite
from robot_api.robot import Robot


@dataclass(frozen=True)
class LocalSearchReport:
    """How the local search at the recalled place ended.

    Attributes:
        outcome: ``"found there"`` (the pattern succeeded during it, at the place),
            ``"found elsewhere"`` (during it, away from the place: moved to where the robot saw
            it on the way), ``"not there"`` (it looked and handed over), or ``"timed out"``.
        spent_s: robot seconds it took.
        area: where it searched (None: not known).
    """

    outcome: str
    spent_s: float
    area: Optional["LocalArea"] = None


@dataclass(frozen=True)
class LocalArea:
    """Where a local search looks: the remembered place and how near it a candidate must be.

    Attributes:
        point: the recalled object's ``(x, y)``, world frame.
        radius_m: candidates farther than this from ``point`` (planar) are not taken up.
    """

    point: tuple[float, float]
    radius_m: float

    def holds(self, point: Optional[Sequence[float]]) -> bool:
        """Whether ``point`` (world ``(x, y[, z])``; None: no) lies in the area."""
        return near_any(point, [self.point], self.radius_m)


class LocalSearchFirst(py_trees.decorators.Decorator):
    """Runs ``child`` as a local search at ``/goal_point`` first, then as the full search.

    Blackboard:
        reads ``/goal_point`` (Recall's: None when memory had nothing, and then there is no
        local search); writes ``/local_search`` and ``/memory_local_search`` (how it ended).

    Parameters:
        child: the pattern (a ``trees.composition.PatternRun``: it starts each run afresh).
        robot: the robot (its clock bounds the local search).
        local_budget_s: robot seconds the local search may take.
        radius_m: during the local search, only candidates this near the place count.
        full_budget_s: robot seconds the full search may take, counted from its start (None:
            unbounded here, the caller bounds it).

    Returns:
        The child's status; a local search that fails or runs out of time is not a failure
        but the start of the full search, whose result is the decorator's (FAILURE once
        ``full_budget_s`` is spent, after stopping the child).
    """

    def __init__(self, child: py_trees.behaviour.Behaviour, robot: Robot, local_budget_s: float,
                 radius_m: float, full_budget_s: Optional[float] = None, name: str = "LocalThenFullSearch") -> None:
        super().__init__(name=name, child=child)
        require_positive_finite("local_budget_s", local_budget_s, name)
        require_positive_finite("radius_m", radius_m, name)
        if full_budget_s is not None:
            require_positive_finite("full_budget_s", full_budget_s, name)
        self.robot = robot
        self.local_budget_s = local_budget_s
        self.radius_m = radius_m
        self.full_budget_s = full_budget_s
        self.deadline = math.inf
        self.full_deadline = math.inf
        #: Robot seconds the last local search took (0 while none ran).
        self.local_spent_s = 0.0
        self.timed_out = False
        self._started_at = 0.0
        #: Why the last local search ended ("not there", "timed out"); None while none ended.
        self.local_outcome: Optional[str] = None
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.GOAL_POINT)
        keys.register(self.blackboard, keys.VERIFIED_POINTS)
        keys.register(self.blackboard, keys.LOCAL_SEARCH, write=True)
        keys.register(self.blackboard, keys.MEMORY_LOCAL_SEARCH, write=True)

    def setup(self, **kwargs) -> None:
        self.blackboard.set(keys.LOCAL_SEARCH.name, None, overwrite=True)
        self.blackboard.set(keys.MEMORY_LOCAL_SEARCH.name, None, overwrite=True)

    def _report(self, outcome: str, spent_s: float) -> None:
        area = keys.read(self.blackboard, keys.LOCAL_SEARCH)
        self.blackboard.set(keys.MEMORY_LOCAL_SEARCH.name, LocalSearchReport(outcome, round(spent_s, 3), area),
                            overwrite=True)

    @property
    def searching_locally(self) -> bool:
        return keys.read(self.blackboard, keys.LOCAL_SEARCH) is not None

    def initialise(self) -> None:
        goal = keys.read(self.blackboard, keys.GOAL_POINT)
        area = None if goal is None else LocalArea((float(goal[0]), float(goal[1])), self.radius_m)
        self.blackboard.set(keys.LOCAL_SEARCH.name, area, overwrite=True)
        now = self.robot.now()
        self.deadline = now + self.local_budget_s
        self.local_outcome = None
        self.local_spent_s = 0.0
        self.timed_out = False
        self._started_at = now
        self.full_deadline = math.inf if area is not None else self._full_deadline_from(now)

    def _full_deadline_from(self, now: float) -> float:
        return math.inf if self.full_budget_s is None else now + self.full_budget_s

    def _local_search_over(self) -> Optional[str]:
        status = self.decorated.status
        if status == py_trees.common.Status.FAILURE:
            return "not there"
        if status == py_trees.common.Status.RUNNING and self.robot.now() >= self.deadline:
            return f"timed out after {self.local_budget_s:.0f}s of robot time"
        return None

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        # Decorator.tick, with one addition: the switch to the full search happens between the
        # child's tick and this node's, so the full search's first tick is this tick.
        if self.status != py_trees.common.Status.RUNNING:
            self.initialise()
        yield from self.decorated.tick()
        ended = self._local_search_over() if self.searching_locally else None
        if ended is not None:
            if self.decorated.status == py_trees.common.Status.RUNNING:
                self.decorated.stop(py_trees.common.Status.INVALID)
            self.local_outcome = ended
            now = self.robot.now()
            self.local_spent_s = now - self._started_at
            self._report("not there" if ended == "not there" else "timed out", self.local_spent_s)
            self.full_deadline = self._full_deadline_from(now)
            self.blackboard.set(keys.LOCAL_SEARCH.name, None, overwrite=True)
            yield from self.decorated.tick()
        new_status = self.update()
        if new_status != py_trees.common.Status.RUNNING:
            self.stop(new_status)
        self.status = new_status
        yield self

    def update(self) -> py_trees.common.Status:
        status = self.decorated.status
        if status == py_trees.common.Status.SUCCESS and self.searching_locally:
            self.local_spent_s = self.robot.now() - self._started_at
            area = keys.read(self.blackboard, keys.LOCAL_SEARCH)
            verified = tuple(keys.read(self.blackboard, keys.VERIFIED_POINTS, ()))
            there = bool(verified) and area.holds(verified[-1])
            self._report("found there" if there else "found elsewhere", self.local_spent_s)
        if (status == py_trees.common.Status.RUNNING and not self.searching_locally
                and self.robot.now() >= self.full_deadline):
            self.timed_out = True
            self.decorated.stop(py_trees.common.Status.INVALID)
            self.feedback_message = f"the full search timed out after {self.full_budget_s:.0f}s of robot time"
            return py_trees.common.Status.FAILURE
        if self.searching_locally:
            self.feedback_message = f"searching at the remembered place, {self.deadline - self.robot.now():.1f}s left"
        else:
            self.feedback_message = "searching everywhere" + (
                f" (local search: {self.local_outcome})" if self.local_outcome else "")
        return status
