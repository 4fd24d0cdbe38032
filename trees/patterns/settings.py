"""The settings of a find mission: one dataclass, checked once, whoever gives them.

Why: the same knobs reach a mission three ways — ``treehound run --pattern ... --arg
max_speed=0.3``, a suite file's ``patterns:`` and ``args:``, and a Python caller of
``trees.missions.find_object`` (or the commander). Each used to be checked (or not) where it
arrived; here they are one frozen dataclass that declares each setting's name, default, type,
unit, meaning and range once, whose construction is the check, and whose
:meth:`PatternSettings.from_mapping` converts what arrives as text or loosely typed values
(``"0.3"``) the same way for every caller, so a bad value is refused with the same words
everywhere, before anything is built or moves. Nothing else restates a default: whoever needs
one reads it here.

Each range is where the setting still means what its name says on a mobile base that finds
an object and stops in front of it; outside it the value is a mistake, not a preference
(``stop_distance_m=1e9`` "reaches" a target wherever it is first seen and ends in a false
success, ``budget_s=1e-300`` fails at the first tick). NaN and infinity are outside every range.
:func:`settings_table` writes the ranges out for the documentation (docs/architecture.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from numbers import Real
from typing import Any, Mapping, Optional, get_type_hints

from perception.control import ServoGains
from perception.params import require_between, require_number, short_repr, span
from trees.patterns.registry import check_pattern_name


#: m/s^2 the approach to a recalled place brakes at: about a twentieth of g, a gentle stop for
#: an indoor base (and well inside what a differential drive's wheels hold without slipping).
RECALLED_BRAKE_DECEL = 0.4


@dataclass(frozen=True)
class SettingRange:
    """The documented range of one numeric setting: a closed interval.

    Attributes:
        low, high: the ends, both included (of the magnitude when ``either_sign``).
        unit: the unit, as the documentation and the messages write it (``""`` for a ratio).
        either_sign: the sign is a direction (the scan turns either way) and the magnitude is
            in ``[low, high]``.
    """

    low: float
    high: float
    unit: str = ""
    either_sign: bool = False

    def check(self, name: str, value: Any) -> float:
        """``value`` as a float if it is in the range.

        Raises:
            ValueError: ``"max_speed must be in [0.05, 1.5] m/s, got 1000000000.0"`` (a boolean
                or a non-number: ``"max_speed must be a number, got True"``).
        """
        if not self.either_sign:
            return require_between(name, value, self.low, self.high, self.unit)
        number = require_number(name, value)
        if not self.low <= abs(number) <= self.high:  # NaN fails too
            raise ValueError(f"{name} must be a non-zero number of magnitude in {span(self.low, self.high, self.unit)} "
                             f"(the sign sets the direction), got {short_repr(value)}")
        return number

    def text(self) -> str:
        """``"[0.3, 1.5] m"``; ``"±[0.1, 2] rad/s"`` when either sign is allowed."""
        return ("±" if self.either_sign else "") + span(self.low, self.high, self.unit)


def _setting(default: float, low: float, high: float, unit: str, meaning: str, either_sign: bool = False) -> Any:
    """A numeric field with its range and meaning (read by the checks and :func:`settings_table`)."""
    return field(default=default, metadata={"range": SettingRange(low, high, unit, either_sign), "meaning": meaning})


#: The ways a search may pick its next view (the ``search`` setting).
SEARCHES = ("explore", "vantage")


@dataclass(frozen=True)
class PatternSettings:
    """How a find mission searches, approaches and verifies.

    Attributes:
        pattern: the hybrid pattern used with a query (a name in ``trees.patterns.registry``).
        others: each numeric setting is declared below with its default, unit, range and
            meaning (the field's ``metadata``; :func:`setting_range`, :func:`settings_table`).

    Raises:
        ValueError: an unknown pattern or a value outside its range (``"budget_s must be in
            [1, 86400] s, got -5.0"``). Values from outside (text, YAML, keywords) go through
            :meth:`from_mapping`, which converts them first.
    """

    pattern: str = field(default="sequential", metadata={
        "meaning": "the hybrid pattern used with a query (how the detector and the VLM share the work)"})
    search: str = field(default="explore", metadata={
        "choices": SEARCHES,
        "meaning": "how the search picks where to look from next: `explore` chooses, on the map of what the "
                   "camera has seen, the reachable pose that shows the most unseen floor and ends when every "
                   "reachable place is seen; `vantage` goes round the mission's fixed vantage points (a baseline)"})
    seen_range_m: float = _setting(
        3.0, 0.5, 8.0, "m", "explore: floor within this range of the camera counts as seen (where the object "
        "looked for would be noticed); beyond 8 m depth is not trusted")
    vlm_seen_range_m: float = _setting(
        2.5, 0.5, 8.0, "m", "explore, where the VLM alone searches (`vlm_only`): the seen range; shorter than "
        "`seen_range_m`, since the VLM looks at one frame in several and misses small, far objects more often "
        "(a ball 0.2 m across is about 16 px at 2.5 m in a 320x240 frame)")
    budget_s: float = _setting(
        150.0, 1.0, 86400.0, "s", "robot seconds before the mission fails (robot stopped); at least a second, at "
        "most a day (a scenario's longest time limit)")
    stop_distance_m: float = _setting(
        0.65, 0.3, 1.5, "m", "planar distance from the base to the target's surface to stop at: not inside the "
        "base's footprint (0.3 m), and near enough to be in front of the target and judge it close up")
    max_speed: float = _setting(
        0.4, 0.05, 1.5, "m/s", "servo clamp on forward speed (the base clamps further to its own limit); 1.5 m/s, "
        "a brisk walk, is faster than a base should close in on an object it has to stop in front of")
    max_yaw_rate: float = _setting(
        1.0, 0.1, 3.0, "rad/s", "servo clamp on yaw rate (and on driving to a remembered place)")
    detect_rate_hz: float = _setting(
        10.0, 2.0, 100.0, "Hz", "detector rate on the robot clock; below 2 Hz frames come further apart than the "
        "approach's 0.5 s freshness check allows, above 100 Hz faster than cameras deliver them")
    vlm_rate_hz: float = _setting(
        0.3, 0.01, 10.0, "Hz", "VLM locate rate of the parallel and adaptive patterns (and the VLM's scan "
        "speed); at most one request a tick of the 10 Hz driver")
    scan_yaw_rate: float = _setting(
        0.6, 0.1, 2.0, "rad/s", "yaw rate of the in-place scan, its sign the direction; below 0.1 rad/s one turn "
        "takes over a minute, 2 rad/s is the simulated base's own limit", either_sign=True)
    min_score: float = _setting(0.35, 0.0, 1.0, "", "detections below this score are ignored")
    memory_local_budget_s: float = _setting(
        60.0, 1.0, 86400.0, "s", "memory-first: robot seconds for going to and looking at the recalled place, on "
        "top of `budget_s` (the full search has the whole budget from its start)")
    memory_stop_short_m: float = _setting(
        1.5, 0.5, 5.0, "m", "memory-first: how far from the recalled point the robot stops, so that what is "
        "near it is in view (not on it, not so far that a small object is a few pixels)")
    memory_goal_radius_m: float = _setting(
        0.8, 0.2, 5.0, "m", "memory-first: at the recalled place, only candidates this near it count (wider "
        "than a depth error, narrower than a room)")
    memory_approach_speed: float = _setting(
        0.8, 0.05, 1.5, "m/s", "memory-first: top forward speed of the drive to the recalled place and towards "
        "the candidate there, braking on a deceleration curve to the stop (never below `max_speed`; the base "
        "clamps to its own limit)")

    def __post_init__(self) -> None:
        check_pattern_name(self.pattern)
        if self.search not in SEARCHES:
            raise ValueError(f"unknown search {self.search!r} (known: {', '.join(SEARCHES)})")
        for f in fields(self):
            if "range" in f.metadata:  # a float, whatever number was given (frozen: set through object)
                object.__setattr__(self, f.name, f.metadata["range"].check(f.name, getattr(self, f.name)))

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The settings' names, as ``--arg`` keys, suite ``args`` keys and keyword arguments."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def coerce(cls, name: str, value: Any) -> Any:
        """``value`` converted to the type of the setting ``name`` and checked against its range:
        ``"0.3"`` and ``3`` become floats.

        A number may be given as a number or as its text (``"1e3"``); a boolean is refused for a
        number (``True`` is 1 to Python, but ``budget_s=true`` is a mistake). The pattern's
        name is the constructor's to check.

        Raises:
            ValueError: one line, ``"budget_s: expected a number, got True"``,
                ``"max_speed must be in [0.05, 1.5] m/s, got 1000000000.0"``, or an unknown
                name with the known names listed.
        """
        kind = _types(cls).get(name)
        if kind is None:
            raise ValueError(f"unknown setting {name!r} (known: {', '.join(cls.names())})")
        if kind is str:  # the pattern and the search: the constructor checks the name
            return value
        if isinstance(value, str):
            try:
                value = float(value.strip())
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, Real):
            raise ValueError(f"{name}: expected a number, got {value!r:.60}")
        return setting_range(name).check(name, value)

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

    def recalled_gains(self) -> ServoGains:
        """The servo's clamps towards the candidate at a memory-first mission's recalled place.

        Why faster there: the blind approach keeps to ``max_speed`` because its candidate is
        a guess that the mid-range question may turn down, and a slow approach costs little
        while the VLM answers. A candidate where memory saw the object is a good bet, so the
        robot cruises in and brakes on a curve (``perception.control.braking_speed``) that
        still stops it at the stop distance. The obstacle rule's detour keeps ``max_speed``.
        """
        return ServoGains(max_vx=self.max_speed, max_wz=self.max_yaw_rate,
                          cruise_vx=max(self.max_speed, self.memory_approach_speed), brake_decel=RECALLED_BRAKE_DECEL)


def setting_default(name: str) -> Any:
    """The default of the setting ``name``, for a building block called without it."""
    return getattr(PatternSettings(), name)


def setting_range(name: str) -> Optional[SettingRange]:
    """The range of the numeric setting ``name`` (None for the pattern, whose range is the registry)."""
    return {f.name: f.metadata.get("range") for f in fields(PatternSettings)}[name]


def settings_table() -> str:
    """Every setting as a Markdown table: name, default, range, unit, meaning (for the docs)."""
    from trees.patterns import PATTERNS  # the built-in ones: the package registers them on import

    rows = ["| setting | default | range | unit | meaning |", "|---|---|---|---|---|"]
    for f in fields(PatternSettings):
        spec: Optional[SettingRange] = f.metadata.get("range")
        if "choices" in f.metadata:
            rows.append(f"| `{f.name}` | `{f.default}` | {', '.join(f'`{c}`' for c in f.metadata['choices'])} | | "
                        f"{f.metadata['meaning']} |")
        elif spec is None:
            rows.append(f"| `{f.name}` | `{f.default}` | {', '.join(f'`{p}`' for p in PATTERNS)} or a registered "
                        f"pattern | | {f.metadata['meaning']} |")
        else:
            shown = ("±" if spec.either_sign else "") + span(spec.low, spec.high)
            rows.append(f"| `{f.name}` | {f.default:g} | {shown} | {spec.unit or '-'} | {f.metadata['meaning']} |")
    return "\n".join(rows) + "\n"


def _types(cls: type) -> dict[str, type]:
    """Each setting's declared type (the annotations are strings under ``from __future__``)."""
    hints = get_type_hints(cls)
    return {f.name: hints[f.name] for f in fields(cls)}
