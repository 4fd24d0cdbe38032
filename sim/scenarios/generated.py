"""Generated worlds: "find the <colour> <thing>" layouts drawn from a seed and a few knobs (SIMULATION).

Why: nine hand-placed scenarios cannot tell whether a goal radius, a stop distance or a
vote count holds in general; they only tell that it holds there. A generator that draws
hundreds of layouts, each reproducible from its seed, turns a constant into a success
rate with an error bar. A generated world is only worth something if it is fair, so each is
valid by construction: the goal never stands inside a crate or touches a wall or another
object, the robot starts clear, a robot-sized disc can drive from the start to within the
success radius of the goal on a 5 cm occupancy grid, and from some cell it reaches the goal is
in sight (:func:`sim.scenarios.world_geometry.goal_visible`). The ``layout`` knob picks where the
goal stands: in the open (the default), or one of :data:`sim.scenarios.layouts.LAYOUTS`, where
a crate, two crates, a corner or a wall with a doorway hide it. A draw that fails any check is
thrown away and the next draw of the same seeded stream is taken, so the world is still a
function of its seed and knobs alone.

The random stream is ``numpy.random.SeedSequence([GENERATOR_STREAM, seed])``: a stream of
its own, unrelated to ``seeded_colour_scenario`` (``10_000 + seed``) and to the robot, detector
and VLM seeds of an episode, so no generated world repeats a layout a constant was tuned on.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass
from typing import Any, Optional, Sequence

import numpy as np

from sim.scenario_file import quote
from sim.scenarios import (COLORS, OBJECT_CLASSES, OBJECT_SCALE_MAX, SUCCESS_RADIUS_MAX_M, TIME_LIMIT_MAX_S,
                           ScenarioError)
from sim.scenarios.layouts import CORNER_START_M, DISTANCE_FREE_LAYOUTS, HIDDEN_LAYOUTS, LAYOUTS, Placement
# The geometry lived here first; callers import it from this module too.
from sim.scenarios.world_geometry import (GRID_M, NEAR_WALL_M, ROBOT_CLEARANCE_M, SIGHT_M,  # noqa: F401
                                          START_CLEARANCE_M, crate_distance, goal_visible, hidden_from,
                                          object_radius, reach_grid, reachable)

#: Entropy word of the generator's seed stream (keeps it apart from every other seeded stream).
GENERATOR_STREAM = 0x7EE_4D
#: Distractor kinds the generator knows, mapped to the scene's object classes.
KINDS: dict[str, str] = {"ball": "sports ball", "bottle": "bottle", "cup": "cup", "suitcase": "suitcase"}
#: The word the query uses for each class ("find the red ball").
NOUNS: dict[str, str] = {"sports ball": "ball", "bottle": "bottle", "cup": "cup", "suitcase": "suitcase"}
#: Draws tried before the knobs are declared impossible.
MAX_ATTEMPTS = 60

#: Closed ranges of the knobs (``goal_size`` excludes 0). They keep a world's cost bounded: the
#: reachability grid of a 40 m arena is 800 x 800 cells, and each object and crate is a pass
#: over it, so the largest knobs cost seconds per world, where ``arena: [1e9, 1e9]`` asked for
#: a grid of 149 GiB and ``distractors: [1e9, 1e9]`` for a billion objects.
KNOB_RANGES: dict[str, tuple[float, float]] = {
    "arena": (3.0, 40.0),
    "distractors": (0, 40),
    "obstacles": (0, 20),
    "goal_distance": (0.0, 60.0),  # beyond the diagonal of the largest arena
    "goal_size": (0.0, OBJECT_SCALE_MAX),
    "success_radius_m": (0.0, SUCCESS_RADIUS_MAX_M),
    "time_limit_s": (0.0, TIME_LIMIT_MAX_S),
}
#: Most names in ``distractor_kinds`` (repeats weigh the draw) and in ``colours``.
MAX_LISTED = 50

Range = tuple[float, float]


def _is_number(value: Any) -> bool:
    """A real number (numpy's too), not a boolean (``True`` is 1 to Python, never a size)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _finite(value: Any) -> bool:
    """A finite number (an integer too large for a float is not: 10**400 is no size)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _is_pair(value: Any, whole: bool = False) -> bool:
    """A ``(lo, hi)`` of numbers (whole numbers with ``whole``)."""
    return (isinstance(value, (tuple, list)) and len(value) == 2 and all(_is_number(v) for v in value)
            and (not whole or all(float(v).is_integer() for v in value if _finite(v))))


class WorldError(ScenarioError):
    """Knobs no valid world can be drawn from (e.g. a goal 9 m away in a 5 m arena)."""


@dataclass(frozen=True)
class WorldKnobs:
    """What a generated world may look like; a range ``(lo, hi)`` is drawn uniformly.

    Args:
        arena: side lengths of the arena in metres (width and depth drawn separately).
        distractors: how many distractor objects (integers, inclusive).
        distractor_kinds: kinds drawn for distractors (keys of :data:`KINDS`).
        colours: colours the goal and the distractor balls take (names in ``sim.scenarios.COLORS``).
        obstacles: how many crates (integers, inclusive), the occluding one included.
        goal_distance: metres from the robot's start to the goal.
        goal: probability that the world holds the goal (``1.0``: always; ``0.0``: never,
            the query then names a colour no object of the goal's class has).
        goal_class: the goal's object class.
        goal_size: scale factor of the goal's default size (below 1: small, seen late).
        occluded: probability that a crate stands between the start and the goal.
        near_wall: probability that the goal stands by a wall (0.3-0.5 m from it).
        layout: where the goal stands: ``"open"`` (drawn as above) or a name in
            :data:`sim.scenarios.layouts.LAYOUTS`, which places the goal and its crates itself
            (``occluded`` and ``near_wall`` then stay 0; ``obstacles`` counts further crates).
        success_radius_m: planar distance that counts as reached.
        time_limit_s: robot seconds the runner allows.
    """

    arena: Range = (8.0, 10.0)
    distractors: tuple[int, int] = (1, 4)
    distractor_kinds: tuple[str, ...] = ("ball", "bottle", "cup", "suitcase")
    colours: tuple[str, ...] = ("red", "blue", "green", "yellow", "purple", "orange", "white")
    obstacles: tuple[int, int] = (0, 1)
    goal_distance: Range = (1.5, 6.0)
    goal: float = 1.0
    goal_class: str = "sports ball"
    goal_size: Range = (1.0, 1.0)
    occluded: float = 0.0
    near_wall: float = 0.0
    layout: str = "open"
    success_radius_m: float = 1.0
    time_limit_s: float = 180.0

    def problems(self) -> list[str]:
        """What is wrong with the knobs themselves (empty when they are usable): every knob
        within :data:`KNOB_RANGES` (finite; counts whole numbers), probabilities in [0, 1],
        known kinds, colours and goal class."""
        out = []
        for name in ("arena", "goal_distance", "goal_size", "distractors", "obstacles"):
            value = getattr(self, name)
            if not _is_pair(value, whole=name in ("distractors", "obstacles")):
                out.append(f"{name}: expected [lo, hi] of {'whole ' if name in ('distractors', 'obstacles') else ''}"
                           f"numbers, got {quote(value)}")
                continue
            lo, hi = value
            low, high = KNOB_RANGES[name]
            if not (_finite(lo) and _finite(hi)) or lo > hi:
                out.append(f"{name}: expected finite lo <= hi, got {quote([lo, hi])}")
            elif lo < low or hi > high or (name == "goal_size" and lo <= 0):
                bracket = "(" if name == "goal_size" else "["
                out.append(f"{name}: expected values in {bracket}{low:g}, {high:g}], got {quote([lo, hi])}")
        for name in ("goal", "occluded", "near_wall"):
            value = getattr(self, name)
            # A boolean is a probability here (true = always), as in a suite file.
            if not (_is_number(value) or isinstance(value, bool)) or not _finite(value) or not 0.0 <= value <= 1.0:
                out.append(f"{name}: a probability in [0, 1], got {quote(value)}")
        for name in ("success_radius_m", "time_limit_s"):
            value, high = getattr(self, name), KNOB_RANGES[name][1]
            if not _is_number(value) or not _finite(value) or not 0.0 < value <= high:
                out.append(f"{name}: expected a number in (0, {high:g}], got {quote(value)}")
        for name, known in (("distractor_kinds", KINDS), ("colours", COLORS)):
            value = getattr(self, name)
            if not isinstance(value, (tuple, list)) or not 1 <= len(value) <= MAX_LISTED:
                out.append(f"{name}: expected 1-{MAX_LISTED} names, got {quote(value)}")
                continue
            unknown = [k if isinstance(k, str) else quote(k) for k in value if not isinstance(k, str) or k not in known]
            if unknown:
                names = sorted(known) if name == "colours" else list(known)
                out.append(f"{name}: unknown {', '.join(unknown[:5])} (known: {', '.join(names)})")
            elif name == "colours" and len(set(value)) < 2:
                out.append("colours: at least two (the goal's and one a distractor ball may take)")
        if not isinstance(self.goal_class, str) or self.goal_class not in OBJECT_CLASSES:
            out.append(f"goal_class: unknown {quote(self.goal_class)} (known: {', '.join(OBJECT_CLASSES)})")
        if not isinstance(self.layout, str) or self.layout not in ("open", *LAYOUTS):
            out.append(f"layout: unknown {quote(self.layout)} (known: open, {', '.join(LAYOUTS)})")
        elif self.layout != "open":
            # A layout places the goal itself; a second rule for the same goal would contradict it.
            out += [f"{name}: only with layout open (layout {self.layout} places the goal)"
                    for name in ("occluded", "near_wall") if _is_number(getattr(self, name)) and getattr(self, name)]
        return out

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def check_world(world: dict, knobs: Optional[WorldKnobs] = None) -> list[str]:
    """Every reason a generated world would be unfair (empty when it is valid).

    Checks: crates inside the walls (their turned footprint); objects inside the arena and
    clear of walls, crates and each other; the robot's
    start clear of walls, crates and objects; with a goal, the goal clear of every crate,
    reachable to within its success radius (:func:`reachable`) and in sight from some cell the
    robot reaches (:func:`goal_visible`, within :data:`SIGHT_M`). When ``knobs`` are given:
    the goal at a start distance inside ``goal_distance`` (unless its place was drawn another
    way: by a wall, in the other room), hidden from the start in the layouts whose point that
    is (:data:`HIDDEN_LAYOUTS`), and at least ``CORNER_START_M`` from the start in a corner.
    """
    problems: list[str] = []
    width, depth = world["arena"]["width"], world["arena"]["depth"]
    robot = world["robot"]
    if abs(robot["x"]) > 0.5 * width - START_CLEARANCE_M or abs(robot["y"]) > 0.5 * depth - START_CLEARANCE_M:
        problems.append("robot starts too close to a wall")
    crates = world.get("obstacles", [])
    for crate in crates:
        if crate_distance(robot["x"], robot["y"], crate) < START_CLEARANCE_M:
            problems.append(f"robot starts too close to {crate['name']}")
        yaw = math.radians(crate.get("yaw_deg", 0.0))
        sx, sy = crate["size"][0], crate["size"][1]
        reach_x = 0.5 * (abs(sx * math.cos(yaw)) + abs(sy * math.sin(yaw)))
        reach_y = 0.5 * (abs(sx * math.sin(yaw)) + abs(sy * math.cos(yaw)))
        if abs(crate["x"]) + reach_x > 0.5 * width - 0.05 or abs(crate["y"]) + reach_y > 0.5 * depth - 0.05:
            problems.append(f"{crate['name']} reaches into a wall")
    objects = world.get("objects", [])
    for i, obj in enumerate(objects):
        radius = object_radius(obj["class"], obj.get("size", 1.0))
        if abs(obj["x"]) > 0.5 * width - radius - 0.15 or abs(obj["y"]) > 0.5 * depth - radius - 0.15:
            problems.append(f"{obj['name']} touches a wall")
        for crate in crates:
            if crate_distance(obj["x"], obj["y"], crate) < radius + 0.15:
                problems.append(f"{obj['name']} is inside or touching {crate['name']}")
        if math.hypot(obj["x"] - robot["x"], obj["y"] - robot["y"]) < ROBOT_CLEARANCE_M + radius + 0.2:
            problems.append(f"{obj['name']} is under the robot's start")
        for other in objects[i + 1:]:
            gap = object_radius(other["class"], other.get("size", 1.0)) + radius + 0.25
            if math.hypot(obj["x"] - other["x"], obj["y"] - other["y"]) < gap:
                problems.append(f"{obj['name']} and {other['name']} overlap")
    goal_name = world.get("goal")
    if goal_name is not None:
        goal = next(o for o in objects if o["name"] == goal_name)
        grid = reach_grid(world)  # shared by both checks: the grid costs most of a check
        if not reachable(world, (goal["x"], goal["y"]), world.get("success_radius_m", 1.0) - 0.15, grid=grid):
            problems.append("the goal cannot be reached")
        elif not goal_visible(world, grid=grid):
            problems.append(f"the goal is in sight of no reachable pose within {SIGHT_M:g} m")
        d = math.hypot(goal["x"] - robot["x"], goal["y"] - robot["y"])
        if knobs is not None and not world.get("_near_wall", False) and knobs.layout not in DISTANCE_FREE_LAYOUTS:
            lo, hi = knobs.goal_distance
            if not lo - 1e-9 <= d <= hi + 1e-9:
                problems.append(f"goal distance {d:.2f} m outside [{lo}, {hi}]")
        if knobs is not None and knobs.layout in HIDDEN_LAYOUTS and not hidden_from(
                (robot["x"], robot["y"]), (goal["x"], goal["y"]), object_radius(goal["class"], goal.get("size", 1.0)),
                crates):
            problems.append(f"the goal is in sight of the start (layout {knobs.layout} hides it)")
        if knobs is not None and knobs.layout == "corner" and d < CORNER_START_M:
            problems.append(f"the goal in its corner is {d:.2f} m from the start, under {CORNER_START_M:g} m")
    return problems


# --------------------------------------------------------------------------- drawing

def _uniform(rng: np.random.Generator, bounds: Sequence[float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1])) if bounds[1] > bounds[0] else float(bounds[0])


def _integer(rng: np.random.Generator, bounds: Sequence[int]) -> int:
    return int(rng.integers(int(bounds[0]), int(bounds[1]) + 1))


def _distractor_kind(rng: np.random.Generator, knobs: WorldKnobs, others: Sequence[str]) -> tuple[str, str, float]:
    """One distractor's class, colour (a ball of the goal's class never takes the goal's) and radius."""
    kinds = list(knobs.distractor_kinds)
    cls = KINDS[kinds[int(rng.integers(len(kinds)))]]
    pool = list(others) if cls == knobs.goal_class else sorted(COLORS)
    colour = pool[int(rng.integers(len(pool)))]
    return cls, colour, object_radius(cls)


def _draw(rng: np.random.Generator, knobs: WorldKnobs, name: str) -> dict:
    """One candidate world (may be invalid; :func:`generate_world` checks it)."""
    if knobs.layout != "open":
        return _draw_layout(rng, knobs, name)
    width, depth = _uniform(rng, knobs.arena), _uniform(rng, knobs.arena)
    hx, hy = 0.5 * width, 0.5 * depth
    robot = {"x": float(rng.uniform(-hx + START_CLEARANCE_M, hx - START_CLEARANCE_M)),
             "y": float(rng.uniform(-hy + START_CLEARANCE_M, hy - START_CLEARANCE_M)),
             "yaw_deg": float(rng.uniform(-180.0, 180.0))}
    has_goal = bool(rng.random() < knobs.goal)
    near_wall = bool(rng.random() < knobs.near_wall)
    occluded = bool(rng.random() < knobs.occluded)
    colours = list(knobs.colours)
    target = colours[int(rng.integers(len(colours)))]
    goal_size = _uniform(rng, knobs.goal_size)
    goal_radius = object_radius(knobs.goal_class, goal_size)
    gx = gy = 0.0
    if near_wall:
        offset = _uniform(rng, NEAR_WALL_M) + goal_radius
        wall = int(rng.integers(4))
        along = float(rng.uniform(-0.8, 0.8))
        gx, gy = [(hx - offset, along * hy), (-hx + offset, along * hy),
                  (along * hx, hy - offset), (along * hx, -hy + offset)][wall]
    else:
        distance = _uniform(rng, knobs.goal_distance)
        bearing = float(rng.uniform(-math.pi, math.pi))
        gx, gy = robot["x"] + distance * math.cos(bearing), robot["y"] + distance * math.sin(bearing)
    objects: list[dict] = []
    obstacles: list[dict] = []
    if has_goal:
        objects.append({"name": "goal", "class": knobs.goal_class, "color": target, "x": gx, "y": gy,
                        "size": goal_size})
    crates = _integer(rng, knobs.obstacles)
    if occluded and crates > 0:
        # Across the line of sight, a little nearer the goal than the robot.
        t = float(rng.uniform(0.45, 0.65))
        cx, cy = robot["x"] + t * (gx - robot["x"]), robot["y"] + t * (gy - robot["y"])
        yaw = math.degrees(math.atan2(gy - robot["y"], gx - robot["x"]))
        obstacles.append({"name": "crate0", "x": cx, "y": cy, "yaw_deg": yaw,
                          "size": [_uniform(rng, (0.5, 0.8)), _uniform(rng, (1.0, 1.6)), 0.9]})
    while len(obstacles) < crates:
        obstacles.append({"name": f"crate{len(obstacles)}",
                          "x": float(rng.uniform(-hx + 1.0, hx - 1.0)), "y": float(rng.uniform(-hy + 1.0, hy - 1.0)),
                          "yaw_deg": float(rng.uniform(0.0, 180.0)),
                          "size": [_uniform(rng, (0.6, 1.2)), _uniform(rng, (0.6, 1.6)), 0.9]})
    others = [c for c in colours if c != target]
    for i in range(_integer(rng, knobs.distractors)):
        cls, colour, radius = _distractor_kind(rng, knobs, others)
        x = float(rng.uniform(-hx + radius + 0.3, hx - radius - 0.3))
        y = float(rng.uniform(-hy + radius + 0.3, hy - radius - 0.3))
        objects.append({"name": f"d{i}_{colour}_{NOUNS[cls]}", "class": cls, "color": colour, "x": x, "y": y})
    return _mapping(name, knobs, target, has_goal, (width, depth), robot, objects, obstacles, near_wall)


def _mapping(name: str, knobs: WorldKnobs, target: str, has_goal: bool, arena: tuple[float, float], robot: dict,
             objects: list[dict], obstacles: list[dict], near_wall: bool) -> dict:
    """The scenario mapping of a drawn world (``_near_wall`` is the checks' and is dropped after them)."""
    return {
        "name": name,
        "description": f"generated: find the {target} {NOUNS[knobs.goal_class]}"
                       + ("" if has_goal else " (there is none)")
                       + ("" if knobs.layout == "open" else f" (layout {knobs.layout})"),
        "arena": {"width": arena[0], "depth": arena[1]},
        "robot": robot,
        "objects": objects,
        "obstacles": obstacles,
        "goal": "goal" if has_goal else None,
        "query": f"{target} {NOUNS[knobs.goal_class]}",
        "success_radius_m": knobs.success_radius_m,
        "time_limit_s": knobs.time_limit_s,
        "_near_wall": near_wall,
    }


#: Places tried for each further crate or distractor of a layout before the last is left to the checks.
PLACE_TRIES = 30


def _crate_fits(crate: dict, hx: float, hy: float) -> bool:
    """Whether a crate's turned footprint stays 5 cm inside the walls (as :func:`check_world` asks)."""
    yaw = math.radians(crate["yaw_deg"])
    sx, sy = crate["size"][0], crate["size"][1]
    reach_x = 0.5 * (abs(sx * math.cos(yaw)) + abs(sy * math.sin(yaw)))
    reach_y = 0.5 * (abs(sx * math.sin(yaw)) + abs(sy * math.cos(yaw)))
    return abs(crate["x"]) + reach_x <= hx - 0.05 and abs(crate["y"]) + reach_y <= hy - 0.05


def _draw_layout(rng: np.random.Generator, knobs: WorldKnobs, name: str) -> dict:
    """One candidate world of a named layout: the layout places the robot, the goal and its crates;
    further crates and the distractors are placed here, each tried a few times where it breaks
    none of :func:`check_world`'s rules (a layout's crowded arena would otherwise make most whole
    draws fail), and never in a layout's keep-clear circles (a doorway)."""
    width, depth = _uniform(rng, knobs.arena), _uniform(rng, knobs.arena)
    hx, hy = 0.5 * width, 0.5 * depth
    has_goal = bool(rng.random() < knobs.goal)
    colours = list(knobs.colours)
    target = colours[int(rng.integers(len(colours)))]
    goal_size = _uniform(rng, knobs.goal_size)
    goal_radius = object_radius(knobs.goal_class, goal_size)
    placed: Placement = LAYOUTS[knobs.layout](rng, hx, hy, goal_radius, knobs.goal_distance)
    robot, (gx, gy) = placed.robot, placed.goal
    objects = [{"name": "goal", "class": knobs.goal_class, "color": target, "x": gx, "y": gy, "size": goal_size}
               ] if has_goal else []
    obstacles = list(placed.obstacles)
    # Further crates keep 0.6 m off the goal: room to stand by it, and a crate never walls it in alone.
    crate_keep = placed.keep_clear + [((gx, gy), goal_radius + 0.6), ((robot["x"], robot["y"]), START_CLEARANCE_M)]
    for _ in range(_integer(rng, knobs.obstacles)):
        for _ in range(PLACE_TRIES):
            crate = {"name": f"crate{len(obstacles)}",
                     "x": float(rng.uniform(-hx + 1.0, hx - 1.0)), "y": float(rng.uniform(-hy + 1.0, hy - 1.0)),
                     "yaw_deg": float(rng.uniform(0.0, 180.0)),
                     "size": [_uniform(rng, (0.6, 1.2)), _uniform(rng, (0.6, 1.6)), 0.9]}
            if _crate_fits(crate, hx, hy) and all(crate_distance(p[0], p[1], crate) >= r for p, r in crate_keep):
                break
        obstacles.append(crate)
    others = [c for c in colours if c != target]
    for i in range(_integer(rng, knobs.distractors)):
        cls, colour, radius = _distractor_kind(rng, knobs, others)
        for _ in range(PLACE_TRIES):
            x = float(rng.uniform(-hx + radius + 0.3, hx - radius - 0.3))
            y = float(rng.uniform(-hy + radius + 0.3, hy - radius - 0.3))
            if (all(crate_distance(x, y, c) >= radius + 0.2 for c in obstacles)
                    and math.hypot(x - robot["x"], y - robot["y"]) >= ROBOT_CLEARANCE_M + radius + 0.25
                    and all(math.hypot(x - o["x"], y - o["y"]) >= radius + object_radius(o["class"], o.get("size", 1.0))
                            + 0.3 for o in objects)
                    and all(math.hypot(x - p[0], y - p[1]) >= r for p, r in placed.keep_clear)):
                break
        objects.append({"name": f"d{i}_{colour}_{NOUNS[cls]}", "class": cls, "color": colour, "x": x, "y": y})
    return _mapping(name, knobs, target, has_goal, (width, depth), robot, objects, obstacles, False)


def _rounded(world: dict) -> dict:
    """Coordinates rounded to the millimetre: the world file reads the same on every machine."""
    def walk(value: Any) -> Any:
        if isinstance(value, float):
            return round(value, 3)
        if isinstance(value, dict):
            return {k: walk(v) for k, v in value.items()}
        if isinstance(value, list):
            return [walk(v) for v in value]
        return value
    return walk(world)


def generate_world(seed: int, knobs: WorldKnobs = WorldKnobs(), name: Optional[str] = None) -> dict:
    """A valid world drawn from ``seed`` and ``knobs``, as a scenario mapping.

    The mapping is what :func:`sim.scenarios.scenario_from_dict` reads (plus nothing else),
    so it can be saved as a scenario file and run with ``treehound run --scenario``.

    Args:
        seed: the world's seed (any non-negative integer).
        knobs: what the world may look like.
        name: the scenario's name (default ``gen_<seed>``).

    Returns:
        The scenario mapping.

    Raises:
        WorldError: the knobs are invalid, or no valid world came out of
            :data:`MAX_ATTEMPTS` draws (impossible knobs).
    """
    bad = knobs.problems()
    if bad:
        raise WorldError("; ".join(bad))
    if seed < 0:
        raise WorldError(f"world seeds are >= 0, got {seed}")
    rng = np.random.default_rng(np.random.SeedSequence([GENERATOR_STREAM, int(seed)]))
    last: list[str] = []
    for _ in range(MAX_ATTEMPTS):
        world = _rounded(_draw(rng, knobs, name or f"gen_{seed}"))
        last = check_world(world, knobs)
        if not last:
            world.pop("_near_wall")
            return world
    raise WorldError(f"no valid world from seed {seed} in {MAX_ATTEMPTS} draws "
                     f"(last draw: {last[0]}); the knobs may be impossible")
