"""Suite checks: every bound and every reference of a suite, before its first episode.

Why: a suite runs hundreds of episodes, each in a child process of its own; a mistake found
by the first of them is found by all of them, and the run ends with a page of identical error
lines and nothing on stderr (an unknown detector, a VLM option nobody reads, ``os:getcwd``
as a tree, a memory limit the host does not allow). So everything a suite names is checked
here, in the driver, without building a robot: counts (seeds, worlds, episodes) before any
world is generated, limits against this host, detectors, simulated-VLM profiles and
options, trees and their arguments (the same :class:`trees.patterns.PatternSettings` check
as ``treehound run`` and Python callers), and the command's ``--workers`` and ``--out``.
Each failure is one :class:`SuiteError` naming the field; the CLI prints it and exits 2.

The bounds (see docs/evaluation.md): at most :data:`MAX_SEEDS` seeds in a ``seeds`` list or
range, seeds in [0, :data:`MAX_SEED`]; :data:`MAX_WORLDS` worlds and :data:`MAX_EPISODES`
episodes a suite; :data:`MAX_LISTED` names in ``trees``, ``patterns``, ``detectors`` and
``vlm_profiles``; ``wall_s`` in (0, :data:`WALL_S_MAX`]; ``memory_mb`` 0 (no limit) or in
[:data:`MEMORY_MB_MIN`, :data:`MEMORY_MB_MAX`] and not above the host's hard address-space
limit; ``--workers`` in [1, :data:`WORKERS_PER_CPU` x the host's CPUs]; no NaN anywhere.
"""

from __future__ import annotations

import inspect
import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional, Sequence

from sim.scenario_file import quote

#: The profile name that means "pass no profile option to the simulated VLM".
DEFAULT_PROFILE = "default"
#: Most seeds in one ``seeds`` list or ``{start, stop}`` range (episode seeds or world seeds).
MAX_SEEDS = 10_000
#: Largest seed (a signed 64-bit integer, what every tool that reads the results can hold).
MAX_SEED = 2 ** 63 - 1
#: Most worlds in a suite (generated ones cost milliseconds to seconds each, before any episode).
MAX_WORLDS = 10_000
#: Most episodes in a suite (the cross product of worlds, seeds, trees, patterns, detectors, profiles).
MAX_EPISODES = 100_000
#: Most names in each of ``trees``, ``patterns``, ``detectors`` and ``vlm_profiles``.
MAX_LISTED = 100
#: Longest wall limit of one episode, seconds (a day, the longest scenario time limit).
WALL_S_MAX = 86_400.0
#: Smallest address-space limit of an episode worker, MB: the worker's imports alone need ~200 MB.
MEMORY_MB_MIN = 256
#: Largest address-space limit of an episode worker, MB (1 TiB).
MEMORY_MB_MAX = 1024 * 1024
#: Most pool workers (episodes at once) per CPU of the host: each is a process that renders.
WORKERS_PER_CPU = 4
#: Context an episode wires itself: never a suite argument (a suite gives data, not objects).
WIRING = ("robot", "detector", "vlm")


class SuiteError(ValueError):
    """A suite file that cannot be read, fails its schema, or names worlds that cannot be built."""


def seed_count(value: Any) -> int:
    """How many seeds a schema-valid ``seeds`` value names, without listing them."""
    return max(0, value["stop"] - value["start"]) if isinstance(value, dict) else len(value)


def check_seeds(value: Any, where: str = "seeds") -> None:
    """Refuses an empty ``{start, stop}`` range, or more than :data:`MAX_SEEDS` seeds.

    Raises:
        SuiteError: naming the field.
    """
    if isinstance(value, dict) and value["stop"] <= value["start"]:
        raise SuiteError(f"{where}: stop ({value['stop']}) must be > start ({value['start']})")
    if seed_count(value) > MAX_SEEDS:
        raise SuiteError(f"{where}: {seed_count(value)} seeds, more than the limit of {MAX_SEEDS}")


def seed_list(value: Any, where: str = "seeds") -> tuple[int, ...]:
    """The seeds of a schema-valid ``seeds`` value: a list, or ``{start, stop}`` (stop exclusive).

    Raises:
        SuiteError: as :func:`check_seeds`.
    """
    check_seeds(value, where)
    return tuple(range(value["start"], value["stop"])) if isinstance(value, dict) else tuple(value)


def refuse_nan(data: Any, where: str = "suite") -> None:
    """Refuses a NaN anywhere in a parsed suite (JSON Schema's bounds let NaN through: every
    comparison with it is false, so ``wall_s: .nan`` passed ``exclusiveMinimum: 0``).

    Raises:
        SuiteError: naming the first NaN's field.
    """
    stack: list[tuple[str, Any]] = [(where, data)]
    seen: set[int] = set()
    while stack:
        path, value = stack.pop()
        if isinstance(value, float) and math.isnan(value):
            raise SuiteError(f"{path}: NaN is not a value")
        if isinstance(value, (dict, list)) and id(value) not in seen:  # shared by YAML aliases: once
            seen.add(id(value))
            items = value.items() if isinstance(value, dict) else enumerate(value)
            stack.extend((f"{path}.{k}" if isinstance(value, dict) else f"{path}[{k}]", v) for k, v in items)


