"""A scenario mapping or file to a checked :class:`~sim.scenarios.schema.Scenario`, or one clear error.

Why: a scenario is user input. Every field is checked against the documented ranges before
a MuJoCo world is built (MuJoCo takes 1e308 without complaint and then warns of an unstable
simulation mid-run), and error messages quote at most a few dozen characters of a value.
The named worlds (``sim/worlds/``) pass through the same checks as a user's file.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Optional, Union

from sim.scenario_file import ScenarioFileError, quote, read_scenario_data
from sim.scenarios.schema import (ARENA_RANGE_M, COLORS, MAX_ITEMS, MAX_TEXT_CHARS, MAX_YAW_DEG, NAME_PATTERN,
                                  OBJECT_SCALE_MAX, OBSTACLE_HEIGHT_MAX_M, ROBOT_RADIUS_M, SCENE_KINDS,
                                  SUCCESS_RADIUS_MAX_M, TELEOP_MAX_VX, TELEOP_MAX_WZ, TIME_LIMIT_MAX_S, EStopSpec,
                                  ObjectSpec, ObstacleSpec, Scenario, ScenarioError, TeleopSpec)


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
