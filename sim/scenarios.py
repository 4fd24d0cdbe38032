"""Scenarios: the named test worlds, and the same thing loaded from a YAML or JSON file.

Why: a scenario test must say, in one place, where the robot starts, what stands in the
world, which object is the goal and what counts as reaching it. The registry holds the
named scenarios the test suite runs; a file with the same fields lets a user add their own
without code. All of it is SIMULATION configuration.

File schema (YAML or JSON; every field but ``name`` and ``objects`` has a default)::

    name: my_scenario                # str, required
    description: "..."               # str
    arena: {width: 10.0, depth: 10.0}  # metres, walls enclose [-w/2, w/2] x [-d/2, d/2]
    robot: {x: 0.0, y: 0.0, yaw_deg: 0.0}
    objects:                         # list, required (may be empty)
      - name: ball                   # unique str
        class: sports ball           # one of OBJECT_CLASSES (COCO names), or a kind no
                                     # detector knows (UNKNOWN_KINDS: fire extinguisher, traffic cone)
        color: red                   # a name in COLORS, or [r, g, b] in [0, 1]
        x: 2.0
        y: 0.5
        size: 1.0                    # optional scale factor of the class's default size
    obstacles:                       # static boxes that block motion and sight
      - {name: crate, x: 0.0, y: 0.0, size: [1.2, 1.6, 1.0], yaw_deg: 0.0, color: [0.6, 0.5, 0.4]}
    goal: ball                       # an object's name, or null when there is no goal
    query: red ball                  # optional: the user's words for the goal (VLM missions)
    success_radius_m: 1.0            # planar base-to-goal-centre distance that counts as reached
    time_limit_s: 180.0              # robot seconds the runner allows
    teleop:                          # scripted joystick input, robot seconds from the start
      - {t: 5.0, duration_s: 2.0, vx: 0.0, wz: 0.0}   # publishes at 10 Hz on the teleop source
    estop:                           # scripted e-stop presses (the mux's estop lock)
      - {t: 8.0, duration_s: 3.0}    # engaged for duration_s: every source silenced, robot still

Ranges (checked before any world is built; see the README's "Limits and guarantees"):
arena sides in [1, 200] m; the robot at least 0.4 m inside the walls; objects at least
0.1 m inside; obstacles' footprints (turned by their yaw) inside the walls and at least
0.3 m from the robot's start; yaw within +/-3600 degrees; object size factor in (0, 20];
obstacle sides in (0, largest arena side], height in (0, 10] m; success radius in
(0, 1000] m; time limit in (0, 86400] s; teleop and e-stop ``t`` in [0, time limit],
``duration_s`` in (0, 86400], joystick ``vx`` in [-2, 2] m/s and ``wz`` in [-4, 4] rad/s (the
base clamps further); at most 200 objects, 200 obstacles, 200 teleop and 200 e-stop windows; names of
1-64 letters, digits, spaces, ``_``, ``.``, ``-``. Files are read within the limits of
:mod:`sim.scenario_file` (size, YAML nodes, aliases, nesting).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Optional, Sequence, Union

from sim.scenario_file import ScenarioFileError, quote, read_scenario_data


class ScenarioError(ValueError):
    """A scenario that cannot be built: unknown name, malformed file, bad field."""


#: Object classes the scene builder can make, with their shape and default size (metres).
OBJECT_CLASSES: dict[str, dict[str, Any]] = {
    "sports ball": {"shape": "sphere", "size": (0.11,)},
    "bottle": {"shape": "cylinder", "size": (0.04, 0.13)},   # radius, half-height
    "cup": {"shape": "cylinder", "size": (0.055, 0.06)},
    "suitcase": {"shape": "box", "size": (0.17, 0.08, 0.24)},  # half-extents: upright
}

#: Object kinds the scene builder makes that carry *no* detector class (not COCO): the ground-truth
#: detector and the dataset labeller never report them, so only a VLM can find them.
UNKNOWN_KINDS: dict[str, dict[str, Any]] = {
    "fire extinguisher": {"shape": "extinguisher", "size": (0.075, 0.24)},  # body radius, half-height
    "traffic cone": {"shape": "cone", "size": (0.12, 0.42)},                 # base radius, height
}
#: Everything a scenario's object ``class`` may name.
SCENE_KINDS: dict[str, dict[str, Any]] = {**OBJECT_CLASSES, **UNKNOWN_KINDS}

COLORS: dict[str, tuple[float, float, float]] = {
    "red": (0.85, 0.1, 0.1),
    "green": (0.1, 0.7, 0.15),
    "blue": (0.1, 0.25, 0.85),
    "yellow": (0.9, 0.85, 0.1),
    "orange": (0.95, 0.5, 0.05),
    "purple": (0.55, 0.15, 0.7),
    "white": (0.92, 0.92, 0.92),
    "black": (0.08, 0.08, 0.08),
    "brown": (0.45, 0.3, 0.15),
    "grey": (0.45, 0.45, 0.45),
}


@dataclass(frozen=True)
class ObjectSpec:
    """One object the robot may find: a detector class (``OBJECT_CLASSES``) or a kind only a VLM
    knows (``UNKNOWN_KINDS``)."""

    name: str
    cls: str
    color: tuple[float, float, float]
    x: float
    y: float
    size: float = 1.0
    yaw_deg: float = 0.0


@dataclass(frozen=True)
class ObstacleSpec:
    """A static box: blocks motion and sight, has no detector class."""

    name: str
    x: float
    y: float
    size: tuple[float, float, float]
    yaw_deg: float = 0.0
    color: tuple[float, float, float] = (0.55, 0.45, 0.35)


@dataclass(frozen=True)
class TeleopSpec:
    """A scripted joystick burst: publishes ``(vx, wz)`` at 10 Hz on the mux's teleop source
    from ``t`` for ``duration_s`` robot seconds (``t`` counts from the episode's start)."""

    t: float
    duration_s: float
    vx: float = 0.0
    wz: float = 0.0


@dataclass(frozen=True)
class EStopSpec:
    """A scripted e-stop: the mux's ``estop`` lock engaged from ``t`` for ``duration_s`` robot seconds."""

    t: float
    duration_s: float


@dataclass(frozen=True)
class Scenario:
    """A whole test world and what success means in it."""

    name: str
    objects: tuple[ObjectSpec, ...]
    description: str = ""
    arena: tuple[float, float] = (10.0, 10.0)
    robot: tuple[float, float, float] = (0.0, 0.0, 0.0)  # x, y, yaw_deg
    obstacles: tuple[ObstacleSpec, ...] = ()
    goal: Optional[str] = None
    query: Optional[str] = None
    success_radius_m: float = 1.0
    time_limit_s: float = 180.0
    teleop: tuple[TeleopSpec, ...] = ()
    estop: tuple[EStopSpec, ...] = ()

    def object(self, name: str) -> ObjectSpec:
        for spec in self.objects:
            if spec.name == name:
                return spec
        raise KeyError(name)

    @property
    def goal_object(self) -> Optional[ObjectSpec]:
        return None if self.goal is None else self.object(self.goal)


# --------------------------------------------------------------------------- parsing

#: Documented ranges of the schema (README "Limits and guarantees"). Everything is checked
#: before a MuJoCo world is built: MuJoCo takes 1e308 without complaint and then warns of an
#: unstable simulation mid-run.
ARENA_RANGE_M = (1.0, 200.0)
MAX_YAW_DEG = 3600.0
OBJECT_SCALE_MAX = 20.0
OBSTACLE_HEIGHT_MAX_M = 10.0
SUCCESS_RADIUS_MAX_M = 1000.0
TIME_LIMIT_MAX_S = 86400.0
MAX_ITEMS = 200
MAX_TEXT_CHARS = 1000
#: Names become MJCF names (``obj:<name>:0``): word characters, spaces, dots and dashes.
NAME_PATTERN = re.compile(r"\w[\w .\-]{0,63}")
#: Half the diagonal of the robot's footprint: an obstacle nearer the start than this covers it.
ROBOT_RADIUS_M = 0.3
#: Scripted joystick limits (m/s, rad/s): wide enough for any base, finite so nothing odd reaches one.
TELEOP_MAX_VX = 2.0
TELEOP_MAX_WZ = 4.0


def _number(data: dict, key: str, where: str, default: Optional[float] = None, positive: bool = False,
            low: Optional[float] = None, high: Optional[float] = None) -> float:
    if key not in data:
        if default is None:
            raise ScenarioError(f"{where}.{key}: required field missing")
        return default
    return _finite(data[key], f"{where}.{key}", positive=positive, low=low, high=high)


def _finite(value: Any, where: str, positive: bool = False, low: Optional[float] = None,
            high: Optional[float] = None) -> float:
    """A finite float within ``[low, high]`` (``> 0`` when ``positive``), or a ScenarioError."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        hint = " (a number in quotes is text)" if isinstance(value, str) and _parses_as_float(value) else ""
        raise ScenarioError(f"{where}: expected a finite number, got {quote(value)}{hint}")
    try:
        number = float(value)  # an integer beyond float range overflows here
    except OverflowError:
        raise ScenarioError(f"{where}: number out of range, got {quote(value)}") from None
    if not math.isfinite(number):
        raise ScenarioError(f"{where}: expected a finite number, got {quote(value)}")
    if positive and number <= 0:
        raise ScenarioError(f"{where}: must be > 0, got {quote(value)}")
    if low is not None and number < low:
        raise ScenarioError(f"{where}: must be >= {low:g}, got {quote(value)}")
    if high is not None and number > high:
        raise ScenarioError(f"{where}: must be <= {high:g}, got {quote(value)}")
    return number


def _parses_as_float(text: str) -> bool:
    try:
        float(text[:40])
    except ValueError:
        return False
    return True


def _color(value: Any, where: str) -> tuple[float, float, float]:
    if isinstance(value, str):
        if value not in COLORS:
            raise ScenarioError(f"{where}: unknown colour {quote(value)} (known: {', '.join(sorted(COLORS))})")
        return COLORS[value]
    if (isinstance(value, (list, tuple)) and len(value) == 3
            and all(isinstance(c, (int, float)) and not isinstance(c, bool) and 0.0 <= c <= 1.0 for c in value)):
        return (float(value[0]), float(value[1]), float(value[2]))
    raise ScenarioError(f"{where}: expected a colour name or [r, g, b] in [0, 1], got {quote(value)}")


def _mapping(value: Any, where: str) -> dict:
    if not isinstance(value, dict):
        raise ScenarioError(f"{where}: expected a mapping, got {type(value).__name__}")
    return value


def _list(value: Any, where: str) -> list:
    if not isinstance(value, list):
        raise ScenarioError(f"{where}: expected a list, got {type(value).__name__}")
    if len(value) > MAX_ITEMS:
        raise ScenarioError(f"{where}: at most {MAX_ITEMS} entries, got {len(value)}")
    return value


def _check_keys(data: dict, allowed: set[str], where: str) -> None:
    unknown = sorted(quote(k) for k in data if k not in allowed)  # quoted: a key may hold a newline
    if unknown:
        shown = ", ".join(unknown[:5]) + (", ..." if len(unknown) > 5 else "")
        raise ScenarioError(f"{where}: unknown field(s) {shown} (allowed: {', '.join(sorted(allowed))})")


def _name(value: Any, where: str) -> str:
    if not isinstance(value, str) or not NAME_PATTERN.fullmatch(value):
        raise ScenarioError(f"{where}: expected a name of 1-64 letters, digits, spaces, '_', '.' or '-' "
                            f"(starting with a letter, digit or '_'), got {quote(value)}")
    return value


def _text(value: Any, where: str, max_chars: int = MAX_TEXT_CHARS) -> str:
    if not isinstance(value, str):
        raise ScenarioError(f"{where}: expected a string, got {type(value).__name__}")
    if len(value) > max_chars:
        raise ScenarioError(f"{where}: at most {max_chars} characters, got {len(value)}")
    return value


def _footprint_half_extents(sx: float, sy: float, yaw_deg: float) -> tuple[float, float]:
    """Half extents along world x and y of a ``sx`` x ``sy`` rectangle turned by ``yaw_deg``."""
    c, s = abs(math.cos(math.radians(yaw_deg))), abs(math.sin(math.radians(yaw_deg)))
    return 0.5 * (sx * c + sy * s), 0.5 * (sx * s + sy * c)


def _distance_to_box(px: float, py: float, spec: ObstacleSpec) -> float:
    """Planar distance from a point to an obstacle's (turned) footprint; 0 inside it."""
    yaw = math.radians(spec.yaw_deg)
    dx, dy = px - spec.x, py - spec.y
    lx, ly = dx * math.cos(yaw) + dy * math.sin(yaw), -dx * math.sin(yaw) + dy * math.cos(yaw)
    ex, ey = max(0.0, abs(lx) - 0.5 * spec.size[0]), max(0.0, abs(ly) - 0.5 * spec.size[1])
    return math.hypot(ex, ey)


def scenario_from_dict(data: Any) -> Scenario:
    """Validates a scenario mapping (as read from YAML/JSON) and builds a :class:`Scenario`.

    Every number must be finite and within the documented ranges (``ARENA_RANGE_M``,
    ``MAX_YAW_DEG``, ...), every position inside the arena, obstacles inside the walls and
    clear of the robot's start. Error messages quote at most a few dozen characters of a
    value, however large it is.

    Args:
        data: the parsed file content.

    Returns:
        The scenario.

    Raises:
        ScenarioError: naming the first offending field.
    """
    data = _mapping(data, "scenario")
    _check_keys(data, {"name", "description", "arena", "robot", "objects", "obstacles", "goal", "query",
                       "success_radius_m", "time_limit_s", "teleop", "estop"}, "scenario")
    name = _name(data.get("name"), "scenario.name")
    lo, hi = ARENA_RANGE_M
    arena_data = _mapping(data.get("arena", {}), "arena")
    _check_keys(arena_data, {"width", "depth"}, "arena")
    arena = (_number(arena_data, "width", "arena", 10.0, low=lo, high=hi),
             _number(arena_data, "depth", "arena", 10.0, low=lo, high=hi))
    half_w, half_d = arena[0] / 2.0, arena[1] / 2.0
    robot_data = _mapping(data.get("robot", {}), "robot")
    _check_keys(robot_data, {"x", "y", "yaw_deg"}, "robot")
    robot = (_number(robot_data, "x", "robot", 0.0, low=-hi, high=hi),
             _number(robot_data, "y", "robot", 0.0, low=-hi, high=hi),
             _number(robot_data, "yaw_deg", "robot", 0.0, low=-MAX_YAW_DEG, high=MAX_YAW_DEG))
    if abs(robot[0]) > half_w - 0.4 or abs(robot[1]) > half_d - 0.4:
        raise ScenarioError(f"robot: start ({robot[0]}, {robot[1]}) is outside the arena or touching a wall")

    if "objects" not in data:
        raise ScenarioError("scenario.objects: required field missing (use [] for an empty world)")
    objects = []
    names: set[str] = set()
    for i, item in enumerate(_list(data["objects"], "scenario.objects")):
        where = f"objects[{i}]"
        item = _mapping(item, where)
        _check_keys(item, {"name", "class", "color", "x", "y", "size", "yaw_deg"}, where)
        obj_name = _name(item.get("name"), f"{where}.name")
        if obj_name in names:
            raise ScenarioError(f"{where}.name: duplicate name {quote(obj_name)}")
        names.add(obj_name)
        cls = item.get("class")
        if not isinstance(cls, str) or cls not in SCENE_KINDS:
            raise ScenarioError(f"{where}.class: unknown class {quote(cls)} (known: {', '.join(SCENE_KINDS)})")
        x = _number(item, "x", where, low=-hi, high=hi)
        y = _number(item, "y", where, low=-hi, high=hi)
        if abs(x) > half_w - 0.1 or abs(y) > half_d - 0.1:
            raise ScenarioError(f"{where}: position ({x}, {y}) is outside the arena")
        objects.append(ObjectSpec(name=obj_name, cls=cls, color=_color(item.get("color", "grey"), f"{where}.color"),
                                  x=x, y=y, size=_number(item, "size", where, 1.0, positive=True,
                                                         high=OBJECT_SCALE_MAX),
                                  yaw_deg=_number(item, "yaw_deg", where, 0.0, low=-MAX_YAW_DEG, high=MAX_YAW_DEG)))

    obstacles = []
    for i, item in enumerate(_list(data.get("obstacles", []), "scenario.obstacles")):
        where = f"obstacles[{i}]"
        item = _mapping(item, where)
        _check_keys(item, {"name", "x", "y", "size", "yaw_deg", "color"}, where)
        obs_name = _name(item.get("name", f"obstacle{i}"), f"{where}.name")
        if obs_name in names:
            raise ScenarioError(f"{where}.name: duplicate name {quote(obs_name)}")
        names.add(obs_name)
        size = item.get("size")
        if not (isinstance(size, (list, tuple)) and len(size) == 3):
            raise ScenarioError(f"{where}.size: expected [sx, sy, sz] full extents > 0, got {quote(size)}")
        sx, sy = (_finite(s, f"{where}.size", positive=True, high=max(arena)) for s in size[:2])
        sz = _finite(size[2], f"{where}.size", positive=True, high=OBSTACLE_HEIGHT_MAX_M)
        spec = ObstacleSpec(name=obs_name, x=_number(item, "x", where, low=-hi, high=hi),
                            y=_number(item, "y", where, low=-hi, high=hi), size=(sx, sy, sz),
                            yaw_deg=_number(item, "yaw_deg", where, 0.0, low=-MAX_YAW_DEG, high=MAX_YAW_DEG),
                            color=_color(item.get("color", [0.55, 0.45, 0.35]), f"{where}.color"))
        ex, ey = _footprint_half_extents(sx, sy, spec.yaw_deg)
        if abs(spec.x) + ex > half_w + 1e-9 or abs(spec.y) + ey > half_d + 1e-9:
            raise ScenarioError(f"{where}: the box at ({spec.x}, {spec.y}) of size [{sx:g}, {sy:g}] reaches "
                                f"outside the {arena[0]:g} x {arena[1]:g} m arena")
        if _distance_to_box(robot[0], robot[1], spec) < ROBOT_RADIUS_M:
            raise ScenarioError(f"{where}: the box covers the robot's start ({robot[0]}, {robot[1]})")
        obstacles.append(spec)

    goal = data.get("goal")
    if goal is not None and (not isinstance(goal, str) or goal not in {o.name for o in objects}):
        raise ScenarioError(f"scenario.goal: {quote(goal)} is not the name of an object")
    query = data.get("query")
    if query is not None and (not isinstance(query, str) or not query.strip() or len(query) > 200):
        raise ScenarioError("scenario.query: expected a non-empty string of at most 200 characters")
    time_limit_s = _number(data, "time_limit_s", "scenario", 180.0, positive=True, high=TIME_LIMIT_MAX_S)
    teleop, estop = _scripted_inputs(data, time_limit_s)
    return Scenario(name=name, description=_text(data.get("description", ""), "scenario.description"),
                    arena=arena, robot=robot, objects=tuple(objects), obstacles=tuple(obstacles), goal=goal,
                    query=query,
                    success_radius_m=_number(data, "success_radius_m", "scenario", 1.0, positive=True,
                                             high=SUCCESS_RADIUS_MAX_M),
                    time_limit_s=time_limit_s, teleop=teleop, estop=estop)


def _scripted_inputs(data: dict, time_limit_s: float) -> tuple[tuple[TeleopSpec, ...], tuple[EStopSpec, ...]]:
    """The ``teleop`` and ``estop`` windows of a scenario mapping, validated.

    Raises:
        ScenarioError: naming the first offending field.
    """
    teleop = []
    for i, item in enumerate(_list(data.get("teleop", []), "scenario.teleop")):
        where = f"teleop[{i}]"
        item = _mapping(item, where)
        _check_keys(item, {"t", "duration_s", "vx", "wz"}, where)
        teleop.append(TeleopSpec(t=_number(item, "t", where, low=0.0, high=time_limit_s),
                                 duration_s=_number(item, "duration_s", where, positive=True, high=TIME_LIMIT_MAX_S),
                                 vx=_number(item, "vx", where, 0.0, low=-TELEOP_MAX_VX, high=TELEOP_MAX_VX),
                                 wz=_number(item, "wz", where, 0.0, low=-TELEOP_MAX_WZ, high=TELEOP_MAX_WZ)))
    estop = []
    for i, item in enumerate(_list(data.get("estop", []), "scenario.estop")):
        where = f"estop[{i}]"
        item = _mapping(item, where)
        _check_keys(item, {"t", "duration_s"}, where)
        estop.append(EStopSpec(t=_number(item, "t", where, low=0.0, high=time_limit_s),
                               duration_s=_number(item, "duration_s", where, positive=True, high=TIME_LIMIT_MAX_S)))
    return tuple(teleop), tuple(estop)


def load_scenario_file(path: Union[str, Path]) -> Scenario:
    """Reads a scenario from a ``.yaml``/``.yml`` or ``.json`` file, within the limits of
    :mod:`sim.scenario_file` (file size, YAML nodes, aliases, nesting).

    Raises:
        ScenarioError: the file is missing, unreadable, too large, not YAML/JSON, or fails validation.
    """
    try:
        data = read_scenario_data(path)
    except ScenarioFileError as error:
        raise ScenarioError(str(error)) from None
    try:
        return scenario_from_dict(data)
    except ScenarioError as error:
        raise ScenarioError(f"{path}: {error}") from None


# --------------------------------------------------------------------------- the registry

def _ball(name: str, x: float, y: float, color: str = "red") -> dict:
    return {"name": name, "class": "sports ball", "color": color, "x": x, "y": y}


_DISTRACTORS = [
    {"name": "bottle", "class": "bottle", "color": "green", "x": 3.2, "y": -3.0},
    {"name": "cup", "class": "cup", "color": "white", "x": -3.4, "y": 3.3},
    {"name": "suitcase", "class": "suitcase", "color": "brown", "x": 3.6, "y": 3.4},
]

#: The blue and green balls of red_among_distractors (and its later visits).
_OTHER_BALLS = [_ball("blue", 0.2, -0.6, "blue"), _ball("green", 0.8, 1.6, "green")]
_REVISIT_POSE = {"x": -1.0, "y": 3.8, "yaw_deg": 90.0}

_REGISTRY: dict[str, dict] = {
    "ball_in_view": {
        "name": "ball_in_view",
        "description": "A red ball 3 m ahead, slightly left: detect and approach, no search.",
        "robot": {"x": -2.0, "y": 0.0, "yaw_deg": 0.0},
        "objects": [_ball("ball", 1.0, 0.6)] + _DISTRACTORS,
        "goal": "ball",
    },
    "ball_behind_robot": {
        "name": "ball_behind_robot",
        "description": "The ball is behind the start pose: the robot must turn to find it.",
        "robot": {"x": 0.5, "y": -0.5, "yaw_deg": 0.0},
        "objects": [_ball("ball", -2.2, 0.4)] + _DISTRACTORS,
        "goal": "ball",
    },
    "ball_far": {
        "name": "ball_far",
        "description": "The ball is 6.5 m away across the arena.",
        "robot": {"x": -3.8, "y": -1.0, "yaw_deg": 10.0},
        "objects": [_ball("ball", 2.6, 0.2)] + _DISTRACTORS,
        "goal": "ball",
    },
    "no_ball": {
        "name": "no_ball",
        "description": "No ball anywhere: the mission must fail (or time out) with the robot stopped.",
        "robot": {"x": 0.0, "y": 0.0, "yaw_deg": 0.0},
        "objects": list(_DISTRACTORS),
        "goal": None,
    },
    "red_among_distractors": {
        "name": "red_among_distractors",
        "description": "Red, blue and green balls: find the red one and refuse the others.",
        "robot": {"x": -3.0, "y": -1.0, "yaw_deg": 20.0},
        "objects": _OTHER_BALLS + [_ball("red", 2.4, -2.2, "red")] + _DISTRACTORS,
        "goal": "red",
        "query": "red ball",
    },
    "extinguisher_in_room": {
        "name": "extinguisher_in_room",
        "description": "A red fire extinguisher (no detector class) by the far wall, an orange traffic cone "
                       "and the usual distractors: only a VLM can find it.",
        "robot": {"x": -2.5, "y": -0.5, "yaw_deg": 10.0},
        "objects": [{"name": "extinguisher", "class": "fire extinguisher", "color": "red", "x": 2.2, "y": 0.9},
                    {"name": "cone", "class": "traffic cone", "color": "orange", "x": 0.8, "y": -2.6}]
                   + _DISTRACTORS,
        "goal": "extinguisher",
        "query": "red fire extinguisher",
    },
    "only_blue_ball": {
        "name": "only_blue_ball",
        "description": "Asked for the red ball where there is only a blue one: never stop at it.",
        "robot": {"x": -2.0, "y": 0.0, "yaw_deg": 0.0},
        "objects": [_ball("blue", 1.5, 0.8, "blue")] + _DISTRACTORS,
        "goal": None,
        "query": "red ball",
        "time_limit_s": 150.0,
    },
    "red_among_distractors_revisit": {
        "name": "red_among_distractors_revisit",
        "description": "red_among_distractors visited again, the robot starting by the far wall, facing it.",
        "robot": _REVISIT_POSE,
        "objects": _OTHER_BALLS + [_ball("red", 2.4, -2.2, "red")] + _DISTRACTORS,
        "goal": "red",
        "query": "red ball",
    },
    "red_ball_moved": {
        "name": "red_ball_moved",
        "description": "red_among_distractors after the red ball was moved across the room (memory is out of date).",
        "robot": _REVISIT_POSE,
        "objects": _OTHER_BALLS + [_ball("red", -1.8, -3.0, "red")] + _DISTRACTORS,
        "goal": "red",
        "query": "red ball",
    },
    "ball_behind_obstacle": {
        "name": "ball_behind_obstacle",
        "description": "A crate hides the ball from every heading at the start; another vantage point sees it.",
        "robot": {"x": -3.0, "y": 0.0, "yaw_deg": 0.0},
        "objects": [_ball("ball", 1.1, 0.0)] + _DISTRACTORS,
        "obstacles": [{"name": "crate", "x": 0.0, "y": 0.0, "size": [1.0, 2.0, 1.0]}],
        "goal": "ball",
    },
}


def scenario_names() -> list[str]:
    """Names of the registered scenarios."""
    return list(_REGISTRY)


def get_scenario(name_or_path: str) -> Scenario:
    """A registered scenario by name, or one loaded from a ``.yaml``/``.yml``/``.json`` path.

    Raises:
        ScenarioError: for an unknown name (listing the known ones) or a bad file.
    """
    if name_or_path in _REGISTRY:
        return scenario_from_dict(_REGISTRY[name_or_path])
    if Path(name_or_path).suffix.lower() in (".yaml", ".yml", ".json") or Path(name_or_path).exists():
        return load_scenario_file(name_or_path)
    raise ScenarioError(f"unknown scenario {name_or_path!r} (known: {', '.join(_REGISTRY)}; "
                        "or give a .yaml/.json file)")


def scenario_definition(name: str) -> dict:
    """A deep copy of a registered scenario's definition (the mapping a file would hold).

    Raises:
        ScenarioError: for an unknown name.
    """
    import copy

    if name not in _REGISTRY:
        raise ScenarioError(f"unknown scenario {name!r} (known: {', '.join(_REGISTRY)})")
    return copy.deepcopy(_REGISTRY[name])


def register_scenario(data: dict) -> Scenario:
    """Adds a scenario to the registry (validated first) and returns it."""
    scenario = scenario_from_dict(data)
    _REGISTRY[scenario.name] = dict(data)
    return scenario



def seeded_colour_scenario(seed: int, with_goal: bool = True) -> Scenario:
    """A random "find the <colour> ball" world: the goal ball (unless ``with_goal`` is False)
    in a seeded colour, one to three balls of other colours, a few other objects and maybe a
    crate, the robot anywhere. The query names the goal's colour.

    Used by the pattern benchmark and the generalisation tests; layouts never repeat a named one.
    """
    import numpy as np

    rng = np.random.default_rng(10_000 + seed)
    placed: list[tuple[float, float]] = []

    def free_spot(margin: float) -> tuple[float, float]:
        for _ in range(200):
            x, y = (float(v) for v in rng.uniform(-4.2, 4.2, size=2))
            if all(math.hypot(x - px, y - py) > margin for px, py in placed):
                placed.append((x, y))
                return x, y
        raise ScenarioError("could not place an object")  # pragma: no cover - 200 tries in 80 m^2

    robot_x, robot_y = free_spot(1.0)
    objects = []
    obstacles = []
    if rng.random() < 0.5:
        cx, cy = free_spot(1.6)
        obstacles.append({"name": "crate", "x": cx, "y": cy,
                          "size": [float(rng.uniform(0.6, 1.2)), float(rng.uniform(0.6, 1.6)), 0.9]})
    palette = ["red", "blue", "green", "yellow", "purple", "orange", "white"]
    target = palette[int(rng.integers(len(palette)))]
    if with_goal:
        x, y = free_spot(1.2)
        objects.append(_ball(target, x, y, target))
    others = [c for c in palette if c != target]
    rng.shuffle(others)
    for colour in others[:int(rng.integers(1, 4))]:
        x, y = free_spot(1.2)
        objects.append(_ball(colour, x, y, colour))
    for cls, colour in (("bottle", "green"), ("cup", "white"), ("suitcase", "brown")):
        if rng.random() < 0.7:
            x, y = free_spot(0.8)
            objects.append({"name": cls, "class": cls, "color": colour, "x": x, "y": y})
    return scenario_from_dict({
        "name": f"colour_seed_{seed}" + ("" if with_goal else "_nogoal"),
        "description": "seeded layout for the pattern benchmark",
        "robot": {"x": robot_x, "y": robot_y, "yaw_deg": float(rng.uniform(-180, 180))},
        "objects": objects, "obstacles": obstacles,
        "goal": target if with_goal else None, "query": f"{target} ball", "time_limit_s": 180.0,
    })


# --------------------------------------------------------------------------- later visits (spatial memory)

def _free_spots(scenario: Scenario, rng, margin: float, away_from: Sequence[tuple[float, float]] = (),
                away_m: float = 0.0) -> tuple[float, float]:
    half_x, half_y = 0.5 * scenario.arena[0] - 0.8, 0.5 * scenario.arena[1] - 0.8
    taken = [(o.x, o.y, margin) for o in scenario.objects]
    taken += [(o.x, o.y, margin + 0.5 * math.hypot(o.size[0], o.size[1])) for o in scenario.obstacles]
    for _ in range(500):
        x, y = float(rng.uniform(-half_x, half_x)), float(rng.uniform(-half_y, half_y))
        if all(math.hypot(x - tx, y - ty) > m for tx, ty, m in taken) and \
                all(math.hypot(x - ax, y - ay) > away_m for ax, ay in away_from):
            return x, y
    raise ScenarioError(f"{scenario.name}: no free spot for a later visit")


def revisit(scenario: Scenario, seed: int, min_move_m: float = 3.0) -> Scenario:
    """The same world visited again later, the robot starting elsewhere (seeded pose).

    Args:
        scenario: the world of the first visit.
        seed: picks the new start pose.
        min_move_m: the new start is at least this far from the old one.

    Returns:
        The scenario with a new robot pose (and ``_revisit`` in its name).
    """
    import numpy as np

    rng = np.random.default_rng(20_000 + seed)
    x, y = _free_spots(scenario, rng, 1.0, [scenario.robot[:2]], min_move_m)
    return replace(scenario, name=f"{scenario.name}_revisit", robot=(x, y, float(rng.uniform(-180.0, 180.0))))


def goal_moved(scenario: Scenario, seed: int, min_move_m: float = 3.0) -> Scenario:
    """The same world after someone moved the goal object at least ``min_move_m`` (seeded place).

    Raises:
        ScenarioError: the scenario has no goal object.
    """
    import numpy as np

    goal = scenario.goal_object
    if goal is None:
        raise ScenarioError(f"{scenario.name} has no goal object to move")
    rng = np.random.default_rng(30_000 + seed)
    others = replace(scenario, objects=tuple(o for o in scenario.objects if o.name != goal.name))
    x, y = _free_spots(others, rng, 1.2, [(goal.x, goal.y), scenario.robot[:2]], min_move_m)
    moved = tuple(replace(o, x=x, y=y) if o.name == goal.name else o for o in scenario.objects)
    return replace(scenario, name=f"{scenario.name}_moved", objects=moved)