def check_counts(worlds: int, seeds: int, trees: int, patterns: int, detectors: int, profiles: int) -> None:
    """Refuses a suite beyond :data:`MAX_WORLDS` worlds or :data:`MAX_EPISODES` episodes,
    before any world is generated.

    Raises:
        SuiteError: the count and the limit.
    """
    if worlds > MAX_WORLDS:
        raise SuiteError(f"worlds: {worlds} worlds, more than the limit of {MAX_WORLDS}")
    episodes = worlds * seeds * trees * patterns * detectors * profiles
    if episodes > MAX_EPISODES:
        raise SuiteError(f"{worlds} worlds x {seeds} seeds x {trees} trees x {patterns} patterns x {detectors} "
                         f"detectors x {profiles} VLM profiles = {episodes} episodes, more than the limit of "
                         f"{MAX_EPISODES}")


def check_limits(wall_s: Optional[float] = None, memory_mb: Optional[int] = None,
                 names: tuple[str, str] = ("limits.wall_s", "limits.memory_mb")) -> None:
    """Refuses a wall limit outside (0, :data:`WALL_S_MAX`] s, or a memory limit that is not 0
    (none) or a whole number in [:data:`MEMORY_MB_MIN`, :data:`MEMORY_MB_MAX`] MB.

    Args:
        wall_s, memory_mb: the limits (None: not given).
        names: how the caller names them (``--wall-limit``, ``--memory-mb`` at the command line).

    Raises:
        SuiteError: naming the limit.
    """
    if wall_s is not None:
        if isinstance(wall_s, bool) or not isinstance(wall_s, (int, float)) or not 0 < wall_s <= WALL_S_MAX:
            raise SuiteError(f"{names[0]} must be in (0, {WALL_S_MAX:g}] seconds, got {quote(wall_s)}")
    if memory_mb is not None:
        whole = isinstance(memory_mb, int) and not isinstance(memory_mb, bool)
        if not whole or not (memory_mb == 0 or MEMORY_MB_MIN <= memory_mb <= MEMORY_MB_MAX):
            raise SuiteError(f"{names[1]} must be 0 (no limit) or in [{MEMORY_MB_MIN}, {MEMORY_MB_MAX}] MB, "
                             f"got {quote(memory_mb)}")


def check_host_memory(memory_mb: int, name: str = "limits.memory_mb") -> None:
    """Refuses a memory limit above this host's hard address-space limit (``ulimit -Hv``): a
    worker may lower its limit but never raise it, so every episode would fail with
    ``not allowed to raise maximum limit``.

    Raises:
        SuiteError: the limit and the host's.
    """
    try:
        import resource
    except ImportError:  # no rlimits on this platform: the worker sets none either
        return
    hard = resource.getrlimit(resource.RLIMIT_AS)[1]
    if memory_mb > 0 and hard != resource.RLIM_INFINITY and memory_mb * 1024 * 1024 > hard:
        raise SuiteError(f"{name} {memory_mb} MB is above this host's hard address-space limit of "
                         f"{hard // (1024 * 1024)} MB (ulimit -Hv); lower it, or 0 to keep the host's")


def max_workers() -> int:
    """The most pool workers this host allows (:data:`WORKERS_PER_CPU` per CPU)."""
    return WORKERS_PER_CPU * (os.cpu_count() or 1)


