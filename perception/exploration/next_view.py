"""Where to look from next: the reachable pose that would show the most unseen floor, and the way there.

Why: frontier-based exploration (Yamauchi 1997) and its next-best-view refinements are how a
robot searches a place it has no map of. Here the utility of a candidate pose is the unseen
area a full turn there would reveal (rays cast over the seen map, stopped by what stands on
the floor, out to the map's ``seen_range_m``), divided by the robot seconds it costs to get
there and turn (path length over the cruise speed, plus one turn): square metres revealed per
second. Candidates are the free cells a robot-sized disc can reach (a Dijkstra over the
inflated free cells), so the path goes round crates rather than through them. When no
reachable candidate would reveal at least ``min_gain_m2``, everything reachable has been seen.

All of it is pure numpy/scipy over a :class:`perception.exploration.seen_map.SeenMap`: no
robot, no clock, testable on a constructed grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional, Sequence

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from perception.exploration.seen_map import SeenMap


@dataclass(frozen=True)
class ExplorePlan:
    """How the planner weighs candidates (robot seconds and metres; see the module docstring).

    Attributes:
        robot_radius_m: cells nearer than this to an occupied cell cannot hold the robot's centre.
        comfort_m: cells nearer than this to an occupied cell cost more to cross (paths keep off
            walls, where the obstacle rule would slow them).
        cruise_mps: the speed a leg is planned at.
        turn_s: robot seconds of the turn made at each view.
        min_gain_m2: a view that reveals less than this is not worth going to.
        candidate_step_m: spacing of the candidate poses.
        revisit_m: a candidate this near an earlier view is not taken again.
        rays: rays of the full turn cast from each candidate.
        near_m: nothing nearer the robot's centre than this is in its camera's view while it
            turns (the camera's lowest ray meets the floor a little ahead of the base).
        passes: how many times the search looks everywhere before it has searched everything
            (see ``perception.exploration.explorer``).
        closer: each later pass's seen range, as a fraction of the one before.
    """

    robot_radius_m: float = 0.3
    comfort_m: float = 0.6
    cruise_mps: float = 0.35
    turn_s: float = 11.0
    min_gain_m2: float = 0.4
    candidate_step_m: float = 0.4
    revisit_m: float = 0.8
    rays: int = 48
    near_m: float = 0.6
    passes: int = 2
    closer: float = 0.6


@dataclass(frozen=True)
class ViewGoal:
    """The next place to look from: where, the way there, and what it is expected to show.

    Attributes:
        world_point: the pose's ``(x, y)``.
        waypoints: points to drive through, the last one ``world_point``.
        gain_m2: unseen area a full turn there is expected to reveal.
        path_m: length of the way there.
        face: a point to turn to on arrival (a view of a candidate, :func:`view_of`), or None.
    """

    world_point: tuple[float, float]
    waypoints: tuple[tuple[float, float], ...]
    gain_m2: float
    path_m: float
    face: Optional[tuple[float, float]] = None

    def __str__(self) -> str:
        what = (f"facing ({self.face[0]:+.2f}, {self.face[1]:+.2f})" if self.face is not None
                else f"{self.gain_m2:.1f} m2 unseen")
        return (f"({self.world_point[0]:+.2f}, {self.world_point[1]:+.2f}) m, {len(self.waypoints)} legs, "
                f"{self.path_m:.1f} m away, {what}")


def clearance_m(seen: SeenMap) -> np.ndarray:
    """Each cell's distance to the nearest occupied cell, metres."""
    return ndimage.distance_transform_edt(~seen.occupied) * seen.resolution


def traversable(seen: SeenMap, robot_radius_m: float, clearance: Optional[np.ndarray] = None) -> np.ndarray:
    """Cells the robot's centre may stand on: known free, and ``robot_radius_m`` clear of occupied
    cells (``clearance``: :func:`clearance_m`, when the caller has it already)."""
    if clearance is None:
        clearance = clearance_m(seen)
    return seen.free & (clearance >= robot_radius_m)


def _grid_graph(passable: np.ndarray, cost: np.ndarray, resolution: float):
    """The 8-connected graph of ``passable`` cells, edge weights the metres crossed times ``cost``."""
    nx, ny = passable.shape
    index = np.arange(nx * ny).reshape(nx, ny)
    rows, cols, weights = [], [], []
    for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
        j0, j1 = max(0, -dy), ny - max(0, dy)
        src = (slice(0, nx - dx), slice(j0, j1))
        dst = (slice(dx, nx), slice(j0 + dy, j1 + dy))
        both = passable[src] & passable[dst]
        ia, ib = index[src][both], index[dst][both]
        step = resolution * math.hypot(dx, dy)
        flat = cost.reshape(-1)
        rows.append(ia)
        cols.append(ib)
        weights.append(step * 0.5 * (flat[ia] + flat[ib]))
    r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)
    return coo_matrix((w, (r, c)), shape=(nx * ny, nx * ny)).tocsr()


