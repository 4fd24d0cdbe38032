"""Suite files: which worlds, seeds, trees, patterns, detectors and VLM profiles to judge a mission on.

Why: a success rate means something only when everyone can say what it was measured on.
A suite file names it all in one place (YAML, validated against :data:`SUITE_SCHEMA` with
``jsonschema``, so a mistake is one line naming the field), and :func:`expand` turns it
into the cross product of episodes, each with stable coordinates and a key that a rerun
uses to skip what is done.

Schema (every field but ``name`` and ``worlds`` has a default)::

    name: smoke                      # str, required: names the run
    description: "..."
    worlds:                          # required, non-empty; each item is ONE of:
      - scenario: ball_in_view       #   a registered scenario
      - file: my_world.yaml          #   a scenario file (relative to the suite file)
      - generate:                    #   generated worlds (sim/scenarios/generated.py)
          seeds: {start: 0, stop: 20}  # or a list of ints; stop is exclusive
          arena: [8, 10]             # metres, a number or [lo, hi]
          distractors: [1, 4]        # count, inclusive
          distractor_kinds: [ball, bottle, cup, suitcase]   # a kind listed twice is drawn twice as often
          colours: [red, blue, green, yellow, purple, orange, white]
          obstacles: [0, 1]          # crates, inclusive
          goal_distance: [1.5, 6.0]  # metres from the start
          goal: 1.0                  # probability of a goal (true = 1, false = 0)
          goal_class: sports ball
          goal_size: 1.0             # scale factor, a number or [lo, hi]
          occluded: 0.0              # probability a crate hides the goal from the start
          near_wall: 0.0             # probability the goal stands by a wall
          layout: open               # open, behind_crate, against_wall, behind_two_crates, corner, two_room
          success_radius_m: 1.0
          time_limit_s: 180
        family: colour               # any item: the report's world family
                                     # (default: "scenario", "file", or "generated")
    seeds: [0]                       # episode seeds (robot, detector, VLM noise): list or {start, stop}
    trees: [trees.missions:find_object]
    patterns: [sequential]           # default: the settings' default; null: pass no pattern (a tree without one)
    detectors: [yolo-auto]           # yolo-auto (the fastest backend that agrees with fp32 here), yolo,
                                     # yolo-int8, yolo-openvino(-int8), yolo-opencv, truth, or a model path
    vlm_profiles: [default]          # "default" passes no profile to the simulated VLM
    vlm_options: {}                  # further SimulatedVlm options, for every episode
    args: {}                         # further tree arguments, for every episode
    limits: {wall_s: 600, memory_mb: 6144}   # per episode: wall clock, address space (0: none)

Bounds (:mod:`treehound.evaluation.suite_checks`; every one refused in one line before any
episode runs): the file is read by the scenario files' bounded loader
(:mod:`sim.scenario_file`: 256 KiB, 20,000 YAML nodes with aliases expanded, 100 aliases,
32 levels, YAML 1.2 floats, so ``1e3`` is a number); no NaN anywhere; at most 10,000 seeds in
a ``seeds`` list or range, each in [0, 2**63 - 1]; at most 10,000 worlds and 100,000 episodes;
at most 100 trees, patterns, detectors and VLM profiles; generated-world knobs within
``sim.scenarios.generated.KNOB_RANGES`` (arena sides [3, 40] m, distractors [0, 40], crates
[0, 20], goal distance [0, 60] m, goal size (0, 20]); ``wall_s`` in (0, 86400]; ``memory_mb``
0 or in [256, 1048576] and not above the host's hard address-space limit; every detector,
VLM profile and option, tree and argument one the episodes accept.

The shipped suites (``smoke``, ``generalise``, ``hard``, ``agreeing``) live beside this module and are
named without a path: ``treehound eval smoke``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Optional, Sequence

import jsonschema

from sim.scenario_file import ScenarioFileError, read_scenario_data
from sim.scenarios import Scenario, ScenarioError, get_scenario, load_scenario_file, scenario_from_dict
from sim.scenarios.generated import WorldError, WorldKnobs, generate_world
from sim.scenarios.schema_errors import field_path, first_error, one_line
from treehound.evaluation import suite_checks as checks
from treehound.evaluation.suite_checks import DEFAULT_PROFILE, MAX_LISTED, MAX_SEED, MAX_SEEDS, SuiteError

SUITES_DIR = Path(__file__).resolve().parent / "suites"
#: A suite's detector unless it names one: the shipped model on this machine's fastest agreeing backend.
AUTO_DETECTOR = "yolo-auto"
DEFAULT_TREE = "trees.missions:find_object"

_range = {"oneOf": [{"type": "number", "minimum": 0},
                    {"type": "array", "items": {"type": "number", "minimum": 0}, "minItems": 2, "maxItems": 2}]}
_int_range = {"oneOf": [{"type": "integer", "minimum": 0},
                        {"type": "array", "items": {"type": "integer", "minimum": 0}, "minItems": 2, "maxItems": 2}]}
_probability = {"oneOf": [{"type": "boolean"}, {"type": "number", "minimum": 0, "maximum": 1}]}
_seed = {"type": "integer", "minimum": 0, "maximum": MAX_SEED}
_seeds = {"oneOf": [
    {"type": "array", "items": _seed, "minItems": 1, "maxItems": MAX_SEEDS, "uniqueItems": True},
    {"type": "object", "additionalProperties": False, "required": ["start", "stop"],
     "properties": {"start": _seed, "stop": {**_seed, "minimum": 1}}},
]}
_text = {"type": "string", "minLength": 1, "maxLength": 1000}
_strings = {"type": "array", "items": _text, "minItems": 1, "maxItems": MAX_LISTED, "uniqueItems": True}
#: Distractor kinds may repeat: a kind listed twice is drawn twice as often.
_kinds = {"type": "array", "items": _text, "minItems": 1}
_label = {"type": "string", "pattern": "^[A-Za-z0-9_.-]+$", "maxLength": 64}

#: The suite file's JSON Schema (draft 2020-12).
SUITE_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "type": "object",
    "additionalProperties": False,
    "required": ["name", "worlds"],
    "properties": {
        "name": _label,
        "description": {"type": "string", "maxLength": 1000},
        "worlds": {"type": "array", "minItems": 1, "items": {
            "type": "object",
            "additionalProperties": False,
            "properties": {
                "scenario": _text,
                "file": _text,
                "family": _label,
                "generate": {
                    "type": "object", "additionalProperties": False, "required": ["seeds"],
                    "properties": {
                        "seeds": _seeds, "arena": _range, "distractors": _int_range,
                        "distractor_kinds": _kinds, "colours": _strings, "obstacles": _int_range,
                        "goal_distance": _range, "goal": _probability, "goal_class": _text,
                        "goal_size": _range, "occluded": _probability, "near_wall": _probability, "layout": _text,
                        "success_radius_m": {"type": "number", "exclusiveMinimum": 0},
                        "time_limit_s": {"type": "number", "exclusiveMinimum": 0},
                    },
                },
            },
            "oneOf": [{"required": ["scenario"]}, {"required": ["file"]}, {"required": ["generate"]}],
        }},
        "seeds": _seeds,
        "trees": _strings,
        "patterns": {"type": "array", "minItems": 1, "maxItems": MAX_LISTED, "uniqueItems": True,
                     "items": {"oneOf": [_text, {"type": "null"}]}},
        "detectors": _strings,
        "vlm_profiles": _strings,
        "vlm_options": {"type": "object"},
        "args": {"type": "object"},
        "limits": {"type": "object", "additionalProperties": False, "properties": {
            "wall_s": {"type": "number", "exclusiveMinimum": 0, "maximum": checks.WALL_S_MAX},
            "memory_mb": {"type": "integer", "minimum": 0, "maximum": checks.MEMORY_MB_MAX},
        }},
    },
}


@dataclass(frozen=True)
class World:
    """One world of a suite: its coordinates in the suite and the scenario it builds."""

    id: str
    family: str
    scenario: Scenario
    world_seed: Optional[int] = None
    entry: int = 0  # which item of the suite's ``worlds`` list made it

    @property
    def sha(self) -> str:
        """A short hash of the world's content: a changed layout is a different episode."""
        return hashlib.sha256(repr(self.scenario).encode()).hexdigest()[:12]


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode of a suite, everything a worker needs to run it."""

    suite: str
    world: World
    seed: int
    tree: str
    pattern: Optional[str]
    detector: str
    vlm_profile: str
    args: tuple[tuple[str, Any], ...] = ()
    vlm_options: tuple[tuple[str, Any], ...] = ()
    #: The detector the episode runs when ``detector`` names a choice made once per suite
    #: (``yolo-auto``: the driver measures once and every worker runs what it chose); not part
    #: of the key, so a rerun on another machine resumes the same episodes.
    run_detector: Optional[str] = None

    @property
    def key(self) -> str:
        """Stable identity of the episode within its suite (what resume compares)."""
        return (f"{self.world.id}@{self.world.sha}|seed={self.seed}|tree={self.tree}|pattern={self.pattern}"
                f"|detector={self.detector}|vlm={self.vlm_profile}")

    def coordinates(self) -> dict[str, Any]:
        """The suite coordinates written into the episode's result line."""
        return {"suite": self.suite, "world": self.world.id, "world_sha": self.world.sha,
                "family": self.world.family, "world_seed": self.world.world_seed,
                "has_goal": self.world.scenario.goal is not None, "seed": self.seed, "tree": self.tree,
                "pattern": self.pattern, "detector": self.detector, "vlm_profile": self.vlm_profile}

    def run_vlm_options(self) -> dict[str, Any]:
        """The ``vlm_options`` handed to :func:`sim.episode.run_episode`."""
        options = dict(self.vlm_options)
        if self.vlm_profile != DEFAULT_PROFILE:
            options["profile"] = self.vlm_profile
        return options


