"""ChooseNextView: the next place to look from, chosen on what the robot has seen so far.

Why: the search's "where next?" must come from the robot's own frames, not from a list made
for an arena only a simulator knows. This leaf asks the explorer for the reachable pose that
would show the most unseen floor per robot second (``perception.exploration.next_view``),
and ends the search when there is none: every reachable place has been seen.
"""

from __future__ import annotations

import py_trees

from typing import Optional

from behaviours import keys
from perception.exploration.explorer import SEARCHED_EVERYTHING, Explorer
from perception.exploration.next_view import ViewGoal
from perception.geometry import near_any
from perception.params import require_count, require_positive_finite
from perception.vlm.opinions import OpinionLedger, from_another_side
from robot_api.robot import Robot


#: Share of a run's ``budget_s`` after which the rejected candidates get their second look,
#: whether or not the first pass has seen everything: half the budget is left for the looks and
#: for the rest of the first pass.
LATE_LOOKS_SHARE = 0.5


class ChooseNextView(py_trees.behaviour.Behaviour):
    """Puts the next view on ``/next_view``; FAILURE once everything reachable has been seen.

    A goal setter like ``NextVantage``: the leg that follows (``FollowPath`` on
    ``/next_view``) drives there. The robot's pose now counts as a view looked from (the
    scan before this leaf turned there).

    Blackboard:
        reads ``/memory_local_search``, ``/passed_candidates``, ``/deferred_candidates``,
        ``/rejected_points``, ``/empty_sightings``; writes ``/next_view``, ``/exploration``,
        ``/doubts_deferred``.

    Before a view of the search, a view of a candidate: when the pattern's opinions on one are
    undecided and lean "yes" (it was lost from sight before its verdict: the servo held
    against the crate in front of it, the track dropped as the robot turned), the view is the
    nearest reachable pose with the candidate in plain sight, and the robot turns to it on
    arrival, at most ``max_returns`` times for each candidate. A robot that loses what it was
    about to verify goes back to it rather than searching elsewhere.

    When the first pass has seen everything reachable, the candidates the VLM rejected get a
    second look (``OpinionLedger.reopen_rejected``: their "no"s are kept, so one more rejects
    them and only more "yes" than "no" confirms): a view of each, once, before the second pass
    looks everywhere again. A model's consistent mistake about a few views (a red ball called
    orange from afar) then costs a detour, not the mission. With a ``budget_s``, the second
    looks come halfway through it at the latest (:data:`LATE_LOOKS_SHARE`), the first pass
    going on after them: in a large place the first pass can outlast the budget, and a true
    target the model called another colour from its first two views then never got its look.

    After a memory-first mission's local search (``/memory_local_search`` says it handed
    over), two looks come first: at a candidate the VLM rejected at the recalled place (its
    second look, now, not after the whole search: a rejection there goes against what was
    verified there), then at each candidate the local search passed by on the way
    (``/passed_candidates``), nearest first. A second look is from another side
    (``OpinionLedger.reopen_rejected``), where one can be reached.

    Each run defers doubts (``/doubts_deferred``): candidates at places memory knows hold
    something else (``behaviours.remembered_doubt``) are passed by until the second looks'
    moment (the first pass done, or half the budget gone), or until nothing is left to see;
    then a look at each one passed by (``/deferred_candidates``), nearest first, follows the
    rejected ones'. Memory's words may be wrong (the target misnamed once), so a doubted place
    is looked at later, never left out.

    Parameters:
        robot: the robot (its pose).
        explorer: the mission's exploration state (shared with ``MapSeen`` and ``FollowPath``).
        ledger: the pattern's opinions (None: never go back to a candidate).
        votes: "yes" opinions that confirm (as the verify leaves').
        votes_to_reject: "no" opinions that reject (as the verify leaves').
        max_returns: times to go back to one candidate.
        budget_s: robot seconds one run of the search has (None: no bound; the second looks
            come only once the first pass has seen everything).

    Returns:
        SUCCESS with a view on ``/next_view``; FAILURE with "searched everything" when no
        reachable pose would show anything unseen.
    """

    def __init__(self, robot: Robot, explorer: Explorer, ledger: Optional[OpinionLedger] = None, votes: int = 2,
                 votes_to_reject: int = 2, max_returns: int = 2, budget_s: Optional[float] = None,
                 name: str = "ChooseNextView") -> None:
        super().__init__(name=name)
        require_count("max_returns", max_returns, 0, name)
        if budget_s is not None:
            require_positive_finite("budget_s", budget_s, name)
        self.budget_s = budget_s
        self._run_started: Optional[float] = None  # robot time this run of the search started
        self._late_looks_taken = False
        self.robot = robot
        self.explorer = explorer
        self.ledger = ledger
        self.votes = votes
        self.votes_to_reject = votes_to_reject
        self.max_returns = max_returns
        self._returns: list[list] = []  # [world point, times gone back to it]
        self._second_looks: list[tuple[float, float, float]] = []  # reopened candidates not looked at yet
        self._handed_over = None  # the local search report whose first looks were queued
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.NEXT_VIEW, write=True)
        keys.register(self.blackboard, keys.EXPLORATION, write=True)
        keys.register(self.blackboard, keys.MEMORY_LOCAL_SEARCH)
        keys.register(self.blackboard, keys.PASSED_CANDIDATES)
        keys.register(self.blackboard, keys.DEFERRED_CANDIDATES)
        keys.register(self.blackboard, keys.DOUBTS_DEFERRED, write=True)
        for key in keys.JUDGED_PLACES:
            keys.register(self.blackboard, key)

    def new_run(self) -> None:
        # A run of the pattern (the full search after a local one) has its budget from its start.
        self._run_started = self.robot.now()
        self._late_looks_taken = False
        self.blackboard.set(keys.DOUBTS_DEFERRED.name, True, overwrite=True)

    def _late(self) -> bool:
        """Whether this run is past :data:`LATE_LOOKS_SHARE` of its budget."""
        if self.budget_s is None:
            return False
        now = self.robot.now()
        if self._run_started is None:
            self._run_started = now
        return now - self._run_started >= LATE_LOOKS_SHARE * self.budget_s

    def setup(self, **kwargs) -> None:
        self.blackboard.set(keys.NEXT_VIEW.name, None, overwrite=True)
        self.blackboard.set(keys.EXPLORATION.name, None, overwrite=True)
        self.blackboard.set(keys.DOUBTS_DEFERRED.name, False, overwrite=True)

    def _back_to_candidate(self, here: tuple[float, float]) -> Optional[ViewGoal]:
        """A view of the first unfinished candidate not gone back to ``max_returns`` times yet."""
        if self.ledger is None:
            return None
        for point, yes, no in self.ledger.unfinished(self.votes, self.votes_to_reject):
            entry = next((e for e in self._returns if near_any(point, [e[0]], self.ledger.radius_m)), None)
            if entry is None:
                entry = [point, 0]
                self._returns.append(entry)
            if entry[1] >= self.max_returns:
                continue
            entry[1] += 1
            goal = self._view_of(here, point, "back to the candidate at", f" ({yes} yes / {no} no so far)")
            if goal is not None:
                return goal
        return None

    def _view_of(self, here: tuple[float, float], point, what: str, why: str = "") -> Optional[ViewGoal]:
        """A view of ``point`` (None: none reachable), said in the feedback."""
        goal = self.explorer.view_of(here, (point[0], point[1]))
        if goal is not None:
            self.feedback_message = f"{what} ({point[0]:.1f}, {point[1]:.1f}){why}, {goal.path_m:.1f} m away"
        return goal

    def _second_look(self, here: tuple[float, float]) -> Optional[ViewGoal]:
        """A view of the next candidate reopened after its rejection (or passed by), once each."""
        while self._second_looks:
            point = self._second_looks.pop(0)
            if self.ledger is not None and near_any(point, keys.read_judged_places(self.blackboard, self.ledger),
                                                    self.ledger.radius_m):
                continue  # judged since it was queued
            earlier = [] if self.ledger is None else self.ledger.earlier_views(point)
            goal = None
            if earlier:
                goal = self.explorer.view_of(here, (point[0], point[1]),
                                             accept=lambda pose: from_another_side(point, pose, earlier))
                if goal is None:
                    self.ledger.any_side(point)  # no other side within reach: from where it can
                else:
                    self.feedback_message = (f"a second look from another side at the candidate rejected at "
                                             f"({point[0]:.1f}, {point[1]:.1f}), {goal.path_m:.1f} m away")
            if goal is None:
                what = "a second look at the candidate rejected at" if earlier else "a look at the candidate passed at"
                goal = self._view_of(here, point, what)
            if goal is not None:
                return goal
        return None

    def _reopened_look(self, here: tuple[float, float]) -> Optional[ViewGoal]:
        """Reopens the rejected for their second look, releases the doubts, and returns the
        view of the first candidate queued (None: none)."""
        self._second_looks = [] if self.ledger is None else self.ledger.reopen_rejected(self.votes_to_reject)
        self._second_looks += self._released_doubts(here)
        return self._second_look(here)

    def _released_doubts(self, here: tuple[float, float]) -> list[tuple[float, float, float]]:
        """Ends the deferral of doubts; returns the doubted candidates passed by meanwhile, nearest first."""
        if not keys.read(self.blackboard, keys.DOUBTS_DEFERRED, False):
            return []
        self.blackboard.set(keys.DOUBTS_DEFERRED.name, False, overwrite=True)
        return self._unjudged_nearest_first(keys.read(self.blackboard, keys.DEFERRED_CANDIDATES, ()), here)

    def _unjudged_nearest_first(self, points, here: tuple[float, float]) -> list[tuple[float, float, float]]:
        """``points`` less those near a judged place, nearest to ``here`` first."""
        judged = keys.read_judged_places(self.blackboard, self.ledger)
        radius = 0.5 if self.ledger is None else self.ledger.radius_m
        kept = [p for p in points if not near_any(p, judged, radius)]
        return sorted(kept, key=lambda p: (p[0] - here[0]) ** 2 + (p[1] - here[1]) ** 2)

    def _after_hand_over(self, here: tuple[float, float]) -> None:
        """Queues the first looks of a full search that follows a local search, once."""
        report = keys.read(self.blackboard, keys.MEMORY_LOCAL_SEARCH)
        if (report is None or report is self._handed_over or report.area is None
                or report.outcome not in ("not there", "timed out")):
            return
        self._handed_over = report
        area = report.area
        reopened = [] if self.ledger is None else self.ledger.reopen_near(area.point, area.radius_m,
                                                                          self.votes_to_reject)
        passed = self._unjudged_nearest_first(
            [p for p in keys.read(self.blackboard, keys.PASSED_CANDIDATES, ()) if not area.holds(p)], here)
        self._second_looks = reopened + passed + self._second_looks

    def _publish(self, goal: Optional[ViewGoal]) -> py_trees.common.Status:
        """Puts ``goal`` (None: none) and the exploration's report on the blackboard."""
        self.blackboard.set(keys.NEXT_VIEW.name, goal, overwrite=True)
        self.blackboard.set(keys.EXPLORATION.name, self.explorer.report(), overwrite=True)
        return py_trees.common.Status.SUCCESS

    def update(self) -> py_trees.common.Status:
        pose = self.robot.pose()
        here = (pose.x, pose.y)
        self._after_hand_over(here)
        back = self._back_to_candidate(here) or self._second_look(here)
        if back is not None:
            return self._publish(back)
        passes = self.explorer.passes
        if passes == 1 and not self._late_looks_taken and self._late():
            # Half the budget gone and the first pass not done: the rejected get their look now.
            self._late_looks_taken = True
            look = self._reopened_look(here)
            if look is not None:
                self.feedback_message += " (half the budget gone)"
                return self._publish(look)
        goal = self.explorer.next_view(here)
        if passes == 1 < self.explorer.passes:
            # The first pass has seen everything and found nothing better: the rejected get a second look.
            look = self._reopened_look(here)
            if look is not None:
                return self._publish(look)
        if goal is None:  # nothing left to see: what was deferred is looked at before giving up
            self._second_looks = self._released_doubts(here)
            look = self._second_look(here)
            if look is not None:
                return self._publish(look)
        self._publish(goal)
        if goal is None:
            self.feedback_message = SEARCHED_EVERYTHING
            return py_trees.common.Status.FAILURE
        self.feedback_message = (f"view ({goal.world_point[0]:.1f}, {goal.world_point[1]:.1f}): "
                                 f"{goal.gain_m2:.1f} m2 unseen, {goal.path_m:.1f} m away")
        return py_trees.common.Status.SUCCESS
