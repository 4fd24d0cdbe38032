"""Geometry that turns a box in an image into a point in the world.

Why: memory, "close enough" checks and go-to-point all need to know *where* a detection is,
not just where it sits in the image. With a depth image, pinhole intrinsics and the camera
pose, the centre of a box back-projects to a world point. These are small pure functions so
they can be checked against the simulator's ground truth without a tree or a model.

Without depth (a monocular robot: ``Observation.has_depth`` is False) the ground plane
answers: an object stands on the floor, so the ray through its box's bottom-centre pixel
meets the floor (z = 0) where it stands, given the camera's height and pitch
(:func:`box_ground_point`); a known size (:data:`NOMINAL_HEIGHT_M`) checks and backs it up
(:func:`monocular_point` says which wins and why). :func:`box_to_world` and
:func:`box_grounding` take ``depth=None``, so every consumer serves both robots with one call.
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


def box_to_world(box: Box, depth: Optional[np.ndarray], intrinsics: CameraIntrinsics,
                 camera_pose: Pose3D, label: str = "") -> Optional[np.ndarray]:
    """The world point seen at the centre of a box, using the box's robust depth.

    Without depth (``depth=None``, a monocular robot) the point is :func:`monocular_point`'s.

    Args:
        box: the box in pixels.
        depth: ``(H, W)`` z-depth image in metres, or ``None`` for a robot without depth.
        intrinsics: the camera intrinsics.
        camera_pose: the optical frame in the world.
        label: the box's class (only the monocular estimate reads it: known sizes).

    Returns:
        ``(3,)`` world point (with depth: on the object's visible surface), or ``None`` without
        valid depth (or, monocular, without a ground point or known size that can be trusted).
    """
    if depth is None:
        return monocular_point(box, intrinsics, camera_pose, label)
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


def box_grounding(depth: Optional[np.ndarray], box: Box, intrinsics: CameraIntrinsics, camera_pose: Pose3D,
                  min_height_m: float = 0.04, min_object_fraction: float = 0.3, min_step_m: float = 0.15,
                  min_background_fraction: float = 0.3) -> tuple[bool, str]:
    """Whether depth shows an object standing in a box, rather than bare floor or wall.

    Why: a VLM can answer a confident box where nothing is (a hallucination). A real object
    in a box leaves two marks in the depth image: some of its points stand above the floor,
    and the background around it is farther away than the object itself.

    Without depth (``depth=None``) neither mark can be seen; :func:`monocular_grounding`
    still refuses a box no object on the floor could fill.

    Args:
        depth: ``(H, W)`` z-depth in metres, or ``None`` for a robot without depth.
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
    if depth is None:
        return monocular_grounding(box, intrinsics, camera_pose, min_height_m=min_height_m)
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


# ---------------------------------------------------------------------- monocular: the ground plane

#: Planar range (metres from the camera) beyond which a ground-plane point is not trusted: a
#: pixel's error grows with the range squared (at 8 m, 0.35 m up, one pixel of the sim's camera
#: is ~0.9 m), and depth is not trusted beyond it either (``perception.obstacles``).
GROUND_MAX_RANGE_M = 8.0
#: A box edge within this many pixels of the frame's edge is where the frame ends, not the object.
FRAME_EDGE_PX = 1.0
#: Nominal heights in metres of detector classes whose real size is standard enough to range
#: by, and where the simulator's objects agree with real ones. ``"sports ball"``: a size-5
#: football is 68-70 cm round (IFAB Laws of the Game, Law 2), 0.216-0.223 m across, and the
#: simulator's ball is 0.22 m (radius 0.11 m, ``sim.scenarios.schema.OBJECT_CLASSES``). COCO's
#: "sports ball" also holds tennis balls (0.067 m) and basketballs (0.24 m), which is why a known
#: size only checks and backs up the ground plane. Bottles, cups and suitcases vary too much
#: between real ones (a 0.5 l bottle is 0.2 m, a 1.5 l one 0.33 m) to range by, so are not here.
NOMINAL_HEIGHT_M: dict[str, float] = {"sports ball": 0.22}
#: When the known size puts the object nearer than this fraction of the ground-plane range, the
#: object is taken not to stand on the floor and the known size wins (see :func:`monocular_point`).
SIZE_NEARER_FRACTION = 0.7


def _pixel_ray(u: float, v: float, intrinsics: CameraIntrinsics, camera_pose: Pose3D) -> np.ndarray:
    """The world direction of pixel ``(u, v)``'s ray (not normalised: its optical z is 1)."""
    return camera_pose.rotation @ np.array([(u - intrinsics.cx) / intrinsics.fx,
                                            (v - intrinsics.cy) / intrinsics.fy, 1.0])


def _planar_range(point: np.ndarray, camera_pose: Pose3D) -> float:
    return math.hypot(float(point[0] - camera_pose.position[0]), float(point[1] - camera_pose.position[1]))


def _height_at(u: float, v: float, planar_m: float, intrinsics: CameraIntrinsics, camera_pose: Pose3D) -> float:
    """How high pixel ``(u, v)``'s ray is when ``planar_m`` from the camera (inf straight down)."""
    ray = _pixel_ray(u, v, intrinsics, camera_pose)
    across = math.hypot(float(ray[0]), float(ray[1]))
    return math.inf if across <= 1e-9 else float(camera_pose.position[2]) + planar_m / across * float(ray[2])


def ground_point(u: float, v: float, intrinsics: CameraIntrinsics, camera_pose: Pose3D,
                 max_range_m: float = GROUND_MAX_RANGE_M) -> Optional[np.ndarray]:
    """Where the ray through pixel ``(u, v)`` meets the floor (world z = 0).

    Args:
        u, v: the pixel (column, row).
        intrinsics: camera intrinsics.
        camera_pose: the optical frame in the world (its z: the camera's height above the floor).
        max_range_m: farther points (planar, from the camera) are refused.

    Returns:
        ``(3,)`` world point with z = 0, or ``None`` when the camera is not above the floor,
        the ray points at or above the horizon, or the point lies beyond ``max_range_m``.
    """
    position = np.asarray(camera_pose.position, dtype=float)
    height = float(position[2])
    if not (math.isfinite(height) and height > 0.0 and math.isfinite(u) and math.isfinite(v)):
        return None
    ray = _pixel_ray(u, v, intrinsics, camera_pose)
    down = -float(ray[2])
    if not (down > 1e-9):  # at or above the horizon (or NaN): the ray never meets the floor
        return None
    point = position + (height / down) * ray
    if not np.all(np.isfinite(point)) or _planar_range(point, camera_pose) > max_range_m:
        return None
    point[2] = 0.0
    return point


def box_ground_point(box: Box, intrinsics: CameraIntrinsics, camera_pose: Pose3D,
                     max_range_m: float = GROUND_MAX_RANGE_M, bound_cut_off: bool = False) -> Optional[np.ndarray]:
    """The world point of an object standing on the floor, from its box's bottom edge.

    The ray through the bottom-centre pixel ``((x1 + x2) / 2, y2)`` meets the floor where the
    object stands (:func:`ground_point`); the point's height is where the ray through the
    box's centre passes above that spot, so it is comparable with :func:`box_to_world`'s
    point with depth. On an object with a flat base (a bottle, a suitcase) that spot is the
    near edge of its base, on the visible surface as with depth; on a ball it is the point
    under its centre, one radius farther than the surface depth sees (the silhouette's lowest
    ray grazes the ball ``r * tan(angle / 2)`` before its contact point).

    A box cut off by the frame's bottom edge has its foot out of view, nearer than the floor
    the frame's bottom row sees: its point is refused or, with ``bound_cut_off``, is that
    bound (the object stands no farther, so "close enough" is never judged too soon).

    Returns:
        ``(3,)`` world point, or ``None``: a non-finite box, a box cut off at the bottom
        (without ``bound_cut_off``), or no ground point.
    """
    if not all(math.isfinite(c) for c in (box.x1, box.y1, box.x2, box.y2)) or box.y2 <= box.y1:
        return None
    bottom = box.y2
    if bottom > intrinsics.height - FRAME_EDGE_PX:
        if not bound_cut_off:
            return None
        bottom = float(intrinsics.height)
    u = 0.5 * (box.x1 + box.x2)
    foot = ground_point(u, bottom, intrinsics, camera_pose, max_range_m)
    if foot is not None:
        height = _height_at(u, 0.5 * (box.y1 + box.y2), _planar_range(foot, camera_pose), intrinsics, camera_pose)
        foot[2] = max(0.0, height) if math.isfinite(height) else 0.0
    return foot


def known_size_depth(box: Box, intrinsics: CameraIntrinsics, height_m: float) -> Optional[float]:
    """The z-depth of an object of known height from its box's height: ``fy * height_m / h``.

    Returns:
        Metres along the optical axis, or ``None`` for a box cut off by the frame's top or bottom
        edge (its height is then not the object's) or of no height.
    """
    if not all(math.isfinite(c) for c in (box.y1, box.y2)) or not (height_m > 0.0):
        return None
    if box.y1 < FRAME_EDGE_PX or box.y2 > intrinsics.height - FRAME_EDGE_PX or box.height < 1.0:
        return None
    return intrinsics.fy * height_m / box.height


def monocular_point(box: Box, intrinsics: CameraIntrinsics, camera_pose: Pose3D, label: str = "",
                    max_range_m: float = GROUND_MAX_RANGE_M) -> Optional[np.ndarray]:
    """A box's world point without depth: the ground plane, checked by a known size.

    Which wins: the ground plane (:func:`box_ground_point`). It needs only what a robot knows
    of itself (the camera's height and pitch, from its mount or ``/tf``) and a flat floor, and
    no guess about the object: a detector's "sports ball" may be a tennis ball or a football,
    3.5 times apart in size, and a range from a nominal size is off by as much. The known size
    (:data:`NOMINAL_HEIGHT_M`) takes over when the ground plane has no answer (the bottom edge
    above the horizon or beyond ``max_range_m``), and when it puts the object nearer than
    :data:`SIZE_NEARER_FRACTION` of the ground range: that is what an object standing off the
    floor (on a table, a step) looks like, its bottom edge's ray meeting the floor behind it;
    nearer is the safe side (the robot stops short and looks again). A box cut off by the
    frame's bottom (an object close in front) gets the ground plane's bound (it stands no
    farther); its height is cut off too, so a known size has nothing to add.

    Args:
        box, intrinsics, camera_pose: the box in pixels, the camera.
        label: the box's class; only classes in :data:`NOMINAL_HEIGHT_M` have a known size.
        max_range_m: farther points are refused, whichever way they were found.

    Returns:
        ``(3,)`` world point, or ``None`` when neither estimate can be trusted.
    """
    ground = box_ground_point(box, intrinsics, camera_pose, max_range_m, bound_cut_off=True)
    sized = None
    height_m = NOMINAL_HEIGHT_M.get(label)
    z = None if height_m is None else known_size_depth(box, intrinsics, height_m)
    if z is not None and math.isfinite(box.x1) and math.isfinite(box.x2):
        sized = camera_pose.transform(pixel_to_camera(*box.center, z, intrinsics))
        sized = sized if _planar_range(sized, camera_pose) <= max_range_m else None
    if ground is None:
        return sized
    nearer = SIZE_NEARER_FRACTION * _planar_range(ground, camera_pose)
    if sized is not None and _planar_range(sized, camera_pose) < nearer:
        return sized
    return ground


def monocular_grounding(box: Box, intrinsics: CameraIntrinsics, camera_pose: Pose3D, min_height_m: float = 0.04,
                        max_height_m: float = 2.5, max_range_m: float = GROUND_MAX_RANGE_M) -> tuple[bool, str]:
    """Whether an object standing on the floor could fill a box, judged without depth.

    Why: without depth nothing shows that an object stands in a VLM's box (see
    :func:`box_grounding`), but geometry still refuses boxes no object on the floor could fill:
    a bottom edge at or above the horizon or beyond ``max_range_m``, a camera below the floor,
    or a box that would make the object flatter than ``min_height_m`` or taller than
    ``max_height_m`` at the range its bottom edge gives. A box cut off by the frame's bottom
    edge passes: an object close in front fills such a box (its foot is out of view, so there
    is nothing to check it against); the close-up verification asks about exactly these.

    Returns:
        ``(True, "")`` or ``(False, reason)``.
    """
    if not all(math.isfinite(c) for c in (box.x1, box.y1, box.x2, box.y2)) or box.width < 2 or box.height < 2:
        return False, "box too small to check against the ground plane"
    if box.y2 > intrinsics.height - FRAME_EDGE_PX:
        return True, ""
    foot = box_ground_point(box, intrinsics, camera_pose, max_range_m)
    if foot is None:
        return False, f"the box's bottom edge meets no floor within {max_range_m:g} m (no depth)"
    height = _height_at(0.5 * (box.x1 + box.x2), box.y1, _planar_range(foot, camera_pose), intrinsics, camera_pose)
    if height < min_height_m:
        return False, "the box stands no higher than the floor (no depth)"
    if height > max_height_m:
        return False, f"an object filling the box would stand {height:.1f} m tall (no depth)"
    return True, ""