def path_costs(seen: SeenMap, start: tuple[float, float], plan: ExplorePlan) -> tuple[np.ndarray, np.ndarray]:
    """Path cost from ``start`` to every cell (``inf`` where unreachable) and the predecessors.

    The start cell and its neighbours are passable whatever the map says (the robot stands
    there; a fresh map has only just seen around it).

    Returns:
        ``(cost (nx, ny), predecessors (nx*ny,))``, cost in metres weighted by closeness to
        obstacles (a straight leg in the open costs its length).
    """
    clearance = clearance_m(seen)
    passable = traversable(seen, plan.robot_radius_m, clearance)
    sx0, sy0 = divmod(start_cell(seen, start), seen.shape[1])
    passable[max(0, sx0 - 1):sx0 + 2, max(0, sy0 - 1):sy0 + 2] = True
    cost = 1.0 + 2.0 * np.clip((plan.comfort_m - clearance) / max(plan.comfort_m - plan.robot_radius_m, 1e-6),
                               0.0, 1.0)
    graph = _grid_graph(passable, cost, seen.resolution)
    start_index = sx0 * seen.shape[1] + sy0
    dist, pred = dijkstra(graph, directed=False, indices=start_index, return_predecessors=True)
    return dist.reshape(seen.shape), pred


def unseen_by_ray(seen: SeenMap, xs: np.ndarray, ys: np.ndarray, rays: int = 48, near_m: float = 0.0) -> np.ndarray:
    """Unseen area (m^2) along each of ``rays`` bearings from each ``(xs[i], ys[i])``, ``(len(xs), rays)``.

    Ray ``k`` points at world angle ``2 pi k / rays``. Rays stop at occupied cells (a cell's
    neighbours too: a wall seen in patches still blocks); unknown cells do not stop them (what
    is not known to stand there is hoped not to). Each sample weighs the area of its ring
    sector, so the figures are areas, whatever ``rays``. Cells nearer than ``near_m`` stop rays
    but are not counted (the camera does not see them).
    """
    if xs.size == 0:
        return np.zeros((0, rays))
    res = seen.resolution
    blocked = ndimage.binary_dilation(seen.occupied)
    unseen = ~seen.seen_this_pass & ~seen.occupied
    radii = np.arange(0.5 * res, seen.seen_range_m, 0.5 * res)
    angles = np.linspace(0.0, 2.0 * math.pi, rays, endpoint=False)
    weight = radii * (2.0 * math.pi / rays) * (0.5 * res)  # ring-sector area of a sample
    counted = np.where(radii >= near_m, weight, 0.0)
    ux, uy = np.cos(angles)[:, None] * radii[None, :], np.sin(angles)[:, None] * radii[None, :]
    out = np.empty((xs.size, rays))
    for i0 in range(0, xs.size, 64):  # chunks bound the memory (64 x rays x samples)
        cx, cy = xs[i0:i0 + 64, None, None] + ux[None], ys[i0:i0 + 64, None, None] + uy[None]
        ix, iy = seen.cells(cx, cy)
        inside = seen.inside(ix, iy)
        ix, iy = np.clip(ix, 0, seen.shape[0] - 1), np.clip(iy, 0, seen.shape[1] - 1)
        stop = blocked[ix, iy] | ~inside
        open_ = ~np.maximum.accumulate(stop, axis=2)  # the ray goes on until the first stop
        out[i0:i0 + 64] = ((unseen[ix, iy] & open_ & inside) * counted).sum(axis=2)
    return out


def view_gains(seen: SeenMap, xs: np.ndarray, ys: np.ndarray, rays: int = 48, near_m: float = 0.0) -> np.ndarray:
    """Unseen area (m^2) a full turn at each ``(xs[i], ys[i])`` would reveal, out to ``seen_range_m``
    (the sum of :func:`unseen_by_ray` over the turn)."""
    return unseen_by_ray(seen, xs, ys, rays, near_m).sum(axis=1)