@dataclass(frozen=True)
class Suite:
    """A parsed suite file."""

    name: str
    description: str
    worlds: tuple[World, ...]
    seeds: tuple[int, ...]
    trees: tuple[str, ...]
    patterns: tuple[Optional[str], ...]
    detectors: tuple[str, ...]
    vlm_profiles: tuple[str, ...]
    vlm_options: dict = field(default_factory=dict)
    args: dict = field(default_factory=dict)
    wall_s: float = 600.0
    memory_mb: int = 6144
    source: Optional[Path] = None

    def episodes(self) -> list[EpisodeSpec]:
        """Every episode: worlds x seeds x trees x patterns x detectors x VLM profiles, in that order."""
        args = tuple(sorted(self.args.items()))
        vlm_options = tuple(sorted(self.vlm_options.items()))
        return [EpisodeSpec(self.name, world, seed, tree, pattern, detector, profile, args, vlm_options)
                for world in self.worlds for seed in self.seeds for tree in self.trees
                for pattern in self.patterns for detector in self.detectors for profile in self.vlm_profiles]

    def with_overrides(self, vlm_profile: Optional[str] = None, detector: Optional[str] = None,
                       max_worlds: Optional[int] = None) -> "Suite":
        """The same suite with one VLM profile and/or one detector for every episode, and/or
        only its first ``max_worlds`` worlds, shared among the ``worlds`` items in proportion
        to their size (at least one each). The kept episodes have the same keys as in the
        whole suite, so a later full run resumes from them."""
        suite = self
        if max_worlds is not None:
            if max_worlds < 1:
                raise SuiteError(f"max_worlds must be >= 1, got {max_worlds}")
            entries: dict[int, list[World]] = {}
            for world in self.worlds:
                entries.setdefault(world.entry, []).append(world)
            total = len(self.worlds)
            kept = [w for items in entries.values()
                    for w in items[:max(1, round(max_worlds * len(items) / total))]]
            suite = replace(suite, worlds=tuple(kept))
        if vlm_profile is not None:
            checks.check_vlm([vlm_profile], self.vlm_options, where="vlm_profile", indexed=False)
            suite = replace(suite, vlm_profiles=(vlm_profile,))
        if detector is not None:
            checks.check_detectors([detector], where="detector", indexed=False)
            suite = replace(suite, detectors=(detector,))
        return suite


