"""The named worlds: YAML files in ``sim/worlds/``, read by the same loader as a user's scenario file.

Why: the scenarios the test suite and the README name are data, not code; each is a file a
person can read, copy and edit into their own world, and each passes the same size, YAML
and range checks as any other file (:mod:`sim.scenario_file`, :mod:`sim.scenarios.validate`).
Adding a named world is adding ``sim/worlds/<name>.yaml`` and its name to :data:`NAMED_WORLDS`
(SIMULATION configuration).
"""

from __future__ import annotations

from pathlib import Path

from sim.scenario_file import ScenarioFileError, read_scenario_data
from sim.scenarios.schema import Scenario, ScenarioError
from sim.scenarios.validate import load_scenario_file, scenario_from_dict

#: Where the named worlds' files are (package data).
WORLDS_DIR = Path(__file__).resolve().parent.parent / "worlds"
#: The named worlds, in the order ``treehound scenarios`` lists them; each is ``WORLDS_DIR/<name>.yaml``.
NAMED_WORLDS = (
    "ball_in_view",
    "ball_behind_robot",
    "ball_far",
    "no_ball",
    "red_among_distractors",
    "extinguisher_in_room",
    "only_blue_ball",
    "red_among_distractors_revisit",
    "red_ball_moved",
    "ball_behind_obstacle",
)

_REGISTRY: dict[str, dict] = {}
_loaded = False


def _read_world(name: str) -> dict:
    """One named world's mapping, read from its file within the file limits.

    Raises:
        ScenarioError: the file is missing, unreadable, not a mapping or names another world.
    """
    path = WORLDS_DIR / f"{name}.yaml"
    try:
        data = read_scenario_data(path)
    except ScenarioFileError as error:
        raise ScenarioError(str(error)) from None
    if not isinstance(data, dict) or data.get("name") != name:
        raise ScenarioError(f"{path}: expected a scenario mapping named {name!r}")
    return data


def _registry() -> dict[str, dict]:
    """The registry, the named worlds read on first use (so importing this module reads no file)."""
    global _loaded
    if not _loaded:
        _REGISTRY.update({name: _read_world(name) for name in NAMED_WORLDS})
        _loaded = True
    return _REGISTRY


def scenario_names() -> list[str]:
    """Names of the registered scenarios."""
    return list(_registry())


def get_scenario(name_or_path: str) -> Scenario:
    """A registered scenario by name, or one loaded from a ``.yaml``/``.yml``/``.json`` path.

    Raises:
        ScenarioError: for an unknown name (listing the known ones) or a bad file.
    """
    if name_or_path in _registry():
        return scenario_from_dict(_registry()[name_or_path])
    if Path(name_or_path).suffix.lower() in (".yaml", ".yml", ".json") or Path(name_or_path).exists():
        return load_scenario_file(name_or_path)
    raise ScenarioError(f"unknown scenario {name_or_path!r} (known: {', '.join(_registry())}; "
                        "or give a .yaml/.json file)")


def scenario_definition(name: str) -> dict:
    """A deep copy of a registered scenario's definition (the mapping a file would hold).

    Raises:
        ScenarioError: for an unknown name.
    """
    import copy

    if name not in _registry():
        raise ScenarioError(f"unknown scenario {name!r} (known: {', '.join(_registry())})")
    return copy.deepcopy(_registry()[name])


def register_scenario(data: dict) -> Scenario:
    """Adds a scenario to the registry (validated first) and returns it."""
    scenario = scenario_from_dict(data)
    _registry()[scenario.name] = dict(data)
    return scenario
