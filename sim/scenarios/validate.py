"""A scenario mapping or file to a checked :class:`~sim.scenarios.schema.Scenario`, or one clear error.

Why: a scenario is user input. It is checked against the file's JSON Schema
(:data:`~sim.scenarios.schema.SCENARIO_SCHEMA`: types, required fields, kinds, colours and the
documented ranges) before a MuJoCo world is built (MuJoCo takes 1e308 without complaint and
then warns of an unstable simulation mid-run), and then by small checks of what a schema cannot
say: positions inside the arena, obstacles and objects clear of the robot's start, unique names,
a goal that names an object and stands outside every obstacle (a world the robot could only
search until its time ran out is refused before it is built). Every error is one line naming the field, quoting at most a few dozen
characters of a value. The named worlds (``sim/worlds/``) pass through the same checks as a
user's file.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence, Union

import jsonschema

from perception.params import require_query
from sim.scenario_file import ScenarioFileError, quote, read_scenario_data
from sim.scenarios.schema import (COLORS, ROBOT_RADIUS_M, SCENARIO_SCHEMA, EStopSpec, ObjectSpec, ObstacleSpec,
                                  Scenario, ScenarioError, ScenarioValidator, TeleopSpec, footprint_radius)
from sim.scenarios.schema_errors import field_path, first_error, one_line

_VALIDATOR = ScenarioValidator(SCENARIO_SCHEMA)
#: Top-level fields named by themselves in messages (``arena.width``); the others are ``scenario.<field>``.
_SECTIONS = ("arena", "robot")
#: Top-level lists whose items are named by themselves (``objects[0].x``).
_LISTS = ("objects", "obstacles", "teleop", "estop")
#: A schema type as a message says it.
_TYPE_WORDS = {"object": "a mapping", "array": "a list", "string": "a string", "number": "a finite number",
               "null": "null"}
_BOUNDS = {"minimum": ">=", "maximum": "<=", "exclusiveMinimum": ">"}


def _missing(error: jsonschema.ValidationError) -> str:
    """The field a ``required`` error is about (the first one missing)."""
    return next(key for key in error.validator_value if key not in error.instance)


def _where(error: jsonschema.ValidationError) -> str:
    """The field an error is about: ``scenario.time_limit_s``, ``arena.width``, ``objects[0].color``."""
    parts = list(error.absolute_path) + ([_missing(error)] if error.validator == "required" else [])
    if parts and (parts[0] in _SECTIONS or (parts[0] in _LISTS and len(parts) > 1)):
        return field_path(parts, "scenario")
    return field_path(["scenario", *parts], "scenario")


def _parses_as_float(text: str) -> bool:
    try:
        float(text[:40])
    except ValueError:
        return False
    return True


def _body(error: jsonschema.ValidationError) -> str:
    """What is wrong, in words that quote at most a few dozen characters of the value."""
    schema, value, keyword = error.schema, error.instance, error.validator
    if keyword == "required":
        hint = " (use [] for an empty world)" if _missing(error) == "objects" and not error.absolute_path else ""
        return f"required field missing{hint}"
    if "description" in schema:  # a field whose schema says what it expects in words
        return f"expected {schema['description']}, got {quote(value)}"
    if keyword == "type":
        types = [error.validator_value] if isinstance(error.validator_value, str) else error.validator_value
        expected = " or ".join(_TYPE_WORDS[t] for t in types)
        if types != ["number"]:
            return f"expected {expected}, got {type(value).__name__}"
        hint = " (a number in quotes is text)" if isinstance(value, str) and _parses_as_float(value) else ""
        return f"expected {expected}, got {quote(value)}{hint}"
    if keyword == "enum":
        return f"unknown {schema.get('title', 'value')} {quote(value)} (known: {', '.join(schema['enum'])})"
    if keyword in _BOUNDS:
        return f"must be {_BOUNDS[keyword]} {error.validator_value:g}, got {quote(value)}"
    if keyword == "maxItems":
        return f"at most {error.validator_value} entries, got {len(value)}"
    if keyword == "maxLength":
        return f"at most {error.validator_value} characters, got {len(value)}"
    return f"fails the schema's {keyword!r}, got {quote(value)}"


def _check_schema(data: Any) -> None:
    """Raises the scenario's first schema error, in one line.

    Raises:
        ScenarioError: naming the field.
    """
    try:
        error = first_error(_VALIDATOR, data)
    except ValueError as failure:  # jsonschema's own message could not repr an integer of > 4300 digits
        raise ScenarioError(f"scenario: {str(failure).splitlines()[0][:200]}") from None
    if error is not None:
        raise ScenarioError(one_line(error, _where, _body, key_text=quote, shown=5))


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


def _color(value: Union[str, Sequence[float]]) -> tuple[float, float, float]:
    return COLORS[value] if isinstance(value, str) else (float(value[0]), float(value[1]), float(value[2]))


def _object(item: dict) -> ObjectSpec:
    return ObjectSpec(name=item["name"], cls=item["class"], color=_color(item.get("color", "grey")),
                      x=float(item["x"]), y=float(item["y"]), size=float(item.get("size", 1.0)),
                      yaw_deg=float(item.get("yaw_deg", 0.0)))


def _obstacle(i: int, item: dict) -> ObstacleSpec:
    return ObstacleSpec(name=item.get("name", f"obstacle{i}"), x=float(item["x"]), y=float(item["y"]),
                        size=(float(item["size"][0]), float(item["size"][1]), float(item["size"][2])),
                        yaw_deg=float(item.get("yaw_deg", 0.0)), color=_color(item.get("color", [0.55, 0.45, 0.35])))


def _check_robot(robot: tuple[float, float, float], arena: tuple[float, float]) -> None:
    """The robot starts at least 0.4 m inside the walls."""
    if abs(robot[0]) > arena[0] / 2.0 - 0.4 or abs(robot[1]) > arena[1] / 2.0 - 0.4:
        raise ScenarioError(f"robot: start ({robot[0]}, {robot[1]}) is outside the arena or touching a wall")


def _check_names(named: Sequence[tuple[str, str]]) -> None:
    """Every ``(where, name)`` of objects and obstacles names a different thing."""
    seen: set[str] = set()
    for where, name in named:
        if name in seen:
            raise ScenarioError(f"{where}.name: duplicate name {quote(name)}")
        seen.add(name)


def _check_object(where: str, spec: ObjectSpec, arena: tuple[float, float],
                  robot: tuple[float, float, float]) -> None:
    """An object stands at least 0.1 m inside the walls and clear of the disc the robot sweeps
    turning on the spot at its start (:data:`ROBOT_RADIUS_M` plus the object's own radius)."""
    if abs(spec.x) > arena[0] / 2.0 - 0.1 or abs(spec.y) > arena[1] / 2.0 - 0.1:
        raise ScenarioError(f"{where}: position ({spec.x}, {spec.y}) is outside the arena")
    clear = ROBOT_RADIUS_M + footprint_radius(spec.cls, spec.size)
    if math.hypot(spec.x - robot[0], spec.y - robot[1]) < clear:
        raise ScenarioError(f"{where}: {quote(spec.name)} at ({spec.x}, {spec.y}) stands on the robot's start "
                            f"({robot[0]}, {robot[1]}); its centre must be at least {clear:.2f} m from it")


def _check_goal(goal: ObjectSpec, obstacles: Sequence[ObstacleSpec]) -> None:
    """The goal stands outside every obstacle's footprint: inside a crate it could never be seen
    or reached, and the mission would search until its time ran out."""
    radius = footprint_radius(goal.cls, goal.size)
    for i, obstacle in enumerate(obstacles):
        if _distance_to_box(goal.x, goal.y, obstacle) < radius:
            raise ScenarioError(f"scenario.goal: {quote(goal.name)} at ({goal.x}, {goal.y}) is inside "
                                f"obstacles[{i}] {quote(obstacle.name)} (the box's footprint), where it can "
                                "never be seen or reached")


def _check_obstacle(where: str, spec: ObstacleSpec, arena: tuple[float, float],
                    robot: tuple[float, float, float]) -> None:
    """An obstacle's sides are at most the arena's largest, its turned footprint is inside the
    walls and at least :data:`ROBOT_RADIUS_M` from the robot's start."""
    sx, sy = spec.size[:2]
    for side in (sx, sy):
        if side > max(arena):
            raise ScenarioError(f"{where}.size: must be <= {max(arena):g}, got {quote(side)}")
    ex, ey = _footprint_half_extents(sx, sy, spec.yaw_deg)
    if abs(spec.x) + ex > arena[0] / 2.0 + 1e-9 or abs(spec.y) + ey > arena[1] / 2.0 + 1e-9:
        raise ScenarioError(f"{where}: the box at ({spec.x}, {spec.y}) of size [{sx:g}, {sy:g}] reaches "
                            f"outside the {arena[0]:g} x {arena[1]:g} m arena")
    if _distance_to_box(robot[0], robot[1], spec) < ROBOT_RADIUS_M:
        raise ScenarioError(f"{where}: the box covers the robot's start ({robot[0]}, {robot[1]})")


def _check_windows(field: str, windows: Sequence[Union[TeleopSpec, EStopSpec]], time_limit_s: float) -> None:
    """Scripted inputs start within the time limit."""
    for i, window in enumerate(windows):
        if window.t > time_limit_s:
            raise ScenarioError(f"{field}[{i}].t: must be <= {time_limit_s:g}, got {quote(window.t)}")


def scenario_from_dict(data: Any) -> Scenario:
    """Validates a scenario mapping (as read from YAML/JSON) and builds a :class:`Scenario`.

    Every number must be finite and within the documented ranges (``ARENA_RANGE_M``,
    ``MAX_YAW_DEG``, ...: :data:`~sim.scenarios.schema.SCENARIO_SCHEMA`), every position
    inside the arena, obstacles inside the walls and clear of the robot's start. Error
    messages quote at most a few dozen characters of a value, however large it is.

    Args:
        data: the parsed file content.

    Returns:
        The scenario.

    Raises:
        ScenarioError: naming the offending field (of several schema errors, the one
            ``jsonschema``'s ``best_match`` picks; the checks after the schema in field order).
    """
    _check_schema(data)
    arena_data, robot_data = data.get("arena", {}), data.get("robot", {})
    arena = (float(arena_data.get("width", 10.0)), float(arena_data.get("depth", 10.0)))
    robot = (float(robot_data.get("x", 0.0)), float(robot_data.get("y", 0.0)), float(robot_data.get("yaw_deg", 0.0)))
    _check_robot(robot, arena)
    objects = tuple(_object(item) for item in data["objects"])
    obstacles = tuple(_obstacle(i, item) for i, item in enumerate(data.get("obstacles", [])))
    _check_names([(f"objects[{i}]", o.name) for i, o in enumerate(objects)]
                 + [(f"obstacles[{i}]", o.name) for i, o in enumerate(obstacles)])
    for i, spec in enumerate(objects):
        _check_object(f"objects[{i}]", spec, arena, robot)
    for i, obstacle in enumerate(obstacles):
        _check_obstacle(f"obstacles[{i}]", obstacle, arena, robot)
    goal = data.get("goal")
    if goal is not None and goal not in {o.name for o in objects}:
        raise ScenarioError(f"scenario.goal: {quote(goal)} is not the name of an object")
    if data.get("query") is not None:
        try:  # the schema bounds its length; this also refuses control characters, as find_object does
            require_query(data["query"], name="scenario.query")
        except ValueError as error:
            raise ScenarioError(str(error)) from None
    if goal is not None:
        _check_goal(next(o for o in objects if o.name == goal), obstacles)
    time_limit_s = float(data.get("time_limit_s", 180.0))
    teleop = tuple(TeleopSpec(t=float(w["t"]), duration_s=float(w["duration_s"]), vx=float(w.get("vx", 0.0)),
                              wz=float(w.get("wz", 0.0))) for w in data.get("teleop", []))
    estop = tuple(EStopSpec(t=float(w["t"]), duration_s=float(w["duration_s"])) for w in data.get("estop", []))
    _check_windows("teleop", teleop, time_limit_s)
    _check_windows("estop", estop, time_limit_s)
    return Scenario(name=data["name"], description=data.get("description", ""), arena=arena, robot=robot,
                    objects=objects, obstacles=obstacles, goal=goal, query=data.get("query"),
                    success_radius_m=float(data.get("success_radius_m", 1.0)), time_limit_s=time_limit_s,
                    teleop=teleop, estop=estop)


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