def _where(error: jsonschema.ValidationError) -> str:
    return field_path(error.absolute_path, "suite")


def _body(error: jsonschema.ValidationError) -> str:
    """The words for a schema error: a world item that is not exactly one kind is said so."""
    if error.validator == "oneOf" and error.schema is SUITE_SCHEMA["properties"]["worlds"]["items"]:
        keys = sorted(k for k in ("scenario", "file", "generate") if isinstance(error.instance, dict) and k in error.instance)
        return f"a world is exactly one of 'scenario', 'file' or 'generate' (got {', '.join(keys) or 'none'})"
    return error.message


def _pair(value: Any) -> tuple[float, float]:
    return (value, value) if isinstance(value, (int, float)) else (value[0], value[1])


def knobs_from_dict(data: dict) -> WorldKnobs:
    """The generator knobs of a ``generate:`` block (seeds excluded)."""
    kw: dict[str, Any] = {}
    for name in ("arena", "goal_distance", "goal_size"):  # as given: WorldKnobs bounds them (10**400 too)
        if name in data:
            kw[name] = tuple(_pair(data[name]))
    for name in ("distractors", "obstacles"):
        if name in data:
            kw[name] = tuple(int(v) for v in _pair(data[name]))
    for name in ("distractor_kinds", "colours"):
        if name in data:
            kw[name] = tuple(data[name])
    for name in ("goal", "occluded", "near_wall"):
        if name in data:
            kw[name] = float(data[name])
    for name in ("goal_class", "layout", "success_radius_m", "time_limit_s"):
        if name in data:
            kw[name] = data[name]
    return WorldKnobs(**kw)


