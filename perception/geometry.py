"""Geometry that turns a box in an image into a point in the world.

Why: memory, "close enough" checks and go-to-point all need to know *where* a detection is,
not just where it sits in the image. With a depth image, pinhole intrinsics and the camera
pose, the centre of a box back-projects to a world point. These are small pure functions so
they can be checked against the simulator's ground truth without a tree or a model.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from perception.types import Box, CameraIntrinsics, Pose3D


def box_depth(depth: np.ndarray, box: Box, inner_fraction: float = 0.5,
              max_range_m: float = 20.0) -> Optional[float]:
    """Robust depth of the object inside a box: the median of the box's inner region.

    Why the inner region: box corners hold background (a sphere does not fill its box), so
    the centre part holds the object's own pixels.

    This runs on every tracked frame, so it avoids ``numpy.median``'s copies and checks: the
    patch is compared in its own float type (exact when the range limits are representable
    in it, as 0 and 20 m are in float32; otherwise in float64 as before), and the middle
    order statistics come from one ``partition`` of the valid pixels. The result is
    ``numpy.median``'s to the bit: the same element for an odd count, and for an even count
    the same float64 mean of the two middle elements.

    Args:
        depth: ``(H, W)`` z-depth image in metres.
        box: the box in pixels.
        inner_fraction: side fraction of the box (centred) that is sampled.
        max_range_m: depths beyond this (or non-finite, or <= 0) count as invalid.

    Returns:
        The median depth in metres, or ``None`` when no valid pixel lies in the region.
    """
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
    patch = depth[v1:v2, u1:u2]
    if patch.dtype.kind != "f" or float(patch.dtype.type(max_range_m)) != max_range_m:
        patch = patch.astype(np.float64)
    # NaN and -inf fail "> 0", +inf fails "< max_range_m": the two tests are the validity check.
    valid = patch[(patch > 0.0) & (patch < max_range_m)]
    count = valid.size
    if count == 0:
        return None
    middle = count // 2
    if count % 2:
        valid.partition(middle)
        return float(valid[middle])
    valid.partition((middle - 1, middle))
    return (float(valid[middle - 1]) + float(valid[middle])) / 2.0


def pixel_to_camera(u: float, v: float, z: float, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Back-projects pixel ``(u, v)`` at z-depth ``z`` into the optical frame (x right, y down, z fwd)."""
    x = (u - intrinsics.cx) * z / intrinsics.fx
    y = (v - intrinsics.cy) * z / intrinsics.fy
    return np.array([x, y, z], dtype=float)


def camera_to_pixel(point_cam: np.ndarray, intrinsics: CameraIntrinsics) -> Optional[tuple[float, float]]:
    """Projects a point in the optical frame to pixels; ``None`` when it is behind the camera."""
    x, y, z = (float(c) for c in point_cam)
    if z <= 1e-9:
        return None
    return (intrinsics.fx * x / z + intrinsics.cx, intrinsics.fy * y / z + intrinsics.cy)


def world_to_camera(point_world: np.ndarray, camera_pose: Pose3D) -> np.ndarray:
    """Maps a world point into the camera's optical frame."""
    return camera_pose.rotation.T @ (np.asarray(point_world, dtype=float) - camera_pose.position)


def box_to_world(box: Box, depth: np.ndarray, intrinsics: CameraIntrinsics,
                 camera_pose: Pose3D) -> Optional[np.ndarray]:
    """The world point seen at the centre of a box, using the box's robust depth.

    Args:
        box: the box in pixels.
        depth: ``(H, W)`` z-depth image in metres.
        intrinsics: the camera intrinsics.
        camera_pose: the optical frame in the world.

    Returns:
        ``(3,)`` world point (on the object's visible surface), or ``None`` without valid depth.
    """
    z = box_depth(depth, box)
    if z is None:
        return None
    u, v = box.center
    return camera_pose.transform(pixel_to_camera(u, v, z, intrinsics))


def box_bearing(box: Box, intrinsics: CameraIntrinsics) -> float:
    """Horizontal angle of the box centre off the optical axis, radians; positive is left."""
    u, _ = box.center
    return -math.atan2(u - intrinsics.cx, intrinsics.fx)


def depth_to_points(depth: np.ndarray, intrinsics: CameraIntrinsics, camera_pose: Pose3D,
                    stride: int = 4, max_range_m: float = 8.0) -> np.ndarray:
    """Back-projects a subsampled depth image into world points.

    Args:
        depth: ``(H, W)`` z-depth in metres.
        intrinsics: the camera's intrinsics.
        camera_pose: the optical frame in the world.
        stride: keep every ``stride``-th pixel in each direction.
        max_range_m: drop depths beyond this (and non-finite or non-positive ones).

    Returns:
        ``(N, 3)`` world points.
    """
    v, u = np.mgrid[0:depth.shape[0]:stride, 0:depth.shape[1]:stride]
    z = depth[v, u].astype(np.float64)
    valid = np.isfinite(z) & (z > 0.0) & (z < max_range_m)
    u, v, z = u[valid], v[valid], z[valid]
    cam = np.stack([(u - intrinsics.cx) * z / intrinsics.fx, (v - intrinsics.cy) * z / intrinsics.fy, z], axis=1)
    return cam @ camera_pose.rotation.T + camera_pose.position


