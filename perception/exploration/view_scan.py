"""A camera frame as a fan of planar rays: how far the floor was seen, where something stood.

Why: a forward RGB-D camera tells a search three things about the floor around it — which
cells were looked at (and so would have shown the object), which are free to drive over, and
where something stands in the way (and hides what is behind it). Robots turn depth into a
virtual laser scan for exactly this (ROS's ``depthimage_to_laserscan``): per image column
the nearest thing above the floor is a hit, and the floor seen before it is free. This module
does that, in the world frame, from :class:`perception.types.Observation` alone, so the
same code runs on the simulated camera and on a robot's.

Without depth (a monocular robot) the column's floor is where its pixel rays meet the ground
plane (the camera's height and pitch are the range, as ``perception.geometry`` ranges boxes):
the floor in view counts as seen, but nothing is known to stand on it, so nothing hides
anything. That is optimistic, and stated as such in ``docs/limits.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from perception.obstacles import pixel_rays
from perception.types import Observation

#: Pixel stride of the columns and rows read (80 x 60 samples of a 320 x 240 frame).
STRIDE = 4
#: Depth beyond this is not trusted (as ``perception.obstacles.MAX_RANGE_M``).
MAX_RANGE_M = 8.0
#: A point higher than this above the floor stands on it (as ``perception.obstacles.MIN_HEIGHT_M``);
#: lower, it is the floor.
FLOOR_BAND_M = 0.05
#: A point higher than this is above the robot and everything it looks for (a table top, a
#: ceiling lamp): it neither blocks the way nor hides the floor below it from this camera.
MAX_HEIGHT_M = 1.5


@dataclass(frozen=True)
class ViewScan:
    """One frame as planar rays from the camera, world frame.

    Attributes:
        x, y: the camera's planar position.
        bearings: world angle of each ray (radians), ``(N,)``.
        near_m: nearest floor seen along each ray (nothing nearer is in view).
        free_m: how far along each ray the floor is known to be free (up to a hit, or to the
            farthest floor seen).
        hit_m: range of the nearest thing standing on the floor along each ray (``inf``: none).
        has_depth: False for a monocular frame (``hit_m`` all ``inf``; ``free_m`` assumed).
    """

    x: float
    y: float
    bearings: np.ndarray
    near_m: np.ndarray
    free_m: np.ndarray
    hit_m: np.ndarray
    has_depth: bool


def _column_rays(observation: Observation, stride: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World directions of the strided pixel grid, ``(3, rows, cols)``, before scaling by depth."""
    k = observation.intrinsics
    shape = (len(range(0, k.height, stride)), len(range(0, k.width, stride)))
    rx, ry = pixel_rays((k.height, k.width), k, stride)
    rays = np.stack([rx.reshape(shape), ry.reshape(shape), np.ones(shape)])  # optical frame, z = 1
    world = np.tensordot(observation.camera_pose.rotation, rays, axes=1)
    return world[0], world[1], world[2]


def view_scan(observation: Observation, stride: int = STRIDE) -> ViewScan:
    """The frame's rays (see :class:`ViewScan`), from its depth, or its floor without depth.

    Args:
        observation: the frame (camera pose in the world frame, intrinsics, depth or none).
        stride: pixel stride of the samples.

    Returns:
        The scan; one ray per sampled column.
    """
    wx, wy, wz = _column_rays(observation, stride)
    pos = observation.camera_pose.position
    px, py, pz = float(pos[0]), float(pos[1]), float(pos[2])
    # Each column's bearing: its pixel ray at the optical centre row, on the floor plane.
    mid = wx.shape[0] // 2
    bearings = np.arctan2(wy[mid], wx[mid])
    cols = wx.shape[1]
    if observation.has_depth:
        z = observation.depth[::stride, ::stride].astype(np.float64)
        valid = (z > 0.0) & (z < MAX_RANGE_M)
        height = pz + z * wz
        planar = z * np.hypot(wx, wy)
        floor = valid & (height <= FLOOR_BAND_M)
        standing = valid & (height > FLOOR_BAND_M) & (height < MAX_HEIGHT_M)
        hit = np.where(standing, planar, np.inf).min(axis=0)
        floor_far = np.where(floor, planar, 0.0).max(axis=0)
        floor_near = np.where(floor, planar, np.inf).min(axis=0)
        free = np.where(np.isfinite(hit), hit, floor_far)
        near = np.minimum(np.where(np.isfinite(floor_near), floor_near, free), free)
        return ViewScan(px, py, bearings, near, free, hit, True)
    # Monocular: where each pixel ray meets the floor (rays at or above the horizon never do).
    down = wz < -1e-6
    ground = np.where(down, pz / np.where(down, -wz, 1.0) * np.hypot(wx, wy), np.inf)
    ground = np.where(ground < MAX_RANGE_M, ground, np.inf)
    near = ground.min(axis=0)
    far = np.where(np.isfinite(ground), ground, 0.0).max(axis=0)
    near = np.where(np.isfinite(near), near, 0.0)
    return ViewScan(px, py, bearings, near, far, np.full(cols, math.inf), False)