def turn_to_see(unseen: np.ndarray, heading: float, fov_rad: float, min_area_m2: float = 0.05) -> float:
    """The shortest in-place turn (radians, + counter-clockwise) that brings every bearing with
    unseen area into the camera's view; 0 when the view already holds them or none has any.

    Args:
        unseen: unseen area per bearing, ray ``k`` at world angle ``2 pi k / len(unseen)``.
        heading: the camera's heading now (world radians).
        fov_rad: the camera's horizontal field of view.
        min_area_m2: bearings with less unseen area than this are not worth turning for.
    """
    rays = unseen.size
    wanted = np.nonzero(unseen >= min_area_m2)[0]
    if wanted.size == 0:
        return 0.0
    rel = np.mod(2.0 * math.pi * wanted / rays - heading + math.pi, 2.0 * math.pi) - math.pi  # (-pi, pi]
    half = 0.5 * fov_rad
    best = math.inf
    for sign in (1.0, -1.0):
        # Turning by t one way shows the relative angles [-half, t + half] (mirrored the other way).
        ahead = np.mod(sign * rel + half, 2.0 * math.pi)  # how far past the trailing edge each one is
        need = max(0.0, float(ahead.max()) - fov_rad)
        if need < abs(best):
            best = sign * need
    return best


def path_cells(pred: np.ndarray, goal_index: int, start_index: int, limit: int) -> list[int]:
    """Flat cell indices from ``start_index`` to ``goal_index`` along Dijkstra's predecessors."""
    cells = [goal_index]
    while cells[-1] != start_index and len(cells) < limit:
        prev = int(pred[cells[-1]])
        if prev < 0:
            break
        cells.append(prev)
    return cells[::-1]