def corridor_clearance(points: np.ndarray, x: float, y: float, yaw: float, half_width_m: float,
                       min_height_m: float = 0.05, max_height_m: float = 0.6) -> tuple[float, float]:
    """How far the robot can drive straight ahead, and which side is freer.

    Points between ``min_height_m`` and ``max_height_m`` above the floor are obstacles (the
    floor itself and things above the robot are not).

    Args:
        points: ``(N, 3)`` world points (e.g. from :func:`depth_to_points`).
        x: robot x in the world.
        y: robot y in the world.
        yaw: robot heading, radians.
        half_width_m: half the width of the corridor the robot sweeps.
        min_height_m: lowest obstacle height.
        max_height_m: highest obstacle height that matters.

    Returns:
        ``(clearance_m, side)``: the forward distance to the nearest obstacle in the corridor
        (``inf`` when clear), and +1 when the left side holds fewer nearby obstacle points than
        the right (turn left to get around), else -1.
    """
    if points.size == 0:
        return math.inf, 1.0
    h = points[:, 2]
    obstacle = points[(h > min_height_m) & (h < max_height_m)]
    if obstacle.size == 0:
        return math.inf, 1.0
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = obstacle[:, 0] - x, obstacle[:, 1] - y
    forward = c * dx + s * dy
    lateral = -s * dx + c * dy
    ahead = (forward > 0.0) & (np.abs(lateral) <= half_width_m)
    clearance = float(forward[ahead].min()) if np.any(ahead) else math.inf
    near = (forward > 0.0) & (forward < 2.0)
    left = int(np.count_nonzero(near & (lateral > 0.0)))
    right = int(np.count_nonzero(near & (lateral < 0.0)))
    return clearance, (1.0 if left <= right else -1.0)


def box_grounding(depth: np.ndarray, box: Box, intrinsics: CameraIntrinsics, camera_pose: Pose3D,
                  min_height_m: float = 0.04, min_object_fraction: float = 0.3, min_step_m: float = 0.15,
                  min_background_fraction: float = 0.3) -> tuple[bool, str]:
    """Whether depth shows an object standing in a box, rather than bare floor or wall.

    Why: a VLM can answer a confident box where nothing is (a hallucination). A real object
    in a box leaves two marks in the depth image: some of its points stand above the floor,
    and the background around it is farther away than the object itself.

    Args:
        depth: ``(H, W)`` z-depth in metres.
        box: the claimed box in pixels.
        intrinsics: camera intrinsics.
        camera_pose: the optical frame in the world (floor at z = 0).
        min_height_m: points above this count as "standing above the floor".
        min_object_fraction: share of the box's valid pixels that must stand above the floor.
        min_step_m: how much farther a background pixel must be than the box's median depth.
        min_background_fraction: share of each side strip beside the box that must be farther.

    Returns:
        ``(True, "")`` or ``(False, reason)``.
    """
    height, width = depth.shape[:2]
    x1, y1 = max(0, int(math.floor(box.x1))), max(0, int(math.floor(box.y1)))
    x2, y2 = min(width, int(math.ceil(box.x2))), min(height, int(math.ceil(box.y2)))
    if x2 - x1 < 2 or y2 - y1 < 2:
        return False, "box too small to check against depth"
    v, u = np.mgrid[y1:y2, x1:x2]
    z = depth[y1:y2, x1:x2].astype(np.float64)
    valid = np.isfinite(z) & (z > 0.0) & (z < 20.0)
    if valid.sum() < 4:
        return False, "no valid depth in the box"
    u, v, z = u[valid], v[valid], z[valid]
    cam = np.stack([(u - intrinsics.cx) * z / intrinsics.fx, (v - intrinsics.cy) * z / intrinsics.fy, z], axis=1)
    heights = (cam @ camera_pose.rotation.T + camera_pose.position)[:, 2]
    raised = heights > min_height_m
    if np.mean(raised) < min_object_fraction:
        return False, "depth shows only floor in the box"
    # The object is what stands above the floor; on its rows, the columns just left and right
    # of the box must show background farther away (a patch of wall or floor has none).
    inner = float(np.median(z[raised]))
    rows = np.unique(v[raised])
    pad = max(2, int(0.3 * (x2 - x1)))
    sides = []
    if x1 - pad >= 0:
        sides.append(depth[rows, x1 - pad:x1])
    if x2 + pad <= width:
        sides.append(depth[rows, x2:x2 + pad])
    for side in sides:
        side = side.astype(np.float64)
        side = side[~np.isnan(side)]
        if side.size and np.mean(side > inner + min_step_m) < min_background_fraction:
            return False, "depth shows no object standing out of its surroundings in the box"
    return True, ""


def near_any(point: Optional[Sequence[float]], points: Sequence[Sequence[float]], radius_m: float) -> bool:
    """Whether ``point`` lies within ``radius_m`` (planar) of any of ``points``."""
    if point is None:
        return False
    return any(math.hypot(point[0] - p[0], point[1] - p[1]) <= radius_m for p in points)
