"""The robot config's JSON Schema, its ranges, and one line for each schema error.

Why: a robot config is user input that decides which topics a mission publishes on and how
fast the robot may drive, so it is checked in full before a DDS participant is made. The
schema says the types, the required fields, the enums and every documented range, with
``additionalProperties: false`` in every mapping so a misspelt key is named rather than
silently ignored; what a schema cannot say (one of ``info_topic``/``intrinsics``, ROS 2 topic
names, a topic in two roles, a published topic among the forbidden ones) is checked by
:mod:`ros2.config` after it. The ranges are named constants here so that the code, the error
messages and ``docs/robot_config.md`` quote the same numbers.
"""

from __future__ import annotations

import difflib
import math
from typing import Any, Optional

import jsonschema

from perception.input_files import quote
from perception.params import span

#: ROS 2 domain ids (``ROS_DOMAIN_ID``): 0 to 232 is what the RTPS port mapping allows.
DOMAIN_ID_RANGE = (0, 232)
#: The camera's expected frame rate, Hz.
FRAME_RATE_RANGE_HZ = (0.5, 120.0)
#: The command publish rate, Hz: a robot's mux drops a silent source (the Pupper's after 0.5 s).
COMMAND_RATE_RANGE_HZ = (1.0, 100.0)
#: Stale-stream timeouts (camera, odometry), seconds.
STALE_RANGE_S = (0.05, 10.0)
#: How long to wait for the first frame, camera info, odometry and mount, seconds.
STARTUP_RANGE_S = (0.5, 600.0)
#: A backwards clock step larger than this is a jump, seconds (0: any step back).
CLOCK_JUMP_RANGE_S = (0.0, 10.0)
#: Forward speed limits, m/s, and the yaw-rate limit, rad/s.
SPEED_RANGE_MPS = (0.01, 5.0)
YAW_RATE_RANGE_RADPS = (0.01, 10.0)
#: Oldest detections message still used, seconds.
DETECTION_AGE_RANGE_S = (0.01, 10.0)
#: An image side, pixels.
IMAGE_SIDE_RANGE_PX = (1, 16384)
#: A focal length, pixels.
FOCAL_RANGE_PX = (1.0, 100000.0)
#: The camera's offset on the base, metres, and its roll, pitch and yaw, radians.
OFFSET_RANGE_M = (-10.0, 10.0)
ANGLE_RANGE_RAD = (-2.0 * math.pi, 2.0 * math.pi)
#: Most labels (class names) and most forbidden topics.
MAX_LABELS = 1000
MAX_FORBIDDEN = 64
#: Longest label; longest config name.
MAX_LABEL_CHARS = 100
#: The end of the text in a pattern: ``$`` would also match before a final newline.
_END = r"(?![\s\S])"


def _number(low: float, high: float) -> dict[str, Any]:
    return {"type": "number", "minimum": low, "maximum": high}


def _integer(low: int, high: int) -> dict[str, Any]:
    return {"type": "integer", "minimum": low, "maximum": high}


def _triple(low: float, high: float, what: str) -> dict[str, Any]:
    return {"type": "array", "description": what, "minItems": 3, "maxItems": 3, "items": _number(low, high)}


def _record(required: list[str], **properties: dict[str, Any]) -> dict[str, Any]:
    """A mapping of exactly these fields, ``required`` among them."""
    return {"type": "object", "additionalProperties": False, "required": required, "properties": properties}


#: A topic: a string here; its ROS 2 name rules are :func:`ros2.config.topic_name_problem`'s.
_TOPIC = {"type": "string"}
_FRAME = {"type": "string", "description": "a frame id: words of letters, digits or '_' joined by '/', "
                                           "not starting with '/' or a digit",
          "pattern": rf"^[A-Za-z_][A-Za-z0-9_]*(?:/[A-Za-z_][A-Za-z0-9_]*)*{_END}"}

