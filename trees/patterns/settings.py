"""The settings of a find mission: one dataclass, checked once, whoever gives them.

Why: the same knobs reach a mission three ways — ``treehound run --pattern ... --arg
max_speed=0.3``, a suite file's ``patterns:`` and ``args:``, and a Python caller of
``trees.missions.find_object`` (or the commander). Each used to be checked (or not) where it
arrived; here they are one frozen dataclass that declares each setting's name, default and
type once, whose construction is the check, and whose :meth:`PatternSettings.from_mapping`
converts what arrives as text or loosely typed values (``"0.3"``) the same way for every
caller, so a bad value is refused with the same words everywhere, before anything is built
or moves. Nothing else restates a default: whoever needs one reads it here.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any, Mapping, get_type_hints

from perception.control import ServoGains
from perception.params import require_finite, require_non_negative, require_positive
from trees.patterns.registry import check_pattern_name


@dataclass(frozen=True)
class PatternSettings:
    """How a find mission searches, approaches and verifies.

    Attributes:
        pattern: the hybrid pattern used with a query (a name in ``trees.patterns.registry``).
        budget_s: robot seconds before the mission fails (robot stopped).
        stop_distance_m: planar distance from the base to the target's surface to stop at.
        max_speed: servo clamp on forward speed, m/s.
        max_yaw_rate: servo clamp on yaw rate, rad/s.
        detect_rate_hz: detector rate in robot-clock Hz.
        vlm_rate_hz: VLM locate rate of the parallel and adaptive patterns.
        scan_yaw_rate: rad/s of the in-place scan (its sign sets the direction).
        min_score: detections below this score are ignored.
        memory_local_budget_s: memory-first: robot seconds for going to and looking at the
            recalled place.
        memory_stop_short_m: memory-first: how far from the recalled point the robot stops.
        memory_goal_radius_m: memory-first: at the recalled place, only candidates this near
            it count.

    Raises:
        ValueError: an unknown pattern or an impossible value (``"budget_s must be > 0, got -5"``).
            Values from outside (text, YAML, keywords) go through :meth:`from_mapping`, which
            converts them first.
    """

    pattern: str = "sequential"
    budget_s: float = 150.0
    stop_distance_m: float = 0.65
    max_speed: float = 0.4
    max_yaw_rate: float = 1.0
    detect_rate_hz: float = 10.0
    vlm_rate_hz: float = 0.3
    scan_yaw_rate: float = 0.6
    min_score: float = 0.35
    memory_local_budget_s: float = 60.0
    memory_stop_short_m: float = 1.5
    memory_goal_radius_m: float = 0.8

    def __post_init__(self) -> None:
        check_pattern_name(self.pattern)
        for name in ("budget_s", "memory_local_budget_s"):
            require_positive(name, getattr(self, name))
            require_finite(name, getattr(self, name))
        for name in ("max_speed", "max_yaw_rate", "detect_rate_hz", "vlm_rate_hz", "memory_stop_short_m",
                     "memory_goal_radius_m"):
            require_positive(name, getattr(self, name))
        require_non_negative("stop_distance_m", self.stop_distance_m)
        require_non_negative("min_score", self.min_score)
        if require_finite("scan_yaw_rate", self.scan_yaw_rate) == 0.0:
            raise ValueError(f"scan_yaw_rate must be a non-zero number, got {self.scan_yaw_rate!r}")

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The settings' names, as ``--arg`` keys, suite ``args`` keys and keyword arguments."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def coerce(cls, name: str, value: Any) -> Any:
        """``value`` converted to the type of the setting ``name``: ``"0.3"`` and ``3`` become floats.

        A number may be given as a number or as its text (``"1e3"``); a boolean is refused for a
        number (``True`` is 1 to Python, but ``budget_s=true`` is a mistake). The range checks,
        and the pattern's name, are the constructor's.

        Raises:
            ValueError: one line, ``"budget_s: expected a number, got True"``, or an unknown
                name with the known names listed.
        """
        kind = _types(cls).get(name)
        if kind is None:
            raise ValueError(f"unknown setting {name!r} (known: {', '.join(cls.names())})")
        if kind is str:  # the pattern: the constructor checks it is a registered name
            return value
        if isinstance(value, str):
            try:
                return float(value.strip())
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{name}: expected a number, got {value!r:.60}")
        return float(value)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], base: "PatternSettings | None" = None,
                     strict: bool = False) -> "PatternSettings":
        """The settings ``values`` names over ``base`` (default: the defaults), each converted by
        :meth:`coerce`; other keys are ignored, or with ``strict`` refused.

        Raises:
            ValueError: as :meth:`coerce` and the constructor (an unknown key with ``strict``).
        """
        own = {k: cls.coerce(k, v) for k, v in values.items() if strict or k in cls.names()}
        return replace(base, **own) if base is not None else cls(**own)

    def gains(self) -> ServoGains:
        """The servo's clamps."""
        return ServoGains(max_vx=self.max_speed, max_wz=self.max_yaw_rate)


def setting_default(name: str) -> Any:
    """The default of the setting ``name``, for a building block called without it."""
    return getattr(PatternSettings(), name)


def _types(cls: type) -> dict[str, type]:
    """Each setting's declared type (the annotations are strings under ``from __future__``)."""
    hints = get_type_hints(cls)
    return {f.name: hints[f.name] for f in fields(cls)}
