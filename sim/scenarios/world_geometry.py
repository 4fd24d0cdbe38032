"""Planar geometry of a generated world: footprints, where a robot-sized disc can drive, and what
it can see (SIMULATION).

Why: a generated world is only fair when the robot can get to the goal *and* see it on the way.
Both questions are answered on the same 5 cm grid of the arena, and both are pure functions of
the scenario mapping, so a test can ask them of a world built by hand as well as of a drawn one.
Sight is 2-D: every crate (and the interior walls, which are crates) is 0.9 m tall or more,
above the 0.35 m camera, so a line of sight that crosses a crate's footprint is blocked at any
height, and one that crosses none is clear (objects are smaller than the camera's view over them).
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np
from scipy import ndimage

from sim.scenarios import OBJECT_CLASSES

#: Radius of the disc that must fit along the way to the goal: the 0.5 x 0.3 m base's
#: half-diagonal (0.29 m) plus a small margin for the controller's wobble.
ROBOT_CLEARANCE_M = 0.32
#: Grid step of the reachability and sight checks.
GRID_M = 0.05
#: Closest the robot may start to a wall or crate.
START_CLEARANCE_M = 0.6
#: Distance from a wall to a goal placed "near a wall" (centre to wall).
NEAR_WALL_M = (0.3, 0.5)
#: Farthest a pose may be from the goal and still count as seeing it. At 3 m a full-size ball
#: (0.22 m) spans about 15 px of the 320 x 240 camera (focal length 208 px), a half-size one
#: about 8 px, near the smallest box the shipped detector finds reliably; a goal seen only from
#: farther away is a goal the robot may never notice.
SIGHT_M = 3.0

Point = tuple[float, float]


def object_radius(cls: str, size: float = 1.0) -> float:
    """Planar radius of an object of class ``cls`` at scale ``size`` (its footprint's circumcircle)."""
    dims = OBJECT_CLASSES[cls]["size"]
    if OBJECT_CLASSES[cls]["shape"] == "box":
        return size * math.hypot(dims[0], dims[1])
    return size * dims[0]


def crate_distance(x: float, y: float, crate: dict) -> float:
    """Planar distance from a point to a crate's footprint (0 inside it).

    Args:
        x, y: the point (world metres).
        crate: a scenario obstacle mapping (``x``, ``y``, ``size`` full extents, ``yaw_deg``).
    """
    yaw = math.radians(crate.get("yaw_deg", 0.0))
    dx, dy = x - crate["x"], y - crate["y"]
    lx = math.cos(yaw) * dx + math.sin(yaw) * dy
    ly = -math.sin(yaw) * dx + math.cos(yaw) * dy
    ox = max(abs(lx) - 0.5 * crate["size"][0], 0.0)
    oy = max(abs(ly) - 0.5 * crate["size"][1], 0.0)
    return math.hypot(ox, oy)


def free_mask(world: dict, clearance: float, skip: Optional[str] = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cells a disc of radius ``clearance`` may stand on: clear of walls, crates and objects.

    Args:
        world: a scenario mapping.
        clearance: the disc's radius.
        skip: an object that is no obstacle (the goal, to itself).

    Returns:
        ``(free, gx, gy)``: the boolean grid and the x and y of each cell's centre.
    """
    width, depth = world["arena"]["width"], world["arena"]["depth"]
    xs = np.arange(-0.5 * width + GRID_M / 2, 0.5 * width, GRID_M)
    ys = np.arange(-0.5 * depth + GRID_M / 2, 0.5 * depth, GRID_M)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    free = (np.abs(gx) <= 0.5 * width - clearance) & (np.abs(gy) <= 0.5 * depth - clearance)
    for crate in world.get("obstacles", []):
        yaw = math.radians(crate.get("yaw_deg", 0.0))
        dx, dy = gx - crate["x"], gy - crate["y"]
        lx = math.cos(yaw) * dx + math.sin(yaw) * dy
        ly = -math.sin(yaw) * dx + math.cos(yaw) * dy
        ox = np.maximum(np.abs(lx) - 0.5 * crate["size"][0], 0.0)
        oy = np.maximum(np.abs(ly) - 0.5 * crate["size"][1], 0.0)
        free &= np.hypot(ox, oy) > clearance
    for obj in world.get("objects", []):
        if obj["name"] == skip:
            continue
        radius = object_radius(obj["class"], obj.get("size", 1.0))
        free &= np.hypot(gx - obj["x"], gy - obj["y"]) > clearance + radius
    return free, gx, gy


#: Cells a robot-sized disc reaches from the start, with the x and y of every cell's centre.
Grid = tuple[np.ndarray, np.ndarray, np.ndarray]


def reach_grid(world: dict, clearance: float = ROBOT_CLEARANCE_M) -> Grid:
    """The cells a disc of radius ``clearance`` can drive to from the robot's start.

    The goal object is no obstacle to itself. The start's 4-connected component of the free
    cells (one labelling pass: a few milliseconds on a 12 m arena, where a flood fill by
    repeated dilation took one numpy step per cell of the longest way round).

    Args:
        world: a scenario mapping (as :func:`sim.scenarios.scenario_from_dict` reads it).
        clearance: the disc's radius.

    Returns:
        ``(reach, gx, gy)``: the boolean grid (all false when the start itself is not free)
        and the x and y of each cell's centre.
    """
    free, gx, gy = free_mask(world, clearance, skip=world.get("goal"))
    robot = world["robot"]
    start = int(np.argmin(np.abs(gx[:, 0] - robot["x"]))), int(np.argmin(np.abs(gy[0, :] - robot["y"])))
    if not free[start]:
        return np.zeros_like(free), gx, gy
    labels, _ = ndimage.label(free)  # the default structure is the 4-neighbour cross
    return labels == labels[start], gx, gy


def reachable(world: dict, target: Point, within_m: float, clearance: float = ROBOT_CLEARANCE_M,
              grid: Optional[Grid] = None) -> bool:
    """Whether a disc of radius ``clearance`` can drive from the robot's start to within
    ``within_m`` of ``target`` without touching a wall, a crate or another object.

    Args:
        world: a scenario mapping (as :func:`sim.scenarios.scenario_from_dict` reads it).
        target: the point to reach (the goal object is not an obstacle to itself).
        within_m: how close counts.
        clearance: the disc's radius.
        grid: :func:`reach_grid` of the world and clearance, where the caller has it already.
    """
    reach, gx, gy = grid if grid is not None else reach_grid(world, clearance)
    return bool((reach & (np.hypot(gx - target[0], gy - target[1]) <= within_m)).any())


def sight_clear(px: np.ndarray, py: np.ndarray, target: Point, crates: Sequence[dict]) -> np.ndarray:
    """Which points have a straight planar line of sight to ``target`` that crosses no crate footprint.

    A slab test per crate in the crate's own frame: the segment from a point to the target
    meets the rectangle when the parameter intervals where it lies inside both slabs overlap
    within [0, 1].

    Args:
        px, py: the points' coordinates (arrays of one shape).
        target: the point looked at.
        crates: scenario obstacle mappings.

    Returns:
        A boolean array of the points' shape.
    """
    px, py = np.asarray(px, float), np.asarray(py, float)
    clear = np.ones(px.shape, bool)
    for crate in crates:
        yaw = math.radians(crate.get("yaw_deg", 0.0))
        c, s = math.cos(yaw), math.sin(yaw)
        lo_t, hi_t = np.zeros(px.shape), np.ones(px.shape)
        inside = np.ones(px.shape, bool)
        for axis, half in ((0, 0.5 * crate["size"][0]), (1, 0.5 * crate["size"][1])):
            ux, uy = (c, s) if axis == 0 else (-s, c)
            p = ux * (px - crate["x"]) + uy * (py - crate["y"])
            q = ux * (target[0] - crate["x"]) + uy * (target[1] - crate["y"])
            d = q - p
            flat = np.abs(d) < 1e-12
            with np.errstate(divide="ignore", invalid="ignore"):
                t1, t2 = (-half - p) / d, (half - p) / d
            inside &= ~flat | (np.abs(p) <= half)
            lo_t = np.where(flat, lo_t, np.maximum(lo_t, np.minimum(t1, t2)))
            hi_t = np.where(flat, hi_t, np.minimum(hi_t, np.maximum(t1, t2)))
        clear &= ~(inside & (lo_t <= hi_t))
    return clear


def hidden_from(viewer: Point, target: Point, target_radius: float, crates: Sequence[dict],
                viewer_radius: float = 0.3) -> bool:
    """Whether ``target`` is wholly hidden from a robot turning on the spot at ``viewer``.

    Stricter than its centre being out of sight: the camera sits 0.26 m ahead of the base's
    centre and sweeps a circle as the robot turns, and a ball whose centre is hidden may still
    show an edge. So every line from the centre and eight points of a ``viewer_radius`` circle
    to the target's centre and its two sides must cross a crate.
    """
    angles = np.linspace(0.0, 2 * math.pi, 8, endpoint=False)
    vx = np.concatenate([[viewer[0]], viewer[0] + viewer_radius * np.cos(angles)])
    vy = np.concatenate([[viewer[1]], viewer[1] + viewer_radius * np.sin(angles)])
    dx, dy = target[0] - viewer[0], target[1] - viewer[1]
    norm = math.hypot(dx, dy) or 1.0
    nx, ny = -dy / norm * target_radius, dx / norm * target_radius
    for tx, ty in ((target[0], target[1]), (target[0] + nx, target[1] + ny), (target[0] - nx, target[1] - ny)):
        if sight_clear(vx, vy, (tx, ty), crates).any():
            return False
    return True


def goal_visible(world: dict, sight_m: float = SIGHT_M, clearance: float = ROBOT_CLEARANCE_M,
                 grid: Optional[Grid] = None) -> bool:
    """Whether the goal can be seen from some pose the robot can drive to.

    Some grid cell that a disc of radius ``clearance`` reaches from the start (the reachability
    grid of :func:`reachable`) lies within ``sight_m`` of the goal's centre with a straight line
    of sight to it that crosses no crate footprint. A world without a goal passes.

    Args:
        world: a scenario mapping.
        sight_m: the farthest a pose may be and still count as seeing the goal (:data:`SIGHT_M`).
        clearance: the disc's radius.
        grid: :func:`reach_grid` of the world and clearance, where the caller has it already.
    """
    goal_name = world.get("goal")
    if goal_name is None:
        return True
    goal = next(o for o in world.get("objects", []) if o["name"] == goal_name)
    reach, gx, gy = grid if grid is not None else reach_grid(world, clearance)
    near = reach & (np.hypot(gx - goal["x"], gy - goal["y"]) <= sight_m)
    # Only the reachable cells within sight distance are tested: ~11,000 at most at 3 m.
    return bool(sight_clear(gx[near], gy[near], (goal["x"], goal["y"]), world.get("obstacles", [])).any())
