"""Scenario tests of memory-first missions (SIMULATION, shipped YOLO model, simulated VLM).

Episode 1 finds the red ball and writes the memory file; episode 2 is the same world later,
the robot starting elsewhere, the file reopened. What is asserted is what the robot did:
where it ended, what it recalled, marked stale and remembered, how much sim time it took,
and that one seed gives one trace.
"""

from __future__ import annotations

import math
import shutil

import py_trees
import pytest

from perception.memory import SpatialMemory
from perception.text_similarity import LexicalEmbedder
from sim.episode import run_episode
from sim.scenarios import get_scenario
from trees.patterns.settings import PatternSettings

FIRST, REVISIT, MOVED = "red_among_distractors", "red_among_distractors_revisit", "red_ball_moved"


def _near(point, obj, radius: float) -> bool:
    return math.hypot(point[0] - obj.x, point[1] - obj.y) <= radius


@pytest.fixture(scope="module")
def first_visit(tmp_path_factory):
    """Episode 1 with an empty memory file; returns the file and the summary."""
    path = tmp_path_factory.mktemp("memory") / "memory.db"
    episode = run_episode(FIRST, seed=3, memory=path)
    return path, episode


def _copy(path, tmp_path):
    target = tmp_path / "memory.db"
    shutil.copy(path, target)
    return target


def test_episode_one_finds_the_ball_and_writes_memory(first_visit):
    path, episode = first_visit
    s = episode.summary
    assert s["outcome"] == "success" and s["stopped"], s
    assert s["memory_recalled"] is None and s["memory_marked_stale"] == []
    with SpatialMemory(path, embedder=LexicalEmbedder()) as memory:
        records = memory.all()
    (observation,) = [o for o in records if o.verified]
    assert observation.description == "red ball" and observation.label == "sports ball"
    assert _near(observation.position, episode.scenario.object("red"), 0.5)
    # What it saw on the way is remembered too, each where an object of its class is, never as verified
    tracks = [o for o in records if o.source == "yolo"]
    assert len(tracks) >= 2 and {o.label for o in tracks} >= {"sports ball"}
    for track in tracks:
        assert any(o.cls == track.label and _near(track.position, o, 0.5) for o in episode.scenario.objects), track
    assert all(o.source in ("yolo", "vlm_named") for o in records if o is not observation)


def _servo_speeds(servo_name: str):
    """An episode's ``robot_factory`` and ``on_tick`` that record the base's planar speed (m/s,
    from its pose tick to tick) while the servo leaf called ``servo_name`` is running."""
    from sim.robot import SimRobot

    robots, last, speeds = [], {}, []

    def factory(scenario, seed):
        robots.append(SimRobot(scenario, seed=seed))
        return robots[-1]

    def on_tick(tick, root):
        pose, now = robots[0].pose(), robots[0].now()
        running = any(n.name == servo_name and n.status == py_trees.common.Status.RUNNING for n in root.iterate())
        if running and last and now > last["t"]:
            speeds.append(math.hypot(pose.x - last["x"], pose.y - last["y"]) / (now - last["t"]))
        last.update(t=now, x=pose.x, y=pose.y)

    return factory, on_tick, speeds


def test_episode_two_goes_straight_back_and_beats_a_blind_search(first_visit, tmp_path):
    path, _ = first_visit
    blind_factory, blind_tick, blind_speeds = _servo_speeds("ServoToTarget")
    blind = run_episode(REVISIT, seed=4, robot_factory=blind_factory, on_tick=blind_tick).summary
    recall_factory, recall_tick, recall_speeds = _servo_speeds("ServoToRecalled")
    recall = run_episode(REVISIT, seed=4, memory=_copy(path, tmp_path), robot_factory=recall_factory,
                         on_tick=recall_tick).summary
    # The candidate where memory saw the ball is approached at cruise speed (memory_approach_speed,
    # 0.8 m/s); a blind approach keeps to max_speed (0.4 m/s).
    max_speed = PatternSettings().max_speed
    assert blind_speeds and max(blind_speeds) <= max_speed + 0.05, max(blind_speeds)
    assert recall_speeds and max(recall_speeds) > max_speed + 0.2, max(recall_speeds)
    assert blind["outcome"] == "success" and recall["outcome"] == "success", (blind, recall)
    assert recall["stopped"] and recall["final_distance_m"] <= 1.0
    assert recall["memory_recalled"]["description"] == "red ball"
    assert recall["memory_marked_stale"] == []
    assert recall["memory_effect"]["local_search"] == "found there" and recall["memory_effect"]["confirmed"]
    ratio = blind["sim_time_s"] / recall["sim_time_s"]  # sim time is deterministic: so is the ratio
    assert ratio >= 1.2, (blind["sim_time_s"], recall["sim_time_s"])  # measured 48.9 s / 26.6 s
    assert len(recall["memory_remembered"]) == 1