def _worlds(items: Sequence[dict], base: Path) -> list[World]:
    worlds: list[World] = []
    for i, item in enumerate(items):
        where = f"worlds[{i}]"
        try:
            if "scenario" in item:
                scenario = get_scenario(item["scenario"]) if Path(item["scenario"]).suffix == "" else None
                if scenario is None:
                    raise SuiteError(f"{where}.scenario: names a registered scenario; use 'file:' for a file")
                worlds.append(World(f"scenario:{scenario.name}", item.get("family", "scenario"), scenario, entry=i))
            elif "file" in item:
                path = Path(item["file"])
                path = path if path.is_absolute() else base / path
                scenario = load_scenario_file(path)
                worlds.append(World(f"file:{item['file']}", item.get("family", "file"), scenario, entry=i))
            else:
                gen = item["generate"]
                knobs = knobs_from_dict(gen)
                family = item.get("family", "generated")
                for seed in checks.seed_list(gen["seeds"], f"{where}.generate.seeds"):
                    data = generate_world(seed, knobs, name=f"{family}_{seed}")
                    worlds.append(World(f"gen:{family}:{seed}", family, scenario_from_dict(data), world_seed=seed,
                                        entry=i))
        except (ScenarioError, WorldError) as error:
            raise SuiteError(f"{where}: {error}") from None
    ids = [w.id for w in worlds]
    duplicates = sorted({i for i in ids if ids.count(i) > 1})
    if duplicates:
        raise SuiteError(f"worlds: listed twice: {', '.join(duplicates)}")
    return worlds


def _patterns(data: dict) -> list[Optional[str]]:
    """The suite's ``patterns``; when it names none, the settings' default pattern."""
    if "patterns" in data:
        return list(data["patterns"])
    from trees.patterns import PatternSettings

    return [PatternSettings().pattern]


