"""Generated worlds: valid by construction over many seeds and knobs (property test), reproducible."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.scenarios import scenario_from_dict
from sim.scenarios.generated import (NEAR_WALL_M, WorldError, WorldKnobs, check_world, crate_distance, generate_world,
                                   object_radius, reachable)


@st.composite
def knobs(draw) -> WorldKnobs:
    side = draw(st.floats(5.0, 12.0))
    near = draw(st.floats(1.0, 2.0))
    return WorldKnobs(
        arena=(side, side + draw(st.floats(0.0, 2.0))),
        distractors=(0, draw(st.integers(0, 8))),
        obstacles=(0, draw(st.integers(0, 3))),
        goal_distance=(near, near + draw(st.floats(0.5, 0.5 * side - near + 0.5))),
        goal=draw(st.sampled_from([0.0, 0.5, 1.0])),
        goal_size=(draw(st.sampled_from([0.5, 1.0])), 1.0),
        occluded=draw(st.sampled_from([0.0, 1.0])),
        near_wall=draw(st.sampled_from([0.0, 0.3, 1.0])),
    )


def _independent_checks(world: dict, k: WorldKnobs) -> None:
    """What a fair world means, checked here without the generator's own check."""
    scenario = scenario_from_dict(world)  # a scenario file like any other
    hw, hd = 0.5 * scenario.arena[0], 0.5 * scenario.arena[1]
    assert k.arena[0] - 1e-3 <= scenario.arena[0] <= k.arena[1] + 1e-3
    rx, ry, _ = scenario.robot
    assert abs(rx) < hw - 0.5 and abs(ry) < hd - 0.5
    crates = [{"x": o.x, "y": o.y, "size": o.size, "yaw_deg": o.yaw_deg} for o in scenario.obstacles]
    for crate in crates:
        assert crate_distance(rx, ry, crate) > 0.5, "robot starts in or against a crate"
    for obj in scenario.objects:
        r = object_radius(obj.cls, obj.size)
        assert abs(obj.x) + r < hw and abs(obj.y) + r < hd, f"{obj.name} through a wall"
        for crate in crates:
            assert crate_distance(obj.x, obj.y, crate) > r, f"{obj.name} inside a crate"
    goal = scenario.goal_object
    if goal is not None:
        colour = world["query"].split()[0]
        assert next(o for o in world["objects"] if o["name"] == goal.name)["color"] == colour
        d = math.hypot(goal.x - rx, goal.y - ry)
        by_wall = min(hw - abs(goal.x), hd - abs(goal.y)) <= NEAR_WALL_M[1] + object_radius(goal.cls, goal.size) + 1e-3
        assert by_wall or k.goal_distance[0] - 1e-2 <= d <= k.goal_distance[1] + 1e-2
        assert reachable(world, (goal.x, goal.y), scenario.success_radius_m - 0.15)
    else:
        colour = world["query"].split()[0]
        assert not any(o["class"] == k.goal_class and o["color"] == colour for o in world["objects"]), \
            "a world without a goal holds one"


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 10**9), k=knobs())
def test_generated_worlds_are_valid_for_any_seed_and_knobs(seed, k):
    try:
        world = generate_world(seed, k)
    except WorldError:
        return  # knobs with no valid world are refused, never turned into an unfair one
    assert check_world(world) == []
    _independent_checks(world, k)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10**6))
def test_default_knobs_always_give_a_world(seed):
    world = generate_world(seed)
    _independent_checks(world, WorldKnobs())


def test_the_same_seed_gives_the_same_world_and_another_seed_another():
    k = WorldKnobs(obstacles=(0, 3), occluded=0.5, distractors=(2, 6))
    assert generate_world(7, k) == generate_world(7, k)
    assert generate_world(7, k) != generate_world(8, k)


def test_occluded_worlds_put_a_crate_on_the_line_of_sight():
    for seed in range(10):
        world = generate_world(seed, WorldKnobs(obstacles=(1, 1), occluded=1.0, goal_distance=(3.0, 5.0)))
        goal = next(o for o in world["objects"] if o["name"] == "goal")
        r = world["robot"]
        mid = [(r["x"] + t * (goal["x"] - r["x"]), r["y"] + t * (goal["y"] - r["y"])) for t in (0.45, 0.55, 0.65)]
        assert any(crate_distance(x, y, world["obstacles"][0]) == 0.0 for x, y in mid)


def test_reachability_sees_a_walled_off_goal():
    world = {"arena": {"width": 6.0, "depth": 6.0}, "robot": {"x": -2.0, "y": 0.0, "yaw_deg": 0.0},
             "objects": [{"name": "goal", "class": "sports ball", "x": 2.2, "y": 0.0}], "goal": "goal",
             "obstacles": [{"name": "wall", "x": 1.0, "y": 0.0, "size": [0.3, 6.0, 1.0]}], "success_radius_m": 1.0}
    assert not reachable(world, (2.2, 0.0), 0.85)
    assert "the goal cannot be reached" in check_world(world)
    world["obstacles"][0]["size"] = [0.3, 4.0, 1.0]  # a 1 m gap at each end: the robot goes round
    assert reachable(world, (2.2, 0.0), 0.85)
    world["obstacles"].append({"name": "crate", "x": 2.2, "y": 0.0, "size": [0.6, 0.6, 1.0]})
    assert any("inside or touching crate" in p for p in check_world(world))


@pytest.mark.parametrize("k, message", [
    (WorldKnobs(arena=(5.0, 5.0), goal_distance=(9.0, 10.0)), "impossible"),
    (WorldKnobs(colours=("red",)), "at least two"),
    (WorldKnobs(goal=2.0), "probability"),
    (WorldKnobs(distractor_kinds=("piano",)), "unknown piano"),
])
def test_impossible_or_bad_knobs_are_refused(k, message):
    with pytest.raises(WorldError, match=message):
        generate_world(0, k)