ROBOT_CONFIG_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    **_record(
        ["name", "camera", "mount", "odometry_topic", "command", "clock", "limits"],
        name={"type": "string", "description": "a name of 1-64 letters, digits, '_', '.' or '-'",
              "pattern": rf"^[A-Za-z0-9][A-Za-z0-9_.\-]{{0,63}}{_END}"},
        domain_id={"type": ["integer", "null"], "minimum": DOMAIN_ID_RANGE[0], "maximum": DOMAIN_ID_RANGE[1]},
        camera=_record(
            ["topic", "encoding", "frame_rate_hz"],
            topic=_TOPIC, encoding={"title": "encoding", "enum": ["compressed", "raw"]},
            info_topic=_TOPIC, depth_topic={"type": ["string", "null"]},
            frame_rate_hz=_number(*FRAME_RATE_RANGE_HZ),
            intrinsics=_record(["fx", "fy", "cx", "cy", "width", "height"],
                               fx=_number(*FOCAL_RANGE_PX), fy=_number(*FOCAL_RANGE_PX),
                               cx=_number(0.0, IMAGE_SIDE_RANGE_PX[1]), cy=_number(0.0, IMAGE_SIDE_RANGE_PX[1]),
                               width=_integer(*IMAGE_SIDE_RANGE_PX), height=_integer(*IMAGE_SIDE_RANGE_PX))),
        mount=_record(
            ["source"],
            source={"title": "mount source", "enum": ["fixed", "tf_static"]},
            xyz=_triple(*OFFSET_RANGE_M, "[x, y, z] in metres"),
            rpy=_triple(*ANGLE_RANGE_RAD, "[roll, pitch, yaw] in radians"),
            base_frame=_FRAME, camera_frame=_FRAME),
        odometry_topic=_TOPIC,
        command=_record(["topic", "rate_hz"], topic=_TOPIC, rate_hz=_number(*COMMAND_RATE_RANGE_HZ),
                        stamped={"type": "boolean"}, frame_id=_FRAME),
        forbidden_topics={"type": "array", "maxItems": MAX_FORBIDDEN, "items": _TOPIC},
        clock=_record(["source"], source={"title": "clock source", "enum": ["clock", "stamps"]}, topic=_TOPIC),
        timeouts=_record([], camera_stale_s=_number(*STALE_RANGE_S), odometry_stale_s=_number(*STALE_RANGE_S),
                         startup_s=_number(*STARTUP_RANGE_S), clock_jump_back_s=_number(*CLOCK_JUMP_RANGE_S)),
        limits=_record(["max_vx", "max_wz"], max_vx=_number(*SPEED_RANGE_MPS), max_wz=_number(*YAW_RATE_RANGE_RADPS),
                       monocular_max_vx=_number(*SPEED_RANGE_MPS)),
        detections={"anyOf": [{"type": "null"}, _record(
            ["topic"], topic=_TOPIC, max_age_s=_number(*DETECTION_AGE_RANGE_S),
            labels={"type": ["array", "null"], "maxItems": MAX_LABELS,
                    "items": {"type": "string", "description": f"a label of 1-{MAX_LABEL_CHARS} characters "
                              "without control characters", "minLength": 1, "maxLength": MAX_LABEL_CHARS,
                              "pattern": rf"^[^\x00-\x1f\x7f]*{_END}"}},
            image_size={"type": ["array", "null"], "description": "[width, height] in pixels", "minItems": 2,
                        "maxItems": 2, "items": _integer(*IMAGE_SIDE_RANGE_PX)})]},
        outputs=_record([], detections_topic=_TOPIC, target_topic=_TOPIC, status_topic=_TOPIC),
    ),
}


