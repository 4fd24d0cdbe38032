"""Workers that live: an episode run after others on one worker is the episode a fresh
process runs, a worker that dies mid-episode is replaced and the suite goes on, and what a
worker keeps between episodes (its GL surface, its model sessions) gives the same bits."""

from __future__ import annotations

import os
import textwrap

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

import sim  # noqa: E402,F401  (headless GL)
from sim import robot as sim_robot  # noqa: E402
from sim.robot import SimRobot  # noqa: E402
from sim.scenarios import get_scenario  # noqa: E402
from treehound.evaluation.backends import run_pool  # noqa: E402
from treehound.evaluation.suite import suite_from_dict  # noqa: E402

TREES = textwrap.dedent("""
    import os, signal, time

    def killed(robot, **_):
        os.kill(os.getpid(), signal.SIGKILL)

    def hangs(robot, **_):
        time.sleep(600)

    _KEPT = []

    def leaks(robot, **_):
        _KEPT.append(b"x" * (900 * 1024 ** 2))  # touched, so resident: a leak a worker keeps
        raise RuntimeError("leaked on purpose")
""")


def _specs(worlds, trees=("trees.missions:find_object",), detector="yolo", seeds=(0,), patterns=("sequential",)):
    data = {"name": "reuse", "worlds": [{"scenario": w} for w in worlds], "seeds": list(seeds),
            "trees": list(trees), "patterns": list(patterns), "detectors": [detector], "vlm_profiles": ["default"]}
    return suite_from_dict(data).episodes()


def _run(specs, reuse=True, wall_s=300.0, memory_mb=6144, workers=1):
    records: list[dict] = []
    run_pool(specs, workers=workers, wall_s=wall_s, memory_mb=memory_mb, on_record=records.append,
             reuse_workers=reuse)
    return records


def _hash(record):
    assert record["outcome"] != "error", record.get("error")
    return record["summary"]["trace_sha256"]


def test_an_episode_after_others_on_one_worker_traces_as_in_a_fresh_process():
    # ball_behind_robot first leaves a blackboard, a track, a world and a detector session
    # behind; ball_in_view after it must not see any of them.
    first, second = _specs(["ball_behind_robot", "ball_in_view"])
    reused = _run([first, second, first])
    fresh = _run([second], reuse=False)
    assert [r["worker"]["episode"] for r in reused] == [1, 2, 3]
    assert len({r["worker"]["pid"] for r in reused}) == 1
    assert _hash(reused[1]) == _hash(fresh[0])
    assert _hash(reused[2]) == _hash(reused[0])  # the same episode again on the same worker
    assert "worker" not in fresh[0]  # a child per episode says nothing of reuse


def test_a_worker_killed_mid_episode_is_replaced_and_the_suite_goes_on(tmp_path):
    trees_file = tmp_path / "trees_that_fail.py"
    trees_file.write_text(TREES)
    ok = _specs(["ball_in_view"], detector="truth", seeds=(0, 1))
    (killed,) = _specs(["ball_in_view"], trees=[f"{trees_file}:killed"], detector="truth", patterns=[None])
    (hangs,) = _specs(["ball_in_view"], trees=[f"{trees_file}:hangs"], detector="truth", patterns=[None])
    records = _run([ok[0], killed, ok[1], hangs, ok[0]], wall_s=30.0)
    assert [r["outcome"] != "error" for r in records] == [True, False, True, False, True]
    assert "killed by SIGKILL" in records[1]["error"]
    assert "hung" in records[3]["error"] and "wall limit" in records[3]["error"]
    pids = [r["worker"]["pid"] for r in records if "worker" in r]
    assert len(set(pids)) == 3  # a new worker after each death
    assert [r["worker"]["episode"] for r in records if "worker" in r] == [1, 1, 1]
    assert _hash(records[4]) == _hash(records[0])


def test_a_worker_that_grows_past_half_its_limit_is_retired(tmp_path):
    trees_file = tmp_path / "trees_that_leak.py"
    trees_file.write_text(TREES)
    (leaks,) = _specs(["ball_in_view"], trees=[f"{trees_file}:leaks"], detector="truth", patterns=[None])
    (ok,) = _specs(["ball_in_view"], detector="truth")
    records = _run([ok, leaks, ok], memory_mb=2048)
    assert "leaked on purpose" in records[1]["error"]
    assert records[2]["outcome"] == "success"
    assert records[2]["worker"]["pid"] != records[0]["worker"]["pid"]
    assert records[2]["worker"]["episode"] == 1


def test_two_workers_share_the_cores_among_their_detectors():
    records = _run(_specs(["ball_in_view"], detector="truth", seeds=(0, 1)), workers=2)
    assert {r["worker"]["threads"] for r in records} == {max(1, (os.cpu_count() or 1) // 2)}


def _frames(scenario, seed):
    with SimRobot(scenario, seed=seed) as robot:
        observation = robot.observe()
        frames = (observation.rgb.copy(), observation.depth.copy(), robot.segmentation(observation).copy())
        robot.step(0.5)
        observation = robot.observe()
        return frames + (observation.rgb.copy(),)


def test_a_kept_gl_context_renders_the_same_pixels_as_a_fresh_one():
    scenario = get_scenario("red_among_distractors")
    sim_robot.free_spare_gl()
    fresh = _frames(scenario, seed=3)
    assert sim_robot._SPARE_GL[(320, 240)], "a closed camera keeps its GL context for the next"
    kept = sim_robot._SPARE_GL[(320, 240)][-1]
    _frames(get_scenario("ball_behind_robot"), seed=1)  # another world rendered in between
    assert kept in sim_robot._SPARE_GL[(320, 240)]
    again = _frames(scenario, seed=3)
    for a, b in zip(fresh, again):
        assert a.dtype == b.dtype and np.array_equal(a, b)


def test_spare_gl_contexts_stay_bounded():
    sim_robot.free_spare_gl()
    robots = [SimRobot(get_scenario("ball_in_view"), seed=i) for i in range(sim_robot.MAX_SPARE_GL + 1)]
    for robot in robots:
        robot.close()
    assert len(sim_robot._SPARE_GL[(320, 240)]) == sim_robot.MAX_SPARE_GL


def _still_frames(reuse: bool, steps: int = 12):
    with SimRobot(get_scenario("ball_in_view"), seed=5) as robot:
        frames = []
        for _ in range(steps):  # a parked robot: zero command, the world settles and stays
            robot.step(0.1)
            if not reuse:
                robot._last_pass.clear()
            observation = robot.observe()
            frames.append((observation.rgb.copy(), observation.depth.copy(), robot.segmentation(observation).copy()))
        return frames, robot.passes_reused


def test_a_still_scene_reuses_its_last_camera_pass_with_the_same_bits_and_fresh_noise():
    reused, count = _still_frames(reuse=True)
    rendered, none = _still_frames(reuse=False)
    assert none == 0 and count > 0
    for (rgb, depth, seg), (rgb2, depth2, seg2) in zip(reused, rendered):
        assert np.array_equal(rgb, rgb2) and np.array_equal(depth, depth2) and np.array_equal(seg, seg2)
    # The depth noise is drawn for every frame: two still frames share pixels, never their noise.
    assert np.array_equal(reused[-1][0], reused[-2][0]) and not np.array_equal(reused[-1][1], reused[-2][1])
