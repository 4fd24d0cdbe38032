"""Generated-world layouts (behind a crate, against a wall, behind two crates, in a corner, in the
other room of two) and the check that every generated goal is in sight of some reachable pose.

Generation only, no MuJoCo episode: each layout's point (the goal hidden from the start, one
doorway, the rooms) is checked here by code of the test's own, and the default layout is held
to the bytes today's generator gave before layouts existed.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.scenarios import scenario_from_dict
from sim.scenarios.generated import WorldError, WorldKnobs, check_world, crate_distance, generate_world
from sim.scenarios.layouts import CORNER_WALL_M, HIDDEN_LAYOUTS, LAYOUTS
from sim.scenarios.world_geometry import ROBOT_CLEARANCE_M, SIGHT_M, goal_visible, reach_grid, sight_clear
from treehound.evaluation.suite import SuiteError, load_suite, suite_from_dict

#: The hard suite's knobs of each new family (treehound/evaluation/suites/hard.yaml).
FAMILY_KNOBS = {
    "behind_crate": dict(goal_distance=(3.0, 6.0)),
    "against_wall": dict(goal_distance=(2.5, 5.5)),
    "behind_two_crates": dict(goal_distance=(3.0, 6.0)),
    "corner": dict(goal_distance=(3.0, 7.0)),
    "two_room": dict(arena=(9.0, 10.0)),
}


def _knobs(layout: str, **kw) -> WorldKnobs:
    base = dict(layout=layout, arena=(8.0, 10.0), distractors=(1, 3), obstacles=(0, 1))
    base.update(FAMILY_KNOBS[layout], **kw)
    return WorldKnobs(**base)


def _goal(world: dict) -> dict:
    return next(o for o in world["objects"] if o["name"] == world["goal"])


def _sight_witness(world: dict, sight_m: float = SIGHT_M, step_m: float = 0.02) -> bool:
    """The test's own line-of-sight search: some reachable cell within ``sight_m`` whose straight
    line to the goal, sampled every ``step_m``, never enters a crate footprint."""
    goal = _goal(world)
    reach, gx, gy = reach_grid(world)
    near = reach & (np.hypot(gx - goal["x"], gy - goal["y"]) <= sight_m)
    cx, cy = gx[near], gy[near]
    t = np.linspace(0.0, 1.0, int(sight_m / step_m) + 1)
    px = cx[:, None] + t[None, :] * (goal["x"] - cx[:, None])
    py = cy[:, None] + t[None, :] * (goal["y"] - cy[:, None])
    blocked = np.zeros(cx.shape, bool)
    for crate in world["obstacles"]:
        yaw = math.radians(crate.get("yaw_deg", 0.0))
        lx = math.cos(yaw) * (px - crate["x"]) + math.sin(yaw) * (py - crate["y"])
        ly = -math.sin(yaw) * (px - crate["x"]) + math.cos(yaw) * (py - crate["y"])
        blocked |= ((np.abs(lx) <= 0.5 * crate["size"][0]) & (np.abs(ly) <= 0.5 * crate["size"][1])).any(axis=1)
    return bool((~blocked).any())


def _in_plain_sight(world: dict) -> bool:
    """Whether the straight line from the start to the goal's centre crosses no crate (sampled)."""
    r, goal = world["robot"], _goal(world)
    return all(crate_distance(r["x"] + t * (goal["x"] - r["x"]), r["y"] + t * (goal["y"] - r["y"]), c) > 0.0
               for t in np.linspace(0.0, 1.0, 400) for c in world["obstacles"])


# --------------------------------------------------------------------------- every layout


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_every_layout_gives_fair_worlds_whose_goal_hides_where_that_is_the_point(layout):
    knobs = _knobs(layout)
    for seed in range(10):
        world = generate_world(seed, knobs)
        scenario_from_dict(world)  # a scenario file like any other
        assert check_world(world, knobs) == []
        assert goal_visible(world) and _sight_witness(world), f"seed {seed}: the goal is in sight of no reachable pose"
        if layout in HIDDEN_LAYOUTS:
            assert not _in_plain_sight(world), f"seed {seed}: {layout} shows the goal from the start"


