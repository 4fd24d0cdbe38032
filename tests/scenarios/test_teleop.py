"""Scripted joystick and e-stop against a running mission, through the velocity mux (SIMULATION).

Why: "the joystick always wins" and "the e-stop holds the robot" are claims about a whole run,
not about the mux alone. A scenario file scripts the inputs in robot time; these tests read
the trace and the robot's commanded velocity tick by tick to show the joystick overriding the
mission, the mission resuming 500 ms after the joystick falls silent, the e-stop holding the
robot still while the tree keeps ticking, and a mission that still succeeds afterwards.
"""

from __future__ import annotations

import math

import pytest

from sim.episode import run_episode
from sim.scenarios import ScenarioError, scenario_definition, scenario_from_dict
from trees.driver import trace_sources
from trees.mission import as_mission

BURST_T, BURST_S = 4.0, 2.0


def scripted(**inputs):
    """ball_far (a mission long enough to interrupt) with scripted inputs."""
    return scenario_from_dict({**scenario_definition("ball_far"), "name": "ball_far_scripted", **inputs})


def run(scenario, seed=0):
    """The episode plus, per tick, (elapsed robot seconds, commanded (vx, wz), root status)."""
    ticks = []

    def on_tick(tick, root):
        robot = as_mission(root).mux.robot
        cmd = robot.last_command
        ticks.append((round(tick * 0.1, 3), (cmd.vx, cmd.wz), root.status.name))

    return run_episode(scenario, detector="truth", seed=seed, on_tick=on_tick), ticks


def poses(trace):
    return [tuple(float(v) for v in line.split()[-3:]) for line in trace[1:]]


def test_the_joystick_overrides_the_mission_and_the_mission_resumes_500_ms_after_it_falls_silent():
    episode, ticks = run(scripted(teleop=[{"t": BURST_T, "duration_s": BURST_S, "vx": 0.0, "wz": 0.5}]))
    sources = trace_sources(episode.result.trace)
    elapsed = [t for t, _, _ in ticks]
    last_publish = BURST_T + BURST_S - 0.1  # 10 Hz from t=4.0: the last one at 5.9 s
    for t, source, (_, (vx, wz), status) in zip(elapsed, sources, ticks):
        if BURST_T + 0.05 < t <= last_publish + 0.5 + 0.05:
            assert source == "teleop", t
            assert (vx, wz) == (0.0, 0.5), t  # the robot is commanded the joystick's twist, not the servo's
            assert status == "RUNNING"  # the tree kept ticking underneath
        elif t > last_publish + 0.5 + 0.15:
            assert source != "teleop", t
    resumed = next(t for t, s in zip(elapsed, sources) if t > BURST_T + 0.1 and s == "mission")
    assert resumed == pytest.approx(last_publish + 0.6)  # first tick after 500 ms of silence
    # The yaw rate over the burst is the joystick's.
    p = poses(episode.result.trace)
    i0, i1 = elapsed.index(4.5), elapsed.index(5.5)
    assert (p[i1][2] - p[i0][2]) / 1.0 == pytest.approx(0.5, abs=0.03)
    assert [s for _, s in episode.summary["mux_switches"]][:3] == ["mission", "teleop", "mission"]
    assert episode.summary["outcome"] == "success"


def test_a_scripted_joystick_stop_interrupts_the_mission_which_still_succeeds():
    plain, _ = run(scripted())
    episode, ticks = run(scripted(teleop=[{"t": BURST_T, "duration_s": BURST_S}]))
    p = poses(episode.result.trace)
    elapsed = [t for t, _, _ in ticks]
    # Halted: from shortly after the burst starts until it hands back, the base stands still.
    i0, i1 = elapsed.index(4.5), elapsed.index(6.4)
    assert math.dist(p[i0][:2], p[i1][:2]) < 0.005 and abs(p[i1][2] - p[i0][2]) < 0.005
    assert all(cmd == (0.0, 0.0) for t, cmd, _ in ticks if 4.05 < t < 6.4)
    assert episode.summary["outcome"] == plain.summary["outcome"] == "success"
    assert episode.summary["sim_time_s"] > plain.summary["sim_time_s"]  # the stop cost time
    assert episode.summary["stopped"]


def test_an_estop_holds_the_robot_still_while_the_tree_keeps_ticking():
    episode, ticks = run(scripted(estop=[{"t": BURST_T, "duration_s": 3.0}]))
    sources = trace_sources(episode.result.trace)
    p = poses(episode.result.trace)
    elapsed = [t for t, _, _ in ticks]
    held = [i for i, t in enumerate(elapsed) if BURST_T + 0.05 < t < BURST_T + 3.0]
    assert all(sources[i] == "-" for i in held)  # every source silenced
    assert all(ticks[i][1] == (0.0, 0.0) and ticks[i][2] == "RUNNING" for i in held)
    a, b = held[3], held[-1]  # after the base has come to rest
    assert math.dist(p[a][:2], p[b][:2]) < 0.002 and abs(p[b][2] - p[a][2]) < 0.002
    assert len(held) >= 28  # ~30 ticks ran under the e-stop
    assert sources[held[-1] + 2] == "mission"  # released: the mission drives again
    assert episode.summary["outcome"] == "success"


def test_a_joystick_cannot_get_past_an_estop():
    episode, ticks = run(scripted(teleop=[{"t": 4.0, "duration_s": 2.0, "vx": 0.5}],
                                  estop=[{"t": 3.5, "duration_s": 3.0}]))
    assert all(cmd == (0.0, 0.0) for t, cmd, _ in ticks if 3.55 < t < 6.5)


def test_scripted_runs_are_deterministic_per_seed():
    scenario = scripted(teleop=[{"t": 3.0, "duration_s": 1.0, "wz": -0.4}], estop=[{"t": 6.0, "duration_s": 1.0}])
    first, _ = run(scenario, seed=4)
    second, _ = run(scenario, seed=4)
    assert first.result.trace == second.result.trace
    assert first.summary["mux_switches"] == second.summary["mux_switches"]


@pytest.mark.parametrize("inputs, message", [
    ({"teleop": [{"t": -1.0, "duration_s": 1.0}]}, "teleop[0].t"),
    ({"teleop": [{"t": float("nan"), "duration_s": 1.0}]}, "teleop[0].t"),
    ({"teleop": [{"t": 1.0}]}, "teleop[0].duration_s: required"),
    ({"teleop": [{"t": 1.0, "duration_s": 0.0}]}, "teleop[0].duration_s"),
    ({"teleop": [{"t": 1.0, "duration_s": 1.0, "vx": 1e308}]}, "teleop[0].vx"),
    ({"teleop": [{"t": 1.0, "duration_s": 1.0, "wz": float("inf")}]}, "teleop[0].wz"),
    ({"teleop": [{"t": 1.0, "duration_s": 1.0, "vy": 0.2}]}, "teleop[0]: unknown field"),
    ({"teleop": [{"t": 500.0, "duration_s": 1.0}]}, "teleop[0].t"),  # after the time limit
    ({"teleop": {"t": 1.0}}, "scenario.teleop: expected a list"),
    ({"estop": [{"t": 1.0, "duration_s": "long"}]}, "estop[0].duration_s"),
    ({"estop": ["now"]}, "estop[0]: expected a mapping"),
])
def test_bad_scripted_inputs_are_clear_errors(inputs, message):
    with pytest.raises(ScenarioError, match=message.replace("[", r"\[").replace("]", r"\]")):
        scripted(**inputs)