def _line_clear(passable: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    n = max(abs(b[0] - a[0]), abs(b[1] - a[1])) * 2 + 1
    xs = np.rint(np.linspace(a[0], b[0], n)).astype(int)
    ys = np.rint(np.linspace(a[1], b[1], n)).astype(int)
    return bool(passable[xs, ys].all())


def simplify(seen: SeenMap, cells: Sequence[int], passable: np.ndarray, max_leg_m: float = 1.5) -> list[tuple[float, float]]:
    """Waypoints of a cell path: each the farthest cell still in a straight, passable line
    from the one before (legs at most ``max_leg_m``), the last the path's end."""
    ny = seen.shape[1]
    pts = [(c // ny, c % ny) for c in cells]
    max_cells = max(1, int(max_leg_m / seen.resolution))
    out: list[tuple[int, int]] = []
    i = 0
    while i < len(pts) - 1:
        j = min(len(pts) - 1, i + max_cells)
        while j > i + 1 and not _line_clear(passable, pts[i], pts[j]):
            j -= 1
        out.append(pts[j])
        i = j
    if not out:
        out = [pts[-1]]
    wx, wy = seen.centre(np.array([p[0] for p in out]), np.array([p[1] for p in out]))
    return [(float(x), float(y)) for x, y in zip(wx, wy)]


def start_cell(seen: SeenMap, start: tuple[float, float]) -> int:
    """The flat index of the cell holding ``start`` (clipped into the grid)."""
    sx, sy = seen.cells(np.array([start[0]]), np.array([start[1]]))
    return int(np.clip(sx[0], 0, seen.shape[0] - 1)) * seen.shape[1] + int(np.clip(sy[0], 0, seen.shape[1] - 1))


def route(seen: SeenMap, start: tuple[float, float], cost: np.ndarray, pred: np.ndarray, goal_cell: int,
          goal: tuple[float, float]) -> tuple[tuple[float, float], ...]:
    """The waypoints from ``start`` to ``goal`` (in ``goal_cell``) along :func:`path_costs`' result,
    simplified to straight legs (:func:`simplify`), the last one ``goal`` itself."""
    cells = path_cells(pred, goal_cell, start_cell(seen, start), cost.size)
    waypoints = simplify(seen, cells, np.isfinite(cost))
    waypoints[-1] = (float(goal[0]), float(goal[1]))
    return tuple(waypoints)


def choose_next_view(seen: SeenMap, start: tuple[float, float], plan: ExplorePlan = ExplorePlan(),
                     visited: Sequence[tuple[float, float]] = ()) -> Optional[ViewGoal]:
    """The reachable pose with the most unseen area per robot second (see the module docstring).

    Args:
        seen: the seen map.
        start: the robot's ``(x, y)`` now.
        plan: the weights.
        visited: poses already looked from (candidates within ``plan.revisit_m`` are skipped).

    Returns:
        The goal, or None when no reachable pose reveals ``plan.min_gain_m2``: everything
        reachable has been seen.
    """
    if seen.empty:
        return None
    cost, pred = path_costs(seen, start, plan)
    step = max(1, int(round(plan.candidate_step_m / seen.resolution)))
    reach = np.isfinite(cost)
    lattice = np.zeros_like(reach)
    lattice[::step, ::step] = True
    ix, iy = np.nonzero(reach & lattice)
    if ix.size == 0:
        return None
    xs, ys = seen.centre(ix, iy)
    if len(visited):
        v = np.asarray(visited, dtype=float)
        near = (np.hypot(xs[:, None] - v[None, :, 0], ys[:, None] - v[None, :, 1]) < plan.revisit_m).any(axis=1)
        ix, iy, xs, ys = ix[~near], iy[~near], xs[~near], ys[~near]
    gains = view_gains(seen, xs, ys, plan.rays, plan.near_m)
    worth = gains >= plan.min_gain_m2
    if not worth.any():
        return None
    seconds = cost[ix, iy] / plan.cruise_mps + plan.turn_s
    utility = np.where(worth, gains / seconds, -np.inf)
    best = int(np.argmax(utility))  # ties: the first in grid order, the same every run
    goal = (float(xs[best]), float(ys[best]))
    waypoints = route(seen, start, cost, pred, int(ix[best]) * seen.shape[1] + int(iy[best]), goal)
    return ViewGoal(goal, waypoints, float(gains[best]), float(cost[ix[best], iy[best]]))


def sight_clear(seen: SeenMap, a: tuple[float, float], b: tuple[float, float], spare_m: float = 0.4) -> bool:
    """Whether the map knows nothing standing on the line from ``a`` to ``b``, but for the last
    ``spare_m`` (what is looked at shows on the map as occupied itself)."""
    length = math.hypot(b[0] - a[0], b[1] - a[1])
    if length <= spare_m:
        return True
    t = np.linspace(0.0, 1.0 - spare_m / length, max(2, int(length / (0.5 * seen.resolution)) + 1))
    ix, iy = seen.cells(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
    keep = seen.inside(ix, iy)
    return not bool(seen.occupied[ix[keep], iy[keep]].any())


def view_of(seen: SeenMap, start: tuple[float, float], point: tuple[float, float], plan: ExplorePlan = ExplorePlan(),
            near_m: float = 0.8, far_m: float = 1.5,
            accept: Optional[Callable[[tuple[float, float]], bool]] = None) -> Optional[ViewGoal]:
    """The nearest reachable pose from which ``point`` is in plain sight, ``near_m`` to ``far_m``
    from it, and the way there: where to go back to a candidate the robot lost sight of
    (behind the crate its servo was held against, say) to look at it again.

    Args:
        seen: the seen map.
        start: the robot's ``(x, y)`` now.
        point: what is to be looked at.
        plan: the planner's weights (robot radius, comfort).
        near_m: the pose keeps at least this far from ``point``.
        far_m: and at most this far.
        accept: only poses ``(x, y)`` it accepts (None: any); a second look from another side, say.

    Returns:
        The goal (``face`` set to ``point``, no gain), or None when no such pose can be reached.
    """
    if seen.empty:
        return None
    cost, pred = path_costs(seen, start, plan)
    ix, iy = np.nonzero(np.isfinite(cost))
    xs, ys = seen.centre(ix, iy)
    ranges = np.hypot(xs - point[0], ys - point[1])
    ring = (ranges >= near_m) & (ranges <= far_m)
    if not ring.any():
        return None
    ix, iy, xs, ys = ix[ring], iy[ring], xs[ring], ys[ring]
    for k in np.argsort(cost[ix, iy], kind="stable"):
        pose = (float(xs[k]), float(ys[k]))
        if (accept is None or accept(pose)) and sight_clear(seen, pose, point):
            waypoints = route(seen, start, cost, pred, int(ix[k]) * seen.shape[1] + int(iy[k]), pose)
            return ViewGoal(pose, waypoints, 0.0, float(cost[ix[k], iy[k]]), face=(float(point[0]), float(point[1])))
    return None