def test_against_wall_puts_the_goal_by_a_wall_with_a_crate_between_it_and_the_start():
    for seed in range(10):
        world = generate_world(seed, _knobs("against_wall"))
        goal, hw, hd = _goal(world), 0.5 * world["arena"]["width"], 0.5 * world["arena"]["depth"]
        to_wall = min(hw - abs(goal["x"]), hd - abs(goal["y"])) - 0.11
        assert 0.3 - 1e-3 <= to_wall <= 0.5 + 1e-3
        crate = world["obstacles"][0]
        assert crate_distance(goal["x"], goal["y"], crate) < 0.7, "the crate stands close to the goal"


def test_corner_goals_sit_by_two_walls_far_from_the_start():
    for seed in range(10):
        world = generate_world(seed, _knobs("corner"))
        goal, r = _goal(world), world["robot"]
        gaps = sorted((0.5 * world["arena"]["width"] - abs(goal["x"]), 0.5 * world["arena"]["depth"] - abs(goal["y"])))
        assert CORNER_WALL_M[0] - 1e-3 <= gaps[0] and gaps[1] <= CORNER_WALL_M[1] + 1e-3
        assert math.hypot(goal["x"] - r["x"], goal["y"] - r["y"]) >= 3.0


def test_behind_two_crates_uses_two_crates_that_each_stand_close_to_the_goal():
    for seed in range(10):
        world = generate_world(seed, _knobs("behind_two_crates", obstacles=(0, 0)))
        goal = _goal(world)
        assert len(world["obstacles"]) == 2
        assert all(crate_distance(goal["x"], goal["y"], c) < 1.0 for c in world["obstacles"])


def _doorways(world: dict) -> tuple[str, float, list[float]]:
    """The interior wall's axis, its position and the widths of the gaps along it a robot could pass."""
    walls = [c for c in world["obstacles"] if c["name"].startswith("room_wall")]
    across_x = walls[0]["size"][0] < walls[0]["size"][1]  # thin in x: the wall runs along y
    axis, along = ("x", "y") if across_x else ("y", "x")
    positions = {round(w[axis], 3) for w in walls}
    assert len(positions) == 1, "the wall's pieces stand on one line"
    assert all(min(w["size"][:2]) <= 0.2 and w["size"][2] > 0.35 for w in walls), "thin and above the camera"
    half = 0.5 * world["arena"]["depth" if across_x else "width"]
    length = 1 if across_x else 0
    spans = sorted((w[along] - 0.5 * w["size"][length], w[along] + 0.5 * w["size"][length]) for w in walls)
    edges = [-half] + [v for span in spans for v in span] + [half]
    gaps = [b - a for a, b in zip(edges[::2], edges[1::2])]
    return axis, positions.pop(), [g for g in gaps if g > 2 * ROBOT_CLEARANCE_M]


def test_two_room_has_one_doorway_and_puts_robot_and_goal_in_different_rooms():
    for seed in range(10):
        world = generate_world(seed, _knobs("two_room"))
        axis, split, doors = _doorways(world)
        assert len(doors) == 1 and 1.0 - 1e-3 <= doors[0] <= 1.4 + 1e-3, f"seed {seed}: doorways {doors}"
        assert (world["robot"][axis] - split) * (_goal(world)[axis] - split) < 0, f"seed {seed}: one room"


# --------------------------------------------------------------------------- the visibility check


@st.composite
def knobs(draw) -> WorldKnobs:
    layout = draw(st.sampled_from(["open", *LAYOUTS]))
    side = draw(st.floats(7.0, 12.0))
    open_layout = layout == "open"
    return WorldKnobs(
        layout=layout, arena=(side, side + draw(st.floats(0.0, 2.0))),
        distractors=(0, draw(st.integers(0, 8))), obstacles=(0, draw(st.integers(0, 3))),
        goal_distance=(draw(st.floats(1.0, 3.0)), draw(st.floats(3.5, 7.0))),
        goal_size=(draw(st.sampled_from([0.5, 1.0])), 1.0),
        occluded=draw(st.sampled_from([0.0, 1.0])) if open_layout else 0.0,
        near_wall=draw(st.sampled_from([0.0, 0.5, 1.0])) if open_layout else 0.0)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10**9), k=knobs())
