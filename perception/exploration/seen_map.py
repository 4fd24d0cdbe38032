"""The seen map: a 2-D grid of what the robot knows about the floor around it.

Why: a search that does not know what it has looked at can only follow a list of places,
and a list made before the robot saw the room is blind to what hides behind a crate. Each
cell of this grid says whether it is free to drive over, occupied (something stands there),
or unknown, and — separately — whether the camera has *seen* it within ``seen_range_m``, the
range at which the object looked for would have been noticed. Next-view choice
(:mod:`perception.exploration.next_view`) reads it; the search ends when no reachable pose
would show an unseen cell.

The grid needs no arena: it starts as a square around the first frame and grows (in whole
blocks) as the robot sees further, up to ``max_size_m`` a side, in the odometry frame the
frames are given in. Occupancy is a clamped log-odds per cell, so a depth speckle seen once
on free floor is outvoted by the frames that saw through it.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from perception.exploration.view_scan import ViewScan

#: Log-odds added to a cell a ray ended on (something stands there) and to one it passed over.
HIT_LOGODDS = 0.85
PASS_LOGODDS = -0.4
#: Clamp of the log-odds: a cell is never so sure it cannot change its mind within a few frames.
LOGODDS_MIN, LOGODDS_MAX = -2.0, 3.5
#: A cell above this log-odds is occupied, below ``FREE_BELOW`` free, in between unknown.
OCCUPIED_ABOVE = 0.5
FREE_BELOW = -0.3
#: Growth step of the grid: a frame that sees past the edge adds this much on that side.
GROW_M = 4.0


class SeenMap:
    """Free, occupied and seen cells in the odometry frame; grows as the robot sees further.

    Cells are indexed ``[ix, iy]``; cell ``(0, 0)``'s lower corner is at :attr:`origin`.

    Args:
        resolution_m: side of a cell.
        seen_range_m: floor farther than this from the camera is free but not *seen* (the
            object looked for would be too small there to notice).
        initial_size_m: side of the first square, centred on the first frame.
        max_size_m: the grid never grows beyond this side (a frame beyond it is clipped).
    """

    def __init__(self, resolution_m: float = 0.1, seen_range_m: float = 3.0, initial_size_m: float = 12.0,
                 max_size_m: float = 60.0) -> None:
        for name, value in (("resolution_m", resolution_m), ("seen_range_m", seen_range_m),
                            ("initial_size_m", initial_size_m), ("max_size_m", max_size_m)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"SeenMap {name} must be a positive finite number, got {value!r}")
        if initial_size_m > max_size_m:
            raise ValueError(f"SeenMap initial_size_m ({initial_size_m}) exceeds max_size_m ({max_size_m})")
        self.resolution = float(resolution_m)
        self.seen_range_m = float(seen_range_m)
        self.initial_size_m = float(initial_size_m)
        self.max_size_m = float(max_size_m)
        self.origin: Optional[tuple[float, float]] = None
        self.logodds = np.zeros((0, 0), dtype=np.float32)
        self.seen = np.zeros((0, 0), dtype=bool)
        #: Seen since the search's current pass began (``perception.exploration.explorer``):
        #: what the next view is chosen on. ``seen`` is everything ever seen.
        self.seen_this_pass = np.zeros((0, 0), dtype=bool)
        #: Frames integrated so far.
        self.frames = 0

    def __repr__(self) -> str:
        # What the text view and a recording's /tree show: a summary, never an address.
        if self.empty:
            return "SeenMap(empty)"
        return (f"SeenMap({self.shape[0]}x{self.shape[1]} cells of {self.resolution:g} m, "
                f"{self.seen_area_m2():.1f} m2 seen)")

    # ------------------------------------------------------------------ geometry

    @property
    def shape(self) -> tuple[int, int]:
        return self.logodds.shape  # type: ignore[return-value]

    @property
    def empty(self) -> bool:
        """No frame integrated yet: the grid has no cells."""
        return self.origin is None

    def cells(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cell indices of world points (may lie outside the grid)."""
        assert self.origin is not None
        return (np.floor((np.asarray(x) - self.origin[0]) / self.resolution).astype(np.int64),
                np.floor((np.asarray(y) - self.origin[1]) / self.resolution).astype(np.int64))

    def centre(self, ix: np.ndarray, iy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World centres of cells."""
        assert self.origin is not None
        return (self.origin[0] + (np.asarray(ix) + 0.5) * self.resolution,
                self.origin[1] + (np.asarray(iy) + 0.5) * self.resolution)

    def inside(self, ix: np.ndarray, iy: np.ndarray) -> np.ndarray:
        return (ix >= 0) & (iy >= 0) & (ix < self.shape[0]) & (iy < self.shape[1])

    def bounds(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` of the grid, world metres."""
        assert self.origin is not None
        return (self.origin[0], self.origin[1], self.origin[0] + self.shape[0] * self.resolution,
                self.origin[1] + self.shape[1] * self.resolution)

    def _start(self, x: float, y: float) -> None:
        n = int(math.ceil(self.initial_size_m / self.resolution))
        self.origin = (x - 0.5 * n * self.resolution, y - 0.5 * n * self.resolution)
        self.logodds = np.zeros((n, n), dtype=np.float32)
        self.seen = np.zeros((n, n), dtype=bool)
        self.seen_this_pass = np.zeros((n, n), dtype=bool)

    def _cover(self, x_min: float, y_min: float, x_max: float, y_max: float) -> None:
        """Grows the grid (by :data:`GROW_M` steps, within ``max_size_m``) to hold the box."""
        assert self.origin is not None
        res, step = self.resolution, int(round(GROW_M / self.resolution))
        limit = int(math.ceil(self.max_size_m / res))
        nx, ny = self.shape
        lo_x = hi_x = lo_y = hi_y = 0
        while x_min < self.origin[0] - lo_x * res and nx + lo_x + hi_x + step <= limit:
            lo_x += step
        while x_max > self.origin[0] + (nx + hi_x) * res and nx + lo_x + hi_x + step <= limit:
            hi_x += step
        while y_min < self.origin[1] - lo_y * res and ny + lo_y + hi_y + step <= limit:
            lo_y += step
        while y_max > self.origin[1] + (ny + hi_y) * res and ny + lo_y + hi_y + step <= limit:
            hi_y += step
        if lo_x or hi_x or lo_y or hi_y:
            pad = ((lo_x, hi_x), (lo_y, hi_y))
            self.logodds = np.pad(self.logodds, pad)
            self.seen = np.pad(self.seen, pad)
            self.seen_this_pass = np.pad(self.seen_this_pass, pad)
            self.origin = (self.origin[0] - lo_x * res, self.origin[1] - lo_y * res)

    # ------------------------------------------------------------------ what the cells say

    @property
    def occupied(self) -> np.ndarray:
        return self.logodds > OCCUPIED_ABOVE

    @property
    def free(self) -> np.ndarray:
        return self.logodds < FREE_BELOW

    def new_pass(self, seen_range_m: float) -> None:
        """Starts a search's next pass: nothing is seen in it yet, and seen means within ``seen_range_m``."""
        self.seen_this_pass[:] = False
        self.seen_range_m = float(seen_range_m)

    def seen_area_m2(self) -> float:
        """Floor and faces the camera has looked at within ``seen_range_m`` (every pass)."""
        return float(np.count_nonzero(self.seen)) * self.resolution ** 2

    def is_seen(self, x: float, y: float) -> bool:
        """Whether the cell holding ``(x, y)`` has been seen (False outside the grid)."""
        if self.empty:
            return False
        ix, iy = self.cells(np.array([x]), np.array([y]))
        return bool(self.inside(ix, iy)[0] and self.seen[ix[0], iy[0]])

    # ------------------------------------------------------------------ updates

    def mark_free_disc(self, x: float, y: float, radius_m: float) -> None:
        """The robot stands here: the cells under its footprint are free, and known to hold
        nothing else (its camera never sees them, but nothing can stand where it stands)."""
        if self.empty:
            self._start(x, y)
        self._cover(x - radius_m, y - radius_m, x + radius_m, y + radius_m)
        n = int(math.ceil(radius_m / self.resolution))
        cx, cy = self.cells(np.array([x]), np.array([y]))
        ix, iy = np.meshgrid(np.arange(cx[0] - n, cx[0] + n + 1), np.arange(cy[0] - n, cy[0] + n + 1), indexing="ij")
        wx, wy = self.centre(ix, iy)
        keep = self.inside(ix, iy) & (np.hypot(wx - x, wy - y) <= radius_m)
        self.logodds[ix[keep], iy[keep]] = np.minimum(self.logodds[ix[keep], iy[keep]], LOGODDS_MIN)
        self.seen[ix[keep], iy[keep]] = True
        self.seen_this_pass[ix[keep], iy[keep]] = True

    def integrate(self, scan: ViewScan) -> None:
        """Adds one frame's rays: free floor along each ray, a hit where it ended, seen cells
        from the nearest floor in view out to ``seen_range_m`` (or the hit, if nearer)."""
        if self.empty:
            self._start(scan.x, scan.y)
        reach = np.where(np.isfinite(scan.hit_m), scan.hit_m, scan.free_m)
        far = float(reach.max()) if reach.size else 0.0
        self._cover(scan.x - far, scan.y - far, scan.x + far, scan.y + far)
        res = self.resolution
        steps = np.arange(0.0, far + res, 0.5 * res)  # half a cell: no cell along a ray is skipped
        cos, sin = np.cos(scan.bearings), np.sin(scan.bearings)
        r = steps[None, :]
        xs = scan.x + cos[:, None] * r
        ys = scan.y + sin[:, None] * r
        ix, iy = self.cells(xs, ys)
        inside = self.inside(ix, iy)
        free_mask = inside & (r < scan.free_m[:, None] - 0.5 * res)
        seen_upto = np.minimum(reach, self.seen_range_m)
        seen_mask = inside & (r >= scan.near_m[:, None] - res) & (r <= seen_upto[:, None])
        flat = self.logodds.shape[1]
        free_cells = np.unique(ix[free_mask] * flat + iy[free_mask])
        hits = np.isfinite(scan.hit_m) & (scan.hit_m <= far)
        hx, hy = self.cells(scan.x + cos[hits] * scan.hit_m[hits], scan.y + sin[hits] * scan.hit_m[hits])
        hit_inside = self.inside(hx, hy)
        hit_cells = np.unique(hx[hit_inside] * flat + hy[hit_inside])
        free_cells = np.setdiff1d(free_cells, hit_cells, assume_unique=True)
        lo = self.logodds.reshape(-1)
        lo[free_cells] = np.clip(lo[free_cells] + PASS_LOGODDS, LOGODDS_MIN, LOGODDS_MAX)
        lo[hit_cells] = np.clip(lo[hit_cells] + HIT_LOGODDS, LOGODDS_MIN, LOGODDS_MAX)
        looked = ix[seen_mask] * flat + iy[seen_mask]
        face = hit_inside & (scan.hit_m[hits] <= self.seen_range_m)  # the face of what stands there, seen too
        looked = np.concatenate([looked, hx[face] * flat + hy[face]])
        for layer in (self.seen, self.seen_this_pass):
            layer.reshape(-1)[looked] = True
        self.frames += 1
