"""One search's exploration state: its seen map, the views it has looked from, what it concluded.

Why an object: the leaf that maps frames, the one that chooses the next view and the one
that drives there share one map and one list of views (as the verify leaves share an
opinion ledger); this holds them and the planner's weights, and says in words what the
search came to for the run's summary.

A search looks twice before it gives up. "Seen" means looked at from within the seen range,
and a detector or a VLM can still miss a small or far object there (or a VLM-led pattern can
miss it at the one moment its detector saw it). So when the first pass has seen everything it
can reach, the cells seen are forgotten by the planner (``SeenMap.seen_this_pass``; what is
free, occupied and ever seen is kept) and a second pass
looks again from nearer (``ExplorePlan.closer``: the seen range times 0.6, so from other
places); only when that pass too has nothing left to show has the search "searched everything".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from perception.exploration.next_view import (ExplorePlan, ViewGoal, choose_next_view, clearance_m, path_costs,
                                              route, turn_to_see, unseen_by_ray, view_of)
from perception.exploration.seen_map import SeenMap
from perception.exploration.view_scan import view_scan
from perception.types import Observation

#: The words a search that has seen every reachable place ends with (a summary's ``search_result``).
SEARCHED_EVERYTHING = "searched everything"


@dataclass(frozen=True)
class ExplorationReport:
    """What the exploration did so far, for the blackboard and a run's summary.

    Attributes:
        views: places looked from (the start included).
        seen_m2: floor and faces seen within the map's ``seen_range_m``.
        frames: camera frames mapped.
        searched_everything: no reachable pose would show anything unseen, on the last pass.
        passes: passes started (1, then 2 once the first had seen everything).
    """

    views: int
    seen_m2: float
    frames: int
    searched_everything: bool
    passes: int = 1

    def __str__(self) -> str:
        done = SEARCHED_EVERYTHING if self.searched_everything else "searching"
        return f"{self.views} views, pass {self.passes}, {self.seen_m2:.1f} m2 seen: {done}"

    def as_dict(self) -> dict:
        return {"views": self.views, "passes": self.passes, "seen_m2": round(self.seen_m2, 2), "frames": self.frames,
                "result": SEARCHED_EVERYTHING if self.searched_everything else "searching"}


class Explorer:
    """The seen map of one mission and the views chosen from it.

    Args:
        seen_map: the map (default: a new one).
        plan: the planner's weights.
        footprint_m: radius of the robot's footprint, marked free wherever it stands.
    """

    def __init__(self, seen_map: Optional[SeenMap] = None, plan: ExplorePlan = ExplorePlan(),
                 footprint_m: float = 0.3) -> None:
        self.map = seen_map if seen_map is not None else SeenMap()
        self.plan = plan
        self.footprint_m = footprint_m
        self.views: list[tuple[float, float]] = []
        self.searched_everything = False
        self.passes = 1
        #: Views looked from in passes before this one (the report counts them all).
        self._earlier_views = 0

    def add_frame(self, observation: Observation, base_xy: tuple[float, float]) -> None:
        """Maps one frame, and the robot's footprint where it stands."""
        self.map.integrate(view_scan(observation))
        self.map.mark_free_disc(base_xy[0], base_xy[1], self.footprint_m)

    def turn_needed(self, here: tuple[float, float], heading: float, fov_rad: float) -> float:
        """The in-place turn (radians, + counter-clockwise) that shows every bearing from ``here``
        with unseen floor (0: nothing left to see from here; a fresh map: nearly a full turn)."""
        if self.map.empty:
            return 2.0 * np.pi
        unseen = unseen_by_ray(self.map, np.array([here[0]]), np.array([here[1]]), rays=72,
                               near_m=self.plan.near_m)[0]
        return turn_to_see(unseen, heading, fov_rad)

    def next_view(self, here: tuple[float, float]) -> Optional[ViewGoal]:
        """Records ``here`` as looked from, and chooses the next view (None: searched everything)."""
        self.views.append((float(here[0]), float(here[1])))
        goal = choose_next_view(self.map, here, self.plan, self.views)
        while goal is None and self.passes < self.plan.passes:
            self._look_again(here)
            goal = choose_next_view(self.map, here, self.plan, self.views)
        self.searched_everything = goal is None
        return goal

    def view_of(self, here: tuple[float, float], point: tuple[float, float],
                accept: Optional[Callable[[tuple[float, float]], bool]] = None) -> Optional[ViewGoal]:
        """The nearest reachable pose with ``point`` in plain sight (and that ``accept`` accepts,
        None: any), and the way there (None: none is known); not a view of the search, so not
        recorded as looked from."""
        return view_of(self.map, here, point, self.plan, accept=accept)

    def _look_again(self, here: tuple[float, float]) -> None:
        """Starts the next pass: nothing counts as seen but the floor under the robot, from nearer."""
        self.passes += 1
        self._earlier_views += len(self.views) - 1  # the place it stands carries on into the new pass
        self.views = [(float(here[0]), float(here[1]))]
        self.map.new_pass(self.map.seen_range_m * self.plan.closer)
        self.map.mark_free_disc(here[0], here[1], self.footprint_m)

    def path_to(self, here: tuple[float, float], goal: tuple[float, float]) -> Optional[tuple[tuple[float, float], ...]]:
        """Waypoints from ``here`` to ``goal`` on the current map, or None when it cannot be reached now."""
        cost, pred = path_costs(self.map, here, self.plan)
        gx, gy = self.map.cells(np.array([goal[0]]), np.array([goal[1]]))
        if not self.map.inside(gx, gy)[0] or not np.isfinite(cost[gx[0], gy[0]]):
            return None
        return route(self.map, here, cost, pred, int(gx[0]) * self.map.shape[1] + int(gy[0]), goal)

    def report(self) -> ExplorationReport:
        return ExplorationReport(self._earlier_views + len(self.views), self.map.seen_area_m2(), self.map.frames,
                                 self.searched_everything, self.passes)

    def way_open(self, here: tuple[float, float], waypoints) -> bool:
        """Whether the straight legs from ``here`` through ``waypoints`` cross no occupied cell
        (with the robot's radius): the map has not since seen anything standing on them."""
        if not len(waypoints) or self.map.empty:
            return True
        blocked = clearance_m(self.map) < self.plan.robot_radius_m
        points = [here, *waypoints]
        for (ax, ay), (bx, by) in zip(points[:-1], points[1:]):
            n = max(2, int(np.hypot(bx - ax, by - ay) / (0.5 * self.map.resolution)) + 1)
            ix, iy = self.map.cells(np.linspace(ax, bx, n), np.linspace(ay, by, n))
            keep = self.map.inside(ix, iy)
            # Skip the first half-metre: the robot itself may stand close to what it is leaving.
            near = np.hypot(np.linspace(ax, bx, n) - here[0], np.linspace(ay, by, n) - here[1]) < 0.5
            if blocked[ix[keep & ~near], iy[keep & ~near]].any():
                return False
        return True
