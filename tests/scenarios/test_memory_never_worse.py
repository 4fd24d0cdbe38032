"""A memory never makes a mission fail that would have succeeded without it (SIMULATION).

Over 20 generated worlds (seeds no constant was tuned on), ground-truth detector, simulated
VLM: each world is run blind and memory-first, the memory holding what an earlier visit
would have left — the goal verified where it is, or where it was before someone moved it, or
never verified and named another colour by the VLM (memory's worst case: the search sets its
place aside and looks there last), and the other balls as detector tracks and the VLM's
names for them. What is asserted: wherever
the blind mission succeeds, the memory-first one succeeds too, and every success of either
stops in front of the goal.
"""

from __future__ import annotations

import math

import pytest

from perception.memory import SpatialMemory
from sim.episode import run_episode
from sim.scenarios import goal_moved, revisit, seeded_colour_scenario

SEEDS = tuple(range(300, 320))
#: What the earlier visit left, by world: the goal where it is, moved since, misnamed once.
CASES = ("same", "moved", "misnamed", "moved")


def _remembered(world, case: str, seed: int, path) -> object:
    """Writes what an earlier visit of ``world`` left to ``path``; returns the world as it is now."""
    goal = world.goal_object
    now_world = goal_moved(world, seed) if case == "moved" else world
    if case == "misnamed":  # never verified, and the VLM called the goal another colour from afar
        wrong = "purple" if goal.name != "purple" else "orange"  # a generated ball is named by its colour
        rows = [("sports ball", f"{wrong} sports ball", (goal.x + 0.1, goal.y, 0.12), 12.0, "vlm_named", 0.7)]
    else:
        rows = [("sports ball", world.query, (goal.x, goal.y, 0.15), 10.0, "vlm_verified", 0.9)]
    for obj in world.objects:
        rows.append((obj.cls, obj.cls, (obj.x, obj.y, 0.1), 11.0, "yolo", 0.8))
        if obj.cls == "sports ball" and obj.name != goal.name:
            rows.append(("sports ball", f"{obj.name} sports ball", (obj.x, obj.y, 0.12), 11.5, "vlm_named", 0.8))
    with SpatialMemory(path) as memory:
        memory.remember_many(rows)
    return now_world


def _stopped_at_goal(summary: dict) -> bool:
    return summary["outcome"] == "success" and summary["stopped"] and summary["final_distance_m"] <= 1.0


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for i, seed in enumerate(SEEDS):
        case = CASES[i % len(CASES)]
        path = tmp_path_factory.mktemp(f"world{seed}") / "memory.db"
        world = revisit(_remembered(seeded_colour_scenario(seed), case, seed, path), seed)
        blind = run_episode(world, detector="truth", seed=seed).summary
        recall = run_episode(world, detector="truth", seed=seed, memory=path).summary
        out[seed] = (case, blind, recall)
    return out


def test_memory_never_fails_where_the_blind_mission_succeeds(runs):
    worse = {seed: (case, blind["sim_time_s"], recall["outcome"], recall["sim_time_s"])
             for seed, (case, blind, recall) in runs.items()
             if blind["outcome"] == "success" and recall["outcome"] != "success"}
    assert not worse, worse
    blind_wins = sum(blind["outcome"] == "success" for _, blind, _ in runs.values())
    assert blind_wins >= 15  # the worlds are solvable: the comparison means something


def test_every_success_stops_in_front_of_the_goal_and_memory_was_used(runs):
    for seed, (case, blind, recall) in runs.items():
        for summary in (blind, recall):
            assert summary["outcome"] != "success" or _stopped_at_goal(summary), (seed, case, summary)
        recalled = recall["memory_recalled"]
        if case == "misnamed":  # the goal's place is known as something else; every other ball by its colour
            assert recalled is None, (seed, recalled)
        else:
            assert recalled is not None and recalled["source"] == "vlm_verified", (seed, recalled)
        effect = recall["memory_effect"]
        if case == "moved" and recall["outcome"] == "success":  # seen on the way, or looked for and marked stale
            assert effect["local_search"] in ("found elsewhere", "not there"), (seed, effect)
            if effect["local_search"] == "not there":
                assert recall["memory_marked_stale"] == [recall["memory_recalled"]["id"]], (seed, recall)
        if case == "same" and recall["outcome"] == "success":
            assert effect["local_search"] == "found there" and effect["confirmed"], (seed, effect)


def test_where_the_goal_stayed_memory_is_faster_than_searching_blind(runs):
    same = [(blind["sim_time_s"], recall["sim_time_s"]) for case, blind, recall in runs.values()
            if case == "same" and blind["outcome"] == recall["outcome"] == "success"]
    assert len(same) >= 3
    assert math.fsum(b for b, _ in same) > math.fsum(m for _, m in same), same