def test_a_generated_goal_is_always_in_sight_of_some_reachable_pose(seed, k):
    try:
        world = generate_world(seed, k)
    except WorldError:
        return  # knobs with no fair world are refused, never turned into an unfair one
    assert _sight_witness(world)


def _boxed(gap_side: str = "") -> dict:
    """A goal in a ring of thin crates 0.31 m out: a robot reaches within 0.85 m of it from outside
    the ring, sees it only through a missing side, and cannot drive in (the 0.62 m gap is
    narrower than the robot)."""
    sides = {"e": (0.36, 0.0, [0.1, 0.82]), "w": (-0.36, 0.0, [0.1, 0.82]),
             "n": (0.0, 0.36, [0.82, 0.1]), "s": (0.0, -0.36, [0.82, 0.1])}
    return {"arena": {"width": 6.0, "depth": 6.0}, "robot": {"x": -2.0, "y": 0.0, "yaw_deg": 0.0},
            "objects": [{"name": "goal", "class": "sports ball", "x": 1.0, "y": 0.0}], "goal": "goal",
            "obstacles": [{"name": f"crate_{k}", "x": 1.0 + x, "y": y, "size": [*size, 0.9]}
                          for k, (x, y, size) in sides.items() if k != gap_side], "success_radius_m": 1.0}


def test_a_goal_boxed_in_by_crates_is_refused_by_the_visibility_check():
    world = _boxed()
    problems = check_world(world)
    assert problems == ["the goal is in sight of no reachable pose within 3 m"]  # reachable, never seen
    assert not goal_visible(world)
    assert goal_visible(_boxed("n")) and check_world(_boxed("n")) == []  # one side open: seen from the north
    # Seen from the north, but only from about 0.5 m: not within a sight distance of 0.4 m.
    assert not goal_visible(_boxed("n"), sight_m=0.4) and goal_visible(_boxed("n"), sight_m=0.6)


def test_sight_is_blocked_by_a_crate_footprint_only():
    crate = {"x": 0.0, "y": 0.0, "yaw_deg": 45.0, "size": [0.4, 1.0, 0.9]}
    px, py = np.array([-2.0, -2.0, -2.0, 0.5, -0.3]), np.array([0.0, 1.5, -3.0, 0.0, 0.3])
    clear = sight_clear(px, py, (2.0, 0.0), [crate])
    # Through it, past its upper and lower corners, from past it on the target's side, from inside it.
    assert clear.tolist() == [False, True, True, True, False]


# --------------------------------------------------------------------------- knobs and the suite


@pytest.mark.parametrize("k, message", [
    (WorldKnobs(layout="maze"), "layout: unknown 'maze'"),
    (WorldKnobs(layout="corner", near_wall=1.0), "near_wall: only with layout open"),
    (WorldKnobs(layout="two_room", occluded=0.5), "occluded: only with layout open"),
    (WorldKnobs(layout="corner", goal_distance=(1.0, 2.0)), "impossible"),  # a corner needs 3 m
])
def test_bad_layout_knobs_are_refused(k, message):
    with pytest.raises(WorldError, match=message):
        generate_world(0, k)


def test_a_suite_names_a_layout_and_a_wrong_one_is_one_line():
    suite = suite_from_dict({"name": "s", "worlds": [{"generate": {"seeds": [0, 1], "layout": "two_room"}}]})
    assert all(w.scenario.obstacles[0].name == "room_wall0" for w in suite.worlds)
    with pytest.raises(SuiteError, match=r"worlds\[0\]: layout: unknown 'maze'"):
        suite_from_dict({"name": "s", "worlds": [{"generate": {"seeds": [0], "layout": "maze"}}]})


def test_the_hard_suite_has_ten_worlds_of_every_family_and_every_pattern():
    hard = load_suite("hard")
    families = Counter(w.family for w in hard.worlds)
    assert families == {f: 10 for f in ("far", "small", "occluded", "crowded", "near_wall", *LAYOUTS)}
    assert set(hard.patterns) == {"sequential", "parallel", "adaptive", "vlm_only"}
    starts = {f: min(w.world_seed for w in hard.worlds if w.family == f) for f in families}
    assert sorted(starts.values()) == list(range(2000, 3000, 100))