def suite_from_dict(data: Any, base: Path = Path("."), source: Optional[Path] = None) -> Suite:
    """Validates a parsed suite mapping and builds the :class:`Suite` (generating its worlds).

    Args:
        data: the parsed YAML.
        base: the folder scenario files are relative to.
        source: the file it came from (kept for the report).

    Raises:
        SuiteError: naming the first offending field.
    """
    try:
        error = first_error(jsonschema.Draft202012Validator(SUITE_SCHEMA), data)
    except ValueError as failure:  # jsonschema's own message could not repr an integer of > 4300 digits
        raise SuiteError(f"suite: {str(failure).splitlines()[0][:200]}") from None
    if error is not None:
        raise SuiteError(one_line(error, _where, _body))
    checks.refuse_nan(data)
    limits = data.get("limits", {})
    checks.check_limits(limits.get("wall_s"), limits.get("memory_mb"))
    seeds = checks.seed_list(data.get("seeds", [0]))
    trees, patterns = tuple(data.get("trees", [DEFAULT_TREE])), tuple(_patterns(data))
    detectors = tuple(data.get("detectors", [AUTO_DETECTOR]))
    vlm_profiles = tuple(data.get("vlm_profiles", [DEFAULT_PROFILE]))
    # Counted before any world is generated: a million worlds is refused in a millisecond.
    for i, item in enumerate(data["worlds"]):
        if "generate" in item:
            checks.check_seeds(item["generate"]["seeds"], f"worlds[{i}].generate.seeds")
    worlds = sum(checks.seed_count(w["generate"]["seeds"]) if "generate" in w else 1 for w in data["worlds"])
    checks.check_counts(worlds, len(seeds), len(trees), len(patterns), len(detectors), len(vlm_profiles))
    checks.check_detectors(detectors)
    checks.check_vlm(vlm_profiles, data.get("vlm_options", {}))
    checks.check_trees(trees, patterns, data.get("args", {}))
    return Suite(
        name=data["name"],
        description=data.get("description", ""),
        worlds=tuple(_worlds(data["worlds"], base)),
        seeds=seeds,
        trees=trees,
        patterns=patterns,
        detectors=detectors,
        vlm_profiles=vlm_profiles,
        vlm_options=dict(data.get("vlm_options", {})),
        args=dict(data.get("args", {})),
        wall_s=float(limits.get("wall_s", 600.0)),
        memory_mb=int(limits.get("memory_mb", 6144)),
        source=source,
    )


def shipped_suites() -> list[str]:
    """Names of the suites that ship with treehound."""
    return sorted(p.stem for p in SUITES_DIR.glob("*.yaml"))


def suite_path(name_or_path: str) -> Path:
    """The file of a shipped suite name, or the path as given."""
    path = Path(name_or_path)
    if path.suffix.lower() not in (".yaml", ".yml") and not path.exists() and (SUITES_DIR / f"{name_or_path}.yaml").is_file():
        return SUITES_DIR / f"{name_or_path}.yaml"
    return path


def load_suite(name_or_path: str) -> Suite:
    """Reads a suite: a shipped name (``smoke``) or a YAML file.

    Raises:
        SuiteError: missing or unreadable file, malformed YAML, or a schema or world error.
    """
    path = suite_path(name_or_path)
    if not path.is_file():
        raise SuiteError(f"suite not found: {name_or_path} (shipped: {', '.join(shipped_suites())}; or a .yaml file)")
    try:  # the scenario files' bounded loader: size, nodes, aliases, depth; YAML 1.2 floats
        data = read_scenario_data(path, what="suite file")
    except ScenarioFileError as error:
        raise SuiteError(str(error)) from None
    try:
        return suite_from_dict(data, base=path.parent, source=path)
    except SuiteError as error:
        raise SuiteError(f"{path.name}: {error}") from None


def canonical_json(value: Any) -> str:
    """JSON with sorted keys and no spaces: one line per record, the same on every machine."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)
