"""Seen maps of square rooms for the exploration tests: built cell by cell, no camera needed."""

from __future__ import annotations

import numpy as np

from perception.exploration import SeenMap
from perception.exploration.seen_map import LOGODDS_MAX


def square_room(half_m: float, map_size_m: float, wall_m: float = 0.2, seen_floor: bool = True
                ) -> tuple[SeenMap, np.ndarray, np.ndarray, np.ndarray]:
    """A room ``2 * half_m`` across, centred on the origin: the floor free, the walls occupied
    and both seen (the floor only with ``seen_floor``).

    Returns:
        ``(seen, x, y, inside)``: the map, its cell centres and the floor's mask (to add
        obstacles to).
    """
    seen = SeenMap(resolution_m=0.1, seen_range_m=3.0, initial_size_m=map_size_m)
    seen.mark_free_disc(0.0, 0.0, 0.3)
    n = seen.shape[0]
    ix, iy = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    x, y = seen.centre(ix, iy)
    inside = (np.abs(x) < half_m) & (np.abs(y) < half_m)
    wall = ~inside & (np.abs(x) < half_m + wall_m) & (np.abs(y) < half_m + wall_m)
    seen.logodds[inside] = -2.0
    seen.logodds[wall] = LOGODDS_MAX
    for layer in (seen.seen, seen.seen_this_pass):
        layer[(inside | wall) if seen_floor else wall] = True
    return seen, x, y, inside