def test_memory_episode_is_deterministic(first_visit, tmp_path):
    path, _ = first_visit
    runs = []
    for i in range(2):
        folder = tmp_path / str(i)
        folder.mkdir()
        runs.append(run_episode(REVISIT, seed=4, memory=_copy(path, folder)).summary)
    assert runs[0]["trace_sha256"] == runs[1]["trace_sha256"]
    assert runs[0]["sim_time_s"] == runs[1]["sim_time_s"]


def test_a_moved_ball_is_looked_for_marked_stale_searched_for_and_remembered_anew(first_visit, tmp_path):
    path, first = first_visit
    copy = _copy(path, tmp_path)
    with SpatialMemory(copy, embedder=LexicalEmbedder()) as memory:
        (old,) = [o for o in memory.all() if o.verified]
    episode = run_episode(MOVED, seed=5, memory=copy)
    s = episode.summary
    assert s["outcome"] == "success" and s["stopped"], s
    assert s["memory_recalled"]["id"] == old.id
    assert s["memory_marked_stale"] == [old.id]
    effect = s["memory_effect"]
    assert effect["local_search"] == "not there" and effect["found_stale"] and 0 < effect["time_lost_s"] < 60
    (new,) = s["memory_remembered"]
    moved_ball = episode.scenario.object("red")
    assert _near(new["position"], moved_ball, 0.5)
    assert not _near(new["position"], first.scenario.object("red"), 2.0)
    with SpatialMemory(copy, embedder=LexicalEmbedder()) as memory:
        assert memory.get(old.id).stale
        latest = memory.latest_verified("red ball")
        assert latest.observation.id == new["id"] and not latest.observation.stale
    # It went towards the old place first, until the camera had it in sight within the seen
    # range (3 m) on the map, and no farther than the stop-short distance (1.5 m) from it.
    path_xy = [tuple(float(v) for v in line.split()[-3:-1]) for line in episode.result.trace[1:]]
    old_place = first.scenario.object("red")
    assert 1.3 <= min(math.hypot(x - old_place.x, y - old_place.y) for x, y in path_xy) <= 3.0


def test_a_recalled_place_seen_empty_hands_over_to_the_full_search_within_a_second(first_visit, tmp_path):
    from behaviours import keys
    from behaviours.local_search_first import LocalSearchFirst

    path, first = first_visit
    copy = _copy(path, tmp_path)
    old_place = first.scenario.object("red")
    seen_at, handed_over_at, clock = [], [], []

    def on_tick(tick, root):
        (local,) = [n for n in root.iterate() if isinstance(n, LocalSearchFirst)]
        now = clock[0]() if clock else None
        seen_map = keys.peek(keys.SEEN_MAP)
        if now is not None and not seen_at and seen_map is not None and seen_map.is_seen(old_place.x, old_place.y):
            seen_at.append(now)
        if now is not None and not handed_over_at and local.local_outcome is not None:
            handed_over_at.append((now, local.local_outcome))

    from sim.robot import SimRobot

    def factory(scenario, seed):
        robot = SimRobot(scenario, seed=seed)
        clock.append(robot.now)
        return robot

    episode = run_episode(MOVED, seed=5, memory=copy, on_tick=on_tick, robot_factory=factory)
    assert episode.summary["outcome"] == "success", episode.summary
    assert seen_at and handed_over_at
    (when, why), = handed_over_at
    assert why == "not there"  # the local search ended on what it saw, not on its budget
    assert 0.0 <= when - seen_at[0] <= 1.0, (seen_at, handed_over_at)
    # The full search keeps the map the local search made: it does not look at the place again.
    assert keys.peek(keys.SEEN_MAP).is_seen(old_place.x, old_place.y)


def test_an_empty_memory_changes_nothing_but_remembering(tmp_path):
    plain = run_episode(FIRST, seed=3, detector="truth").summary
    with_memory = run_episode(FIRST, seed=3, detector="truth", memory=tmp_path / "new.db").summary
    assert plain["outcome"] == with_memory["outcome"] == "success"
    assert with_memory["memory_recalled"] is None and len(with_memory["memory_remembered"]) == 1


def test_a_mission_that_cannot_verify_cannot_remember(tmp_path):
    with pytest.raises(ValueError, match="verifying pattern"):
        run_episode(FIRST, detector="truth", args={"pattern": "yolo_only"}, memory=tmp_path / "m.db")
    with pytest.raises(ValueError, match="needs a query"):
        run_episode("ball_in_view", detector="truth", memory=tmp_path / "m.db")


def test_the_named_revisit_scenarios_share_the_first_world():
    first, revisit, moved = (get_scenario(n) for n in (FIRST, REVISIT, MOVED))
    assert first.objects == revisit.objects and first.robot != revisit.robot
    assert [o.name for o in moved.objects] == [o.name for o in first.objects]
    assert not _near((moved.object("red").x, moved.object("red").y), first.object("red"), 3.0)