def _is_finite_number(checker: Any, value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and (
        isinstance(value, int) or math.isfinite(value))


def _is_integer(checker: Any, value: Any) -> bool:
    # A whole float (``domain_id: 3.0``) is a number given where a count was meant.
    return isinstance(value, int) and not isinstance(value, bool)


#: Draft 2020-12 with Python's readings: a "number" is finite (YAML's ``.nan`` and ``.inf`` are no
#: JSON numbers), an "integer" is an ``int`` (not ``3.0``), and an "array" may be a tuple.
RobotConfigValidator = jsonschema.validators.extend(
    jsonschema.Draft202012Validator,
    type_checker=jsonschema.Draft202012Validator.TYPE_CHECKER.redefine_many(
        {"number": _is_finite_number, "integer": _is_integer,
         "array": lambda checker, value: isinstance(value, (list, tuple))}))
RobotConfigValidator.check_schema(ROBOT_CONFIG_SCHEMA)
_VALIDATOR = RobotConfigValidator(ROBOT_CONFIG_SCHEMA)

_TYPE_WORDS = {"object": "a mapping", "array": "a list", "string": "a string", "number": "a finite number",
               "integer": "an integer", "boolean": "true or false", "null": "null"}


def field_path(parts: Any, root: str = "robot config") -> str:
    """A path into the config as a reader writes it: ``camera.intrinsics.fx``, ``forbidden_topics[1]``."""
    path = ""
    for part in parts:
        path += f"[{part}]" if isinstance(part, int) else (f".{part}" if path else str(part))
    return path or root


def _deepest(error: jsonschema.ValidationError) -> jsonschema.ValidationError:
    """For an ``anyOf`` (a mapping or null), the error of the branch whose type the value has."""
    while error.validator == "anyOf" and error.context:
        inner = [e for e in error.context
                 if not (e.validator == "type" and len(e.absolute_path) == len(error.absolute_path))]
        if not inner:
            break  # the value has neither branch's type: say so for the field itself
        error = jsonschema.exceptions.best_match(inner)
    return error


def _parses_as_number(text: str) -> bool:
    try:
        float(text[:40])
    except ValueError:
        return False
    return True


def _type_words(error: jsonschema.ValidationError) -> str:
    if error.validator == "anyOf":  # detections: a mapping or null
        return "a mapping or null"
    types = error.validator_value
    return " or ".join(_TYPE_WORDS[t] for t in ([types] if isinstance(types, str) else types))


def _unknown_field(error: jsonschema.ValidationError) -> tuple[list[Any], str]:
    allowed = sorted(error.schema.get("properties", {}))
    extra = sorted((k for k in error.instance if k not in allowed), key=str)
    first = extra[0]
    close = difflib.get_close_matches(str(first), allowed, n=1) if isinstance(first, str) else []
    hint = f"did you mean {close[0]!r}? " if close else ""
    more = f" (and {len(extra) - 1} more)" if len(extra) > 1 else ""
    name = first if isinstance(first, str) and len(first) <= 40 else quote(first)
    return [*error.absolute_path, name], f"unknown field{more}; {hint}allowed here: {', '.join(allowed)}"


def schema_error(data: Any) -> Optional[tuple[str, str]]:
    """The config's most relevant schema error as (field path, what is wrong), or None.

    Args:
        data: the parsed document.

    Returns:
        ``("camera.frame_rate_hz", "must be in [0.5, 120] Hz, got nan")`` and the like.
    """
    try:
        error = jsonschema.exceptions.best_match(_VALIDATOR.iter_errors(data))
    except ValueError as failure:  # jsonschema could not repr an integer of > 4300 digits
        return field_path([]), str(failure).splitlines()[0][:200]
    if error is None:
        return None
    error = _deepest(error)
    parts, value, keyword, schema = list(error.absolute_path), error.instance, error.validator, error.schema
    if keyword == "additionalProperties":
        parts, words = _unknown_field(error)
    elif keyword == "required":
        missing = next(k for k in error.validator_value if k not in value)
        parts, words = [*parts, missing], "required field missing"
    elif keyword in ("type", "anyOf"):
        scalar = value is None or isinstance(value, (bool, int, float, str))
        got = quote(value) if scalar else type(value).__name__
        if isinstance(value, str) and keyword == "type" and _parses_as_number(value):
            got += " (a number in quotes is text)"
        words = f"expected {_type_words(error)}, got {got}"
    elif keyword == "enum":
        words = f"unknown {schema.get('title', 'value')} {quote(value)} (known: {', '.join(schema['enum'])})"
    elif keyword in ("minimum", "maximum"):
        unit = _UNITS.get(str(parts[-1]) if parts and isinstance(parts[-1], str) else str(parts[-2]), "")
        words = f"must be in {span(schema['minimum'], schema['maximum'], unit)}, got {quote(value)}"
    elif keyword in ("minItems", "maxItems"):
        words = (f"expected {schema['description']}, got {len(value)} entries" if "description" in schema
                 else f"at most {error.validator_value} entries, got {len(value)}")
    elif "description" in schema:  # a pattern or a length: the field's words say what it expects
        words = f"expected {schema['description']}, got {quote(value)}"
    else:
        words = f"fails the schema's {keyword!r}, got {quote(value)}"
    return field_path(parts), words


#: The unit a range's message quotes, by field name (a list item by its list's name).
_UNITS = {"domain_id": "", "frame_rate_hz": "Hz", "rate_hz": "Hz", "camera_stale_s": "s", "odometry_stale_s": "s",
          "startup_s": "s", "clock_jump_back_s": "s", "max_age_s": "s", "max_vx": "m/s", "monocular_max_vx": "m/s",
          "max_wz": "rad/s", "fx": "px", "fy": "px", "cx": "px", "cy": "px", "width": "px", "height": "px",
          "image_size": "px", "xyz": "m", "rpy": "rad"}
