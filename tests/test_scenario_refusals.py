"""Worlds a mission could only search until its time ran out are refused before they are built.

An object standing where the robot starts (inside the disc it sweeps turning on the spot)
or a goal inside a crate's footprint is a ``ScenarioError`` naming the field, and at the
command line one line and exit status 2. The worlds the project makes itself stay valid
by construction: every named world, a few hundred generated worlds over several knob sets,
and the seeded colour layouts with their later visits.
"""

from __future__ import annotations

import copy

import pytest

from sim.scenarios import (ROBOT_RADIUS_M, Scenario, ScenarioError, get_scenario, goal_moved, revisit, scenario_definition,
                           scenario_from_dict, scenario_names, seeded_colour_scenario)
from sim.scenarios.generated import WorldKnobs, WorldError, generate_world


def as_mapping(scenario: Scenario) -> dict:
    """A built scenario back as the mapping a file holds (for worlds made by ``dataclasses.replace``)."""
    return {"name": scenario.name, "description": scenario.description,
            "arena": {"width": scenario.arena[0], "depth": scenario.arena[1]},
            "robot": dict(zip(("x", "y", "yaw_deg"), scenario.robot)),
            "objects": [{"name": o.name, "class": o.cls, "color": list(o.color), "x": o.x, "y": o.y, "size": o.size,
                         "yaw_deg": o.yaw_deg} for o in scenario.objects],
            "obstacles": [{"name": o.name, "x": o.x, "y": o.y, "size": list(o.size), "yaw_deg": o.yaw_deg,
                           "color": list(o.color)} for o in scenario.obstacles],
            "goal": scenario.goal, "query": scenario.query, "success_radius_m": scenario.success_radius_m,
            "time_limit_s": scenario.time_limit_s}


def world(**changes) -> dict:
    """``ball_in_view`` (robot at (-2, 0), ball at (1, 0.6)) with some fields replaced."""
    data = copy.deepcopy(scenario_definition("ball_in_view"))
    data.update(changes)
    return data


def with_ball_at(x: float, y: float, cls: str = "sports ball", **ball) -> dict:
    data = world()
    data["objects"][0].update({"x": x, "y": y, "class": cls, **ball})
    return data


@pytest.mark.parametrize("x, y, cls", [(-2.0, 0.0, "sports ball"),   # right on the start
                                       (-1.65, 0.0, "sports ball"),  # under the robot's front
                                       (-2.0, 0.3, "cup"),           # beside it, where it turns
                                       (-2.3, -0.2, "traffic cone")])
def test_an_object_on_the_robots_start_is_refused(x, y, cls):
    with pytest.raises(ScenarioError, match=r"objects\[0\]: 'ball' .* stands on the robot's start \(-2.0, 0.0\)"):
        scenario_from_dict(with_ball_at(x, y, cls))


def test_a_distractor_on_the_robots_start_is_refused_too():
    data = world()
    data["objects"][1].update({"x": -2.1, "y": 0.1})
    with pytest.raises(ScenarioError, match=r"objects\[1\]: 'bottle' .* stands on the robot's start"):
        scenario_from_dict(data)


def test_an_object_just_clear_of_the_start_is_accepted():
    clear = ROBOT_RADIUS_M + 0.11  # the ball's radius
    assert scenario_from_dict(with_ball_at(-2.0 + clear + 0.01, 0.0)).objects[0].x == pytest.approx(-1.58)


def test_a_bigger_object_needs_more_room():
    with pytest.raises(ScenarioError, match="stands on the robot's start"):
        scenario_from_dict(with_ball_at(-1.0, 0.0, size=7.0))  # a 0.77 m ball 1 m ahead


@pytest.mark.parametrize("crate", [
    {"name": "crate", "x": 1.0, "y": 0.6, "size": [1.0, 1.0, 1.0]},               # the ball at its centre
    {"name": "crate", "x": 1.5, "y": 0.6, "size": [1.0, 1.0, 1.0]},               # at its edge, half inside
    {"name": "crate", "x": 1.0, "y": 1.3, "size": [0.4, 2.0, 1.0], "yaw_deg": 0},  # a long, thin one
    {"name": "crate", "x": 1.5, "y": 1.1, "size": [0.3, 1.8, 1.0], "yaw_deg": -45},  # turned onto it
])
def test_a_goal_inside_a_crate_is_refused(crate):
    with pytest.raises(ScenarioError, match=r"scenario.goal: 'ball' at \(1.0, 0.6\) is inside obstacles\[0\] 'crate'"):
        scenario_from_dict(world(obstacles=[crate]))


def test_a_goal_beside_a_crate_and_a_distractor_inside_one_are_accepted():
    crate = {"name": "crate", "x": 1.0, "y": -0.2, "size": [1.0, 1.2, 1.0]}  # ends 0.2 m short of the ball
    assert len(scenario_from_dict(world(obstacles=[crate])).obstacles) == 1
    data = world(obstacles=[{"name": "crate", "x": 3.2, "y": -3.0, "size": [0.8, 0.8, 0.5]}])
    assert scenario_from_dict(data).object("bottle").x == 3.2  # hidden, harmless: not the goal


def test_the_command_line_refuses_such_a_world_in_one_line(tmp_path, capsys):
    import yaml

    from treehound.cli import main

    path = tmp_path / "boxed.yaml"
    path.write_text(yaml.safe_dump(world(obstacles=[{"name": "box", "x": 1.0, "y": 0.6, "size": [0.6, 0.6, 0.6]}],
                                         time_limit_s=5.0)))
    assert main(["run", "--scenario", str(path), "--detector", "truth", "--quiet"]) == 2
    out = capsys.readouterr()
    err = out.err.strip().splitlines()
    assert len(err) == 1 and "is inside obstacles[0] 'box'" in err[0] and out.out == ""


def test_every_named_world_is_accepted():
    for name in scenario_names():
        assert get_scenario(name).name == name


@pytest.mark.parametrize("knobs", [
    WorldKnobs(),
    WorldKnobs(occluded=1.0, obstacles=(1, 3), distractors=(2, 6)),
    WorldKnobs(near_wall=1.0, obstacles=(2, 4), goal_size=(0.6, 2.0)),
], ids=["default", "occluded", "near_wall"])
def test_generated_worlds_pass_the_validator(knobs):
    made = 0
    for seed in range(100):
        try:
            data = generate_world(seed, knobs)
        except WorldError:  # knobs that sometimes allow no world are refused, not bent
            continue
        scenario_from_dict(data)
        made += 1
    assert made >= 90


def test_seeded_layouts_and_their_later_visits_pass_the_validator():
    for seed in range(150):
        first = seeded_colour_scenario(seed)  # each is built by scenario_from_dict
        seeded_colour_scenario(seed, with_goal=False)
        for later in (revisit(first, seed), goal_moved(first, seed), revisit(goal_moved(first, seed), seed)):
            assert scenario_from_dict(as_mapping(later)) == later