def check_workers(workers: Any, name: str = "--workers") -> None:
    """Refuses fewer than 1 worker, or more than :func:`max_workers`.

    Raises:
        SuiteError: the bounds.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise SuiteError(f"{name} must be >= 1, got {quote(workers)}")
    if workers > max_workers():
        raise SuiteError(f"{name} must be at most {max_workers()} ({WORKERS_PER_CPU} per CPU of this host's "
                         f"{os.cpu_count() or 1}), got {workers}")


def check_out_dir(path: Path, name: str = "--out", files: Sequence[str] = ()) -> None:
    """Refuses, before any work, a run folder that is not (and cannot become) a writable
    directory, or whose result files are not files (``--out /dev/null``, ``--out a_file``).

    Args:
        path: the folder.
        name: how the caller names it.
        files: names the run writes in the folder; each must be a regular file where it exists.

    Raises:
        SuiteError: what is in the way.
    """
    if path.exists() and not path.is_dir():
        raise SuiteError(f"{name} {path}: exists and is not a directory")
    existing = path
    while not existing.exists() and existing.parent != existing:
        existing = existing.parent
    if not existing.is_dir():
        raise SuiteError(f"{name} {path}: {existing} is not a directory")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise SuiteError(f"{name} {path}: {existing} is not writable")
    for file in files:
        target = path / file
        if target.exists() and not target.is_file():
            raise SuiteError(f"{name} {path}: {target} exists and is not a file")


def check_detectors(detectors: Iterable[str], where: str = "detectors", indexed: bool = True) -> None:
    """Refuses a detector the episodes would refuse (:func:`sim.episode.check_detector`).

    Args:
        detectors: the names.
        where: the field (or the command-line flag) that names them.
        indexed: name each by its position (``detectors[1]``).

    Raises:
        SuiteError: naming the detector.
    """
    from sim.episode import check_detector

    names = list(detectors)
    for i, name in enumerate(names):
        try:
            check_detector(name)
        except ValueError as error:
            raise SuiteError(f"{where}[{i}]: {error}" if indexed else f"{where}: {error}") from None


def check_vlm(profiles: Iterable[str], options: Mapping[str, Any], where: str = "vlm_profiles",
              indexed: bool = True) -> None:
    """Refuses a simulated-VLM profile or option the episodes would refuse, for every profile
    with the suite's options (an option may be right for one profile only: the ideal profile
    answers in the canonical format).

    Raises:
        SuiteError: ``vlm_profiles[0]: unknown simulated VLM profile 'x' (known: ...)`` or
            ``vlm_options: unknown simulated VLM option 'x' (known: ...)``.
    """
    from sim.episode import sim_vlm_options
    from sim.sim_vlm import PROFILES, SimulatedVlm

    if "profile" in options:
        raise SuiteError("vlm_options.profile: name the profiles in vlm_profiles")
    for i, profile in enumerate(profiles):
        label = f"{where}[{i}]" if indexed else where
        if profile != DEFAULT_PROFILE and profile not in PROFILES:
            raise SuiteError(f"{label}: unknown simulated VLM profile {quote(profile)} (known: {DEFAULT_PROFILE}, "
                             f"{', '.join(PROFILES)})")
        given = {**options, **({} if profile == DEFAULT_PROFILE else {"profile": profile})}
        try:
            SimulatedVlm.check_options(**sim_vlm_options(given))
        except ValueError as error:
            raise SuiteError(f"vlm_options (with the {profile} profile): {error}") from None


def check_trees(trees: Sequence[str], patterns: Sequence[Optional[str]], args: Mapping[str, Any]) -> None:
    """Refuses a tree the episodes would refuse before calling it, and arguments it would refuse.

    The ``args`` that are settings go through
    :meth:`trees.patterns.PatternSettings.from_mapping` (strict) with each pattern, as
    ``find_object`` does with them (for another tree, the settings it takes by name), so every
    setting's type and range is checked here; then each tree is checked by
    :func:`trees.loader.check_factory` (a module or file that exists, a function that can be
    a mission factory, ``args`` and ``pattern`` it takes, nothing required missing).

    Raises:
        SuiteError: ``trees[0]: ...`` or ``patterns/args: ...`` (the settings' own words).
    """
    from sim.episode import EPISODE_CONTEXT
    from trees.loader import TreeLoadError, check_factory, resolve
    from trees.missions import find_object
    from trees.patterns import PatternSettings

    wired = [k for k in args if k in WIRING]
    if wired:
        raise SuiteError(f"args.{wired[0]}: the episode wires its {wired[0]}; it is not an argument")
    given = [p for p in patterns if p is not None]
    for i, spec in enumerate(trees):
        try:
            factory = resolve(spec)
        except TreeLoadError as error:
            raise SuiteError(f"trees[{i}]: {error}") from None
        except SystemExit as stop:
            raise SuiteError(f"trees[{i}]: importing {spec} called sys.exit({stop.code!r})") from None
        if factory is find_object:  # its **overrides are the settings: every other argument is one
            explicit = _parameters(find_object) - set(PatternSettings.names())
            settings, runs = {k: v for k, v in args.items() if k not in explicit}, list(patterns)
        else:
            settings = {k: v for k, v in args.items()
                        if k in PatternSettings.names() and k != "pattern" and k in _parameters(factory)}
            runs = [None] if settings else []
        for pattern in runs:
            try:
                PatternSettings.from_mapping({**settings, **({} if pattern is None else {"pattern": pattern})},
                                             strict=True)
            except ValueError as error:
                raise SuiteError(f"patterns/args: {error}") from None
        try:
            check_factory(spec, factory, EPISODE_CONTEXT, {**args, **({"pattern": given[0]} if given else {})})
        except TreeLoadError as error:
            hint = " (patterns: [null] runs a tree without one)" if given and "'pattern'" in str(error) else ""
            raise SuiteError(f"trees[{i}]: {error}{hint}") from None


def _parameters(factory: Any) -> set[str]:
    """The keyword names a factory takes (its ``keyword_names`` included)."""
    from trees.loader import KEYWORDS_ATTRIBUTE

    names = set(getattr(factory, KEYWORDS_ATTRIBUTE, ()))
    try:
        names.update(inspect.signature(factory).parameters)
    except (TypeError, ValueError):
        pass
    return names
