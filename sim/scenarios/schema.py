"""What a scenario is made of: its types, the object kinds and colours, the documented ranges and
the file's JSON Schema.

Why: the scene builder, the runner, the sensors and the validator all read these; the file
schema is described for readers in :mod:`sim.scenarios` (SIMULATION configuration) and for
``jsonschema`` in :data:`SCENARIO_SCHEMA`, built from the same ranges so the two cannot drift.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Optional

import jsonschema

from perception.params import MAX_QUERY_CHARS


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
#: Half the diagonal of the robot's footprint: an obstacle nearer the start than this covers it,
#: and an object within this (plus its own radius) stands where the robot turns on the spot.
ROBOT_RADIUS_M = 0.3
#: Scripted joystick limits (m/s, rad/s): wide enough for any base, finite so nothing odd reaches one.
TELEOP_MAX_VX = 2.0
TELEOP_MAX_WZ = 4.0


#: How far each shape reaches beyond its first size (radius or half-extent), as ``sim.scene`` builds it:
#: a cup's handle (1.4 r), an extinguisher's handle and hose (1.3 r), a cone's square foot (1.15 r
#: a side, 1.63 r at a corner).
_REACH = {"sphere": 1.0, "cylinder": 1.0, "extinguisher": 1.3, "cone": 1.63}


def footprint_radius(cls: str, size: float = 1.0) -> float:
    """The planar radius of everything an object of kind ``cls`` at scale ``size`` stands on (metres).

    Args:
        cls: a kind in :data:`SCENE_KINDS`.
        size: the scale factor of the kind's default size.

    Returns:
        The radius of the circle about the object's centre that holds its footprint.
    """
    kind = SCENE_KINDS[cls]
    dims = kind["size"]
    if kind["shape"] == "box":
        return size * math.hypot(dims[0], dims[1])
    reach = 1.4 if cls == "cup" else _REACH[kind["shape"]]
    return size * reach * dims[0]


# --------------------------------------------------------------------------- the file's JSON Schema

def _number(low: Optional[float] = None, high: Optional[float] = None, positive: bool = False) -> dict[str, Any]:
    """A finite number in ``[low, high]`` (``> 0`` when ``positive``)."""
    spec: dict[str, Any] = {"type": "number"}
    if positive:
        spec["exclusiveMinimum"] = 0
    if low is not None:
        spec["minimum"] = low
    if high is not None:
        spec["maximum"] = high
    return spec


def _record(required: list[str], **properties: dict[str, Any]) -> dict[str, Any]:
    """A mapping of exactly these fields, ``required`` among them."""
    return {"type": "object", "additionalProperties": False, "required": required, "properties": properties}


def _items(item: dict[str, Any]) -> dict[str, Any]:
    """A list of at most :data:`MAX_ITEMS` entries, each ``item``."""
    return {"type": "array", "maxItems": MAX_ITEMS, "items": item}


_NAME = {"type": "string", "description": "a name of 1-64 letters, digits, spaces, '_', '.' or '-' "
                                          "(starting with a letter, digit or '_')",
         # (?![\s\S]): the end of the text; "$" would also match before a final newline.
         "pattern": rf"^(?:{NAME_PATTERN.pattern})(?![\s\S])"}
_COORD = _number(-ARENA_RANGE_M[1], ARENA_RANGE_M[1])
_YAW = _number(-MAX_YAW_DEG, MAX_YAW_DEG)
_COLOR = {"description": "a colour name or [r, g, b] in [0, 1]", "oneOf": [
    {"type": "string", "title": "colour", "enum": sorted(COLORS)},
    {"type": "array", "description": "[r, g, b] in [0, 1]", "minItems": 3, "maxItems": 3, "items": _number(0.0, 1.0)},
]}
_WINDOW = {"t": _number(0.0, TIME_LIMIT_MAX_S), "duration_s": _number(high=TIME_LIMIT_MAX_S, positive=True)}

#: The scenario file's JSON Schema (draft 2020-12): every field's type and documented range.
#: What a schema cannot say is checked after it (:mod:`sim.scenarios.validate`): positions
#: inside the arena, obstacles clear of the robot, unique names, the goal naming an object,
#: sides within the arena and scripted inputs within the time limit. "number" here is a
#: finite one (JSON has no NaN or infinity; Python's parsers accept them), see
#: :data:`ScenarioValidator`.
SCENARIO_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    **_record(
        ["name", "objects"],
        name=_NAME,
        description={"type": "string", "maxLength": MAX_TEXT_CHARS},
        arena=_record([], width=_number(*ARENA_RANGE_M), depth=_number(*ARENA_RANGE_M)),
        robot=_record([], x=_COORD, y=_COORD, yaw_deg=_YAW),
        objects=_items(_record(["name", "class", "x", "y"], name=_NAME, x=_COORD, y=_COORD, yaw_deg=_YAW,
                               color=_COLOR, size=_number(high=OBJECT_SCALE_MAX, positive=True),
                               **{"class": {"title": "class", "enum": list(SCENE_KINDS)}})),
        obstacles=_items(_record(["x", "y", "size"], name=_NAME, x=_COORD, y=_COORD, yaw_deg=_YAW, color=_COLOR, size={
            "type": "array", "description": "[sx, sy, sz] full extents > 0", "minItems": 3, "maxItems": 3,
            "prefixItems": [_number(high=ARENA_RANGE_M[1], positive=True)] * 2
            + [_number(high=OBSTACLE_HEIGHT_MAX_M, positive=True)]})),
        goal={"type": ["string", "null"]},
        query={"type": ["string", "null"], "description": f"a non-empty string of at most {MAX_QUERY_CHARS} "
               "characters, no control characters", "pattern": r"\S", "maxLength": MAX_QUERY_CHARS},
        success_radius_m=_number(high=SUCCESS_RADIUS_MAX_M, positive=True),
        time_limit_s=_number(high=TIME_LIMIT_MAX_S, positive=True),
        teleop=_items(_record(["t", "duration_s"], **_WINDOW, vx=_number(-TELEOP_MAX_VX, TELEOP_MAX_VX),
                              wz=_number(-TELEOP_MAX_WZ, TELEOP_MAX_WZ))),
        estop=_items(_record(["t", "duration_s"], **_WINDOW)),
    ),
}


def _is_number(checker: Any, value: Any) -> bool:
    """A number JSON can hold: an int or a finite float, never a bool (True is an int in Python)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    return isinstance(value, int) or math.isfinite(value)


#: Draft 2020-12 with two Python readings: a "number" is finite (``nan`` and ``inf`` parse from
#: YAML and Python's JSON but are no JSON numbers), and an "array" may be a tuple (Python callers).
ScenarioValidator = jsonschema.validators.extend(
    jsonschema.Draft202012Validator,
    type_checker=jsonschema.Draft202012Validator.TYPE_CHECKER.redefine_many(
        {"number": _is_number, "array": lambda checker, value: isinstance(value, (list, tuple))}))
ScenarioValidator.check_schema(SCENARIO_SCHEMA)
