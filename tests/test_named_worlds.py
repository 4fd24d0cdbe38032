"""The named worlds are YAML files (``sim/worlds/``) that read back to exactly the worlds they were as code.

``tests/data/named_worlds_before_yaml.json`` is a snapshot of every named world's mapping
taken from the Python dicts the registry held before the worlds became files; JSON keeps
an integer apart from a float, so a ``1`` written where ``1.0`` was fails here too.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sim.scenario_file import read_scenario_data
from sim.scenarios import (NAMED_WORLDS, WORLDS_DIR, ScenarioError, get_scenario, load_scenario_file,
                           scenario_definition, scenario_from_dict, scenario_names)
from sim.scenarios import registry

SNAPSHOT = json.loads((Path(__file__).parent / "data" / "named_worlds_before_yaml.json").read_text())


def test_the_same_names_in_the_same_order():
    assert list(NAMED_WORLDS) == list(SNAPSHOT)
    assert scenario_names()[:len(SNAPSHOT)] == list(SNAPSHOT)


def test_every_file_in_the_folder_is_a_named_world():
    assert sorted(p.stem for p in WORLDS_DIR.glob("*.yaml")) == sorted(NAMED_WORLDS)


@pytest.mark.parametrize("name", list(SNAPSHOT))
def test_each_world_file_reads_to_the_old_mapping(name):
    data = read_scenario_data(WORLDS_DIR / f"{name}.yaml")
    assert json.dumps(data, sort_keys=True) == json.dumps(SNAPSHOT[name], sort_keys=True)
    assert json.dumps(scenario_definition(name), sort_keys=True) == json.dumps(SNAPSHOT[name], sort_keys=True)


@pytest.mark.parametrize("name", list(SNAPSHOT))
def test_each_world_builds_the_old_scenario(name):
    old = scenario_from_dict(SNAPSHOT[name])
    assert get_scenario(name) == old
    assert load_scenario_file(WORLDS_DIR / f"{name}.yaml") == old  # the user's loader gives the same world


def test_a_broken_world_file_is_a_scenario_error(tmp_path, monkeypatch):
    (tmp_path / "ball_in_view.yaml").write_text("name: another_name\nobjects: []\n")
    monkeypatch.setattr(registry, "WORLDS_DIR", tmp_path)
    with pytest.raises(ScenarioError, match="named 'ball_in_view'"):
        registry._read_world("ball_in_view")