# --------------------------------------------------------------------------- the default layout is today's

#: sha256 of ``json.dumps(generate_world(seed, knobs, name=f"{family}_{seed}"))`` on the generator
#: before layouts and the visibility check (main at b9b599f), for the shipped suites' knobs.
FAMILIES = {
    "default": {},
    "colour": dict(arena=(8.0, 10.0), distractors=(1, 4), obstacles=(0, 2), goal_distance=(1.5, 6.0)),
    "colour_nogoal": dict(arena=(8.0, 10.0), distractors=(1, 4), obstacles=(0, 2), goal=0.0),
    "far": dict(arena=(11.0, 12.0), distractors=(1, 3), obstacles=(0, 1), goal_distance=(7.0, 9.5), time_limit_s=240),
    "small": dict(arena=(8.0, 10.0), distractors=(1, 3), goal_size=(0.5, 0.7), goal_distance=(2.5, 6.0)),
    "occluded": dict(arena=(8.0, 10.0), distractors=(1, 3), obstacles=(1, 2), occluded=1.0, goal_distance=(3.0, 6.0)),
    "crowded": dict(arena=(8.0, 9.0), distractors=(7, 10), distractor_kinds=("ball", "ball", "bottle", "cup", "suitcase"),
                    obstacles=(1, 3), goal_distance=(2.0, 5.5)),
    "near_wall": dict(arena=(8.0, 10.0), distractors=(1, 3), near_wall=1.0),
}
EXPECTED = {
    ("default", 0): "5fe83f13930d172f0c59e70fa50ca26936b8022900873b32ae090a603687e329",
    ("default", 1): "bf1beaf66ac296611560a50d8ad9c15150a4923f2188a3043313f36878b64262",
    ("default", 2): "073d0a98620cab495fe47b8db1f088bc07b811ae31aa1e8ae134a4066f36b922",
    ("colour", 1000): "94c618558f3b09cb96ff2745e1c2a2f15b6cc25a02375cce416db6e652adb798",
    ("colour", 1042): "265f701bf59c3bfbf14347f2c59acd1ce7b00b207da0ec6319fce97b2704c69b",
    ("colour_nogoal", 1100): "f61fb5dc08d7cb321a4517f85f66c673e4f5855e08b396b32d4dbc0ef8196371",
    ("far", 2000): "dff388d4e0ae71aa6d882d4a2f69f29375192bf1340b7bce75b834c8bec3cb08",
    ("far", 2007): "6adec839cd375d71259f52ce05713a5b5a6f3bfda8da48013ad6df2378341226",
    ("small", 2100): "af0813603723230343bb81fa3bc38fcc82466a58a621c159c73daf06598f9af3",
    ("occluded", 2200): "6248519732341d7133620356600dd7c911b9a9b421e4bc59f669c0ca2dde477e",
    ("occluded", 2209): "0c5b80f304996f3ff8f6b9fd9ecd97d190555bdcb352639c523f9ebe6d7cea12",
    ("crowded", 2300): "63642952e7ea82b89e0e949e879cbf66481795b34d2d7373f9dd01242f1bc927",
    ("crowded", 2303): "ae7f86547500ebabb0c4397f8c09b77d45626bb08ab5eb06a8d535f064f23c6a",
    ("crowded", 2304): "64b342264b598f9af4ae674fce584c3e403959cac8510905cab7027497410ea4",
    ("near_wall", 2400): "ad17ecb371753db1bdb5b7e23d31021adab0be63205ecfdc93c95d48b40d7bb4",
    ("near_wall", 2405): "b4f003907dbbb5cdfc65e77afed1858f55b1df015c9debad728dd7275deebe66",
}


@pytest.mark.parametrize("family, seed", list(EXPECTED))
def test_the_default_layout_draws_the_same_bytes_as_before(family, seed):
    world = generate_world(seed, WorldKnobs(**FAMILIES[family]), name=f"{family}_{seed}")
    assert hashlib.sha256(json.dumps(world).encode()).hexdigest() == EXPECTED[(family, seed)]
