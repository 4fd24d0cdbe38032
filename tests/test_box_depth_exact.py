"""box_depth's partition median gives numpy.median's result bit for bit.

Missions turn a box's depth into world points that decide "close enough" and memory hits,
so the faster median must not move a single bit of any result.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
import pytest

from perception.geometry import box_depth
from perception.types import Box


def reference_box_depth(depth: np.ndarray, box: Box, inner_fraction: float = 0.5,
                        max_range_m: float = 20.0) -> Optional[float]:
    """box_depth as it was written with numpy.median (the reference)."""
    height, width = depth.shape[:2]
    cx, cy = box.center
    half_w = max(0.5, 0.5 * inner_fraction * box.width)
    half_h = max(0.5, 0.5 * inner_fraction * box.height)
    u1, u2 = int(math.floor(cx - half_w)), int(math.ceil(cx + half_w))
    v1, v2 = int(math.floor(cy - half_h)), int(math.ceil(cy + half_h))
    u1, v1 = max(u1, 0), max(v1, 0)
    u2, v2 = min(u2, width), min(v2, height)
    if u2 <= u1 or v2 <= v1:
        return None
    patch = depth[v1:v2, u1:u2].astype(np.float64).ravel()
    patch = patch[np.isfinite(patch) & (patch > 0.0) & (patch < max_range_m)]
    if patch.size == 0:
        return None
    return float(np.median(patch))


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.float16, np.uint16])
def test_partition_median_equals_numpy_median(dtype):
    rng = np.random.default_rng(7)
    for trial in range(300):
        depth = rng.uniform(-1.0, 25.0, size=(60, 80))
        if trial % 3 == 0:  # few distinct values: ties in the middle
            depth = np.round(depth)
        depth[rng.random(depth.shape) < 0.1] = rng.choice([np.nan, np.inf, -np.inf, 0.0, 20.0])
        depth = depth.astype(dtype) if dtype is not np.uint16 else np.nan_to_num(depth).clip(0, 30).astype(dtype)
        x1, y1 = rng.uniform(-10, 80), rng.uniform(-10, 60)
        box = Box(x1, y1, x1 + rng.uniform(0.1, 50), y1 + rng.uniform(0.1, 40))
        for max_range in (20.0, 8.1, math.inf):
            got, want = box_depth(depth, box, max_range_m=max_range), reference_box_depth(depth, box, max_range_m=max_range)
            assert (got is None) == (want is None)
            if want is not None:
                assert got == want and type(got) is float


def test_odd_and_even_counts():
    depth = np.full((10, 10), np.nan, dtype=np.float32)
    depth[4, 4], depth[4, 5] = 1.0, 2.0
    box = Box(0, 0, 10, 10)  # the inner region covers rows and columns 2..7
    assert box_depth(depth, box) == pytest.approx(1.5)
    depth[5, 5] = 7.0
    assert box_depth(depth, box) == 2.0
    assert box_depth(depth, box, max_range_m=1.5) == 1.0
