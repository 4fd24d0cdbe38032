"""Scenario registry and files: the schema's validation names the offending field."""

from __future__ import annotations

import json

import pytest

from sim.scenarios import ScenarioError, get_scenario, load_scenario_file, scenario_from_dict, scenario_names

BASE = {"name": "mine", "objects": [{"name": "ball", "class": "sports ball", "color": "red", "x": 1.0, "y": 0.0}],
        "goal": "ball"}


def test_registry_has_the_named_scenarios():
    assert {"ball_in_view", "ball_behind_robot", "ball_far", "no_ball", "ball_behind_obstacle"} <= set(scenario_names())
    assert get_scenario("no_ball").goal is None


def test_yaml_file_roundtrip(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("name: mine\nrobot: {x: -1.0, y: 0.5, yaw_deg: 90}\nobjects:\n"
                    "  - {name: ball, class: sports ball, color: [0.2, 0.3, 0.9], x: 2, y: 1}\n"
                    "obstacles:\n  - {name: box, x: 0, y: 3, size: [1, 1, 1]}\ngoal: ball\nsuccess_radius_m: 1.2\n")
    scenario = load_scenario_file(path)
    assert scenario.robot == (-1.0, 0.5, 90.0)
    assert scenario.goal_object.color == (0.2, 0.3, 0.9)
    assert scenario.success_radius_m == 1.2
    assert scenario.obstacles[0].size == (1.0, 1.0, 1.0)


def test_json_file(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps(BASE))
    assert get_scenario(str(path)).name == "mine"


@pytest.mark.parametrize("patch, field", [
    ({"objects": [{"name": "b", "class": "dragon", "x": 0, "y": 0}]}, "objects[0].class"),
    ({"objects": [{"name": "b", "class": "cup", "x": "far", "y": 0}]}, "objects[0].x"),
    ({"objects": [{"name": "b", "class": "cup", "x": 0, "y": 0, "color": "plaid"}]}, "objects[0].color"),
    ({"objects": [{"name": "b", "class": "cup", "x": 40, "y": 0}]}, "objects[0]"),
    ({"goal": "unicorn"}, "scenario.goal"),
    ({"robot": {"x": 0, "y": 0, "yaw": 3}}, "robot"),
    ({"success_radius_m": -1}, "scenario.success_radius_m"),
    ({"obstacles": [{"name": "o", "x": 0, "y": 0, "size": [1, 1]}]}, "obstacles[0].size"),
    ({"arena": {"width": 0}}, "arena.width"),
])
def test_bad_fields_are_named(patch, field):
    data = dict(BASE, **patch)
    if "goal" not in patch and patch.get("objects"):
        data["goal"] = None
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data)
    assert field in str(info.value)


def test_malformed_yaml_file(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: [unclosed\n")
    with pytest.raises(ScenarioError, match="malformed scenario file"):
        load_scenario_file(path)


def test_unknown_scenario_lists_known():
    with pytest.raises(ScenarioError, match="unknown scenario 'atlantis'.*ball_in_view"):
        get_scenario("atlantis")
