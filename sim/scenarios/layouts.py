"""World layouts beyond a goal in the open: behind a crate, against a wall behind a crate, behind two
crates, in a corner, and in the far room of a two-room arena (SIMULATION).

Why: a search that visits a fixed ring of vantage points finds a goal in the open and misses one
that only a pose round a crate, along a wall or through a doorway can see. Each layout here
places the robot, the goal and the crates that make it hard; the generator
(:mod:`sim.scenarios.generated`) adds the distractors and further crates and checks the whole
world (reachable, the goal visible from some reachable pose, hidden from the start where that is
the layout's point) and redraws when a check fails, so a layout only has to be right most of
the time, and every world that comes out is fair.

Every function draws from the generator's seeded stream only, in a fixed order, so a world is
still a function of its seed and knobs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from sim.scenarios.world_geometry import NEAR_WALL_M, START_CLEARANCE_M, Point, hidden_from

#: Height of a crate (above the 0.35 m camera: a crate blocks sight at every height).
CRATE_HEIGHT_M = 0.9
#: Height of the interior wall of a two-room arena: the arena walls' own (1.2 m), in their colour.
ROOM_WALL_HEIGHT_M = 1.2
ROOM_WALL_COLOR = [0.78, 0.76, 0.72]
#: Thickness of the interior wall and width of its one doorway (metres). A doorway of 1.0 m
#: leaves 0.36 m of play for the 0.64 m disc the reachability check drives.
ROOM_WALL_THICKNESS_M = (0.15, 0.2)
DOORWAY_M = (1.0, 1.4)
#: Gap left between the interior wall and the arena walls: crates must stay 5 cm clear of a wall.
ROOM_WALL_END_GAP_M = 0.06
#: Distances from the goal's centre to the two walls of its corner.
CORNER_WALL_M = (0.4, 0.7)
#: The least distance from the start to a goal in a corner.
CORNER_START_M = 3.0
#: Goal positions tried in the far room before the draw is left to the checks (most miss the doorway).
ROOM_GOAL_TRIES = 20
#: Layouts whose point is that the goal cannot be seen from the start.
HIDDEN_LAYOUTS = ("behind_crate", "against_wall", "behind_two_crates", "two_room")
#: Layouts whose goal is not placed at a ``goal_distance`` from the start (the rooms decide).
DISTANCE_FREE_LAYOUTS = ("two_room",)


@dataclass
class Placement:
    """What a layout placed: the robot's start, the goal's centre and the crates that shape the world.

    Args:
        robot: the start pose mapping (``x``, ``y``, ``yaw_deg``).
        goal: the goal's centre (where the goal stands if the world has one).
        obstacles: scenario obstacle mappings.
        keep_clear: ``(point, radius)`` circles further crates and distractors leave free (a doorway).
    """

    robot: dict
    goal: Point
    obstacles: list[dict]
    keep_clear: list[tuple[Point, float]] = field(default_factory=list)


def _u(rng: np.random.Generator, bounds: Sequence[float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1])) if bounds[1] > bounds[0] else float(bounds[0])


def _start_anywhere(rng: np.random.Generator, hx: float, hy: float) -> dict:
    return {"x": float(rng.uniform(-hx + START_CLEARANCE_M, hx - START_CLEARANCE_M)),
            "y": float(rng.uniform(-hy + START_CLEARANCE_M, hy - START_CLEARANCE_M)),
            "yaw_deg": float(rng.uniform(-180.0, 180.0))}


def _crate(name: str, centre: Point, along_deg: float, depth: float, width: float) -> dict:
    """A crate whose ``depth`` side lies along the direction ``along_deg`` and ``width`` side across it."""
    return {"name": name, "x": centre[0], "y": centre[1], "yaw_deg": along_deg,
            "size": [depth, width, CRATE_HEIGHT_M]}


def _shield(rng: np.random.Generator, goal: Point, towards: Point, goal_radius: float, name: str) -> tuple[dict, float]:
    """One crate across the line from ``goal`` to ``towards``, close to the goal (0.2-0.4 m gap).

    Returns:
        The crate and the distance of its centre from the goal.
    """
    angle = math.atan2(towards[1] - goal[1], towards[0] - goal[0])
    depth, width = _u(rng, (0.4, 0.6)), _u(rng, (1.0, 1.4))
    c = goal_radius + 0.15 + _u(rng, (0.2, 0.4)) + 0.5 * depth
    centre = (goal[0] + c * math.cos(angle), goal[1] + c * math.sin(angle))
    return _crate(name, centre, math.degrees(angle), depth, width), c


def _from_start(rng: np.random.Generator, hx: float, hy: float, goal_distance: Sequence[float]) -> tuple[dict, Point]:
    robot = _start_anywhere(rng, hx, hy)
    d, bearing = _u(rng, goal_distance), float(rng.uniform(-math.pi, math.pi))
    return robot, (robot["x"] + d * math.cos(bearing), robot["y"] + d * math.sin(bearing))


def behind_crate(rng: np.random.Generator, hx: float, hy: float, goal_radius: float,
                 goal_distance: Sequence[float]) -> Placement:
    """The goal at a drawn distance from the start, a crate across the line between them close to
    the goal: hidden from the start, in sight once the robot goes round the crate."""
    robot, goal = _from_start(rng, hx, hy, goal_distance)
    crate, _ = _shield(rng, goal, (robot["x"], robot["y"]), goal_radius, "crate0")
    return Placement(robot, goal, [crate])


def against_wall(rng: np.random.Generator, hx: float, hy: float, goal_radius: float,
                 goal_distance: Sequence[float]) -> Placement:
    """The goal 0.3-0.5 m from a wall (as ``near_wall``), the start at a drawn distance out in the
    room (within 60 degrees of the wall's normal) and a crate across the line close to the goal:
    the issue's "red ball against a wall behind a crate"."""
    wall = int(rng.integers(4))
    offset, along = _u(rng, NEAR_WALL_M) + goal_radius, float(rng.uniform(-0.8, 0.8))
    goal = [(hx - offset, along * hy), (-hx + offset, along * hy),
            (along * hx, hy - offset), (along * hx, -hy + offset)][wall]
    normal = [math.pi, 0.0, -0.5 * math.pi, 0.5 * math.pi][wall]
    angle = normal + math.radians(float(rng.uniform(-60.0, 60.0)))
    d = _u(rng, goal_distance)
    robot = {"x": goal[0] + d * math.cos(angle), "y": goal[1] + d * math.sin(angle),
             "yaw_deg": float(rng.uniform(-180.0, 180.0))}
    crate, _ = _shield(rng, goal, (robot["x"], robot["y"]), goal_radius, "crate0")
    return Placement(robot, goal, [crate])


def behind_two_crates(rng: np.random.Generator, hx: float, hy: float, goal_radius: float,
                      goal_distance: Sequence[float]) -> Placement:
    """Two crates between the start and the goal: side by side (a barrier 1.6-2.4 m wide) or in an
    L (one across the line, one along it on one side, reaching past the goal), so the goal is
    hidden from the start and from most of the room. The crates overlap by 5 cm: no slit to see
    through."""
    robot, goal = _from_start(rng, hx, hy, goal_distance)
    angle = math.atan2(robot["y"] - goal[1], robot["x"] - goal[0])
    u, v = (math.cos(angle), math.sin(angle)), (-math.sin(angle), math.cos(angle))

    def at(a: float, b: float) -> Point:
        return goal[0] + a * u[0] + b * v[0], goal[1] + a * u[1] + b * v[1]

    depth = _u(rng, (0.4, 0.6))
    c = goal_radius + 0.15 + _u(rng, (0.2, 0.4)) + 0.5 * depth
    deg = math.degrees(angle)
    if rng.random() < 0.5:  # side by side, the seam off the line of sight
        w1, w2 = _u(rng, (0.8, 1.2)), _u(rng, (0.8, 1.2))
        seam = float(rng.uniform(0.2, w1 - 0.2)) * (1 if rng.random() < 0.5 else -1)
        side = 1.0 if seam > 0 else -1.0
        first = _crate("crate0", at(c, seam - side * 0.5 * w1), deg, depth, w1)
        second = _crate("crate1", at(c, seam + side * (0.5 * w2 - 0.05)), deg, depth, w2)
    else:  # an L: across the line, then along it on one side
        wa, length, thick = _u(rng, (1.2, 1.6)), _u(rng, (1.2, 1.8)), _u(rng, (0.4, 0.6))
        side = 1.0 if rng.random() < 0.5 else -1.0
        first = _crate("crate0", at(c, 0.0), deg, depth, wa)
        second = _crate("crate1", at(c + 0.5 * depth - 0.5 * length, side * (0.5 * wa + 0.5 * thick - 0.05)),
                        deg, length, thick)
    return Placement(robot, goal, [first, second])


def corner(rng: np.random.Generator, hx: float, hy: float, goal_radius: float,
           goal_distance: Sequence[float]) -> Placement:
    """The goal in a corner (0.4-0.7 m from each of its two walls), the start at a drawn distance
    out in the room (at least :data:`CORNER_START_M`, the checks see to it), and with even odds a
    crate in front of the corner, 1.0-1.5 m out on the line to the start."""
    sx, sy = (1.0 if rng.random() < 0.5 else -1.0), (1.0 if rng.random() < 0.5 else -1.0)
    goal = (sx * (hx - _u(rng, CORNER_WALL_M)), sy * (hy - _u(rng, CORNER_WALL_M)))
    phi = math.radians(float(rng.uniform(15.0, 75.0)))
    angle = math.atan2(-sy * math.sin(phi), -sx * math.cos(phi))
    d = _u(rng, goal_distance)
    robot = {"x": goal[0] + d * math.cos(angle), "y": goal[1] + d * math.sin(angle),
             "yaw_deg": float(rng.uniform(-180.0, 180.0))}
    obstacles = []
    if rng.random() < 0.5:
        depth, width = _u(rng, (0.4, 0.6)), _u(rng, (0.8, 1.2))
        c = _u(rng, (1.0, 1.5)) + 0.5 * depth
        obstacles.append(_crate("crate0", (goal[0] + c * math.cos(angle), goal[1] + c * math.sin(angle)),
                                math.degrees(angle), depth, width))
    return Placement(robot, goal, obstacles)


def two_room(rng: np.random.Generator, hx: float, hy: float, goal_radius: float,
             goal_distance: Sequence[float]) -> Placement:
    """The arena split in two rooms by an interior wall (two long crates, 0.15-0.2 m thick, as tall
    as the arena walls) with one doorway 1.0-1.4 m wide; the robot starts in one room, the goal
    stands in the other, out of the doorway's line from the start. ``goal_distance`` does not
    apply: the rooms decide where the goal can be."""
    across_x = bool(rng.random() < 0.5)  # True: the wall runs along y at x = split
    half_split, half_span = (hx, hy) if across_x else (hy, hx)
    split = float(rng.uniform(-0.15, 0.15)) * 2 * half_split
    thick, door = _u(rng, ROOM_WALL_THICKNESS_M), _u(rng, DOORWAY_M)
    end = half_span - ROOM_WALL_END_GAP_M
    door_at = float(rng.uniform(-end + 0.5 + 0.5 * door, end - 0.5 - 0.5 * door))

    def point(s: float, a: float) -> Point:
        """World point at ``s`` across the wall's line and ``a`` along it."""
        return (s, a) if across_x else (a, s)

    obstacles = []
    for i, (lo, hi) in enumerate(((-end, door_at - 0.5 * door), (door_at + 0.5 * door, end))):
        sizes = [thick, hi - lo] if across_x else [hi - lo, thick]
        x, y = point(split, 0.5 * (lo + hi))
        obstacles.append({"name": f"room_wall{i}", "x": x, "y": y, "yaw_deg": 0.0,
                          "size": [*sizes, ROOM_WALL_HEIGHT_M], "color": list(ROOM_WALL_COLOR)})
    side = 1.0 if rng.random() < 0.5 else -1.0

    def in_room(sign: float, margin: float) -> Point:
        near, far = split + sign * (0.5 * thick + margin), sign * (half_split - margin)
        lo, hi = min(near, far), max(near, far)
        return point(float(rng.uniform(lo, hi)), float(rng.uniform(-half_span + margin, half_span - margin)))

    rx, ry = in_room(side, START_CLEARANCE_M)
    robot = {"x": rx, "y": ry, "yaw_deg": float(rng.uniform(-180.0, 180.0))}
    goal = in_room(-side, goal_radius + 0.3)
    for _ in range(ROOM_GOAL_TRIES - 1):
        if hidden_from((rx, ry), goal, goal_radius, obstacles):
            break
        goal = in_room(-side, goal_radius + 0.3)
    return Placement(robot, goal, obstacles, keep_clear=[(point(split, door_at), 0.5 * door + 0.8)])


Layout = Callable[[np.random.Generator, float, float, float, Sequence[float]], Placement]
#: The layouts by name ("open", the goal in the open, is the generator's own draw).
LAYOUTS: dict[str, Layout] = {"behind_crate": behind_crate, "against_wall": against_wall,
                              "behind_two_crates": behind_two_crates, "corner": corner, "two_room": two_room}
