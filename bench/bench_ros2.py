"""Benchmark of the ROS 2 robot: the same generated worlds through DDS and in process, side by side.

Why: a mission over DDS should do what it does in process (same trees, same driver, same
mux), and its reaction time should be known before it goes onto a robot. For each world this
script runs the mission twice, in one run on one machine:

* in process: :func:`sim.episode.run_episode` (the simulator in this process);
* through DDS: ``treehound sim-robot`` (the world served as a ROS 2 robot, stamping on the wall
  clock) and ``treehound run --robot ros2 --robot-config sim`` in two more processes, over
  loopback Cyclone DDS;

and prints success (the simulator's ground truth: within the success radius, robot stopped)
both ways, and the stamp-to-wire latency over DDS: wall milliseconds from a camera frame's
stamp to the first command computed after it going out on the command topic (median, p95).
The mission is ``find_object`` with the YOLO-only pattern (a VLM on a ROS 2 robot is a server,
and none is reachable here); the worlds are generated from seeds 1000 on (the generalise range).

Run: ``nice -n 10 .venv/bin/python bench/bench_ros2.py [--worlds 20] [--real-time-factor 1]``
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import yaml  # noqa: E402

from perception.latency import describe  # noqa: E402

from tests.ros2_processes import SimRobotProcess, dds_env, finish, mission  # noqa: E402


def in_process(scenario_file: Path) -> dict:
    from sim.episode import run_episode

    episode = run_episode(str(scenario_file), detector="yolo", args={"pattern": "yolo_only"})
    s = episode.summary
    return {"success": s["outcome"] == "success" and bool(s["stopped"]), "outcome": s["outcome"],
            "sim_time_s": s["sim_time_s"], "wall_s": s["wall_s"]}


def through_dds(scenario_file: Path, tmp: Path, rtf: float, time_limit_s: float) -> dict:
    env = dds_env()
    robot = SimRobotProcess(tmp, env, str(scenario_file), "--wall-clock", real_time_factor=rtf)
    start = time.monotonic()
    try:
        robot.wait_ready()
        status, summary, err = finish(mission(env, "--robot-config", "sim", "--pattern", "yolo_only", "--latency",
                                              "--time-limit", f"{time_limit_s:g}"), timeout_s=time_limit_s / rtf + 120)
        time.sleep(0.5)
        truth = robot.stop()
    finally:
        robot.kill()
    if summary is None:
        return {"success": False, "outcome": f"exit {status}: {err.strip()[-200:]}", "latency": [], "arrival": []}
    return {"success": summary["outcome"] == "success" and truth["within_success_radius"] and truth["stopped"],
            "outcome": summary["outcome"], "sim_time_s": summary["sim_time_s"], "wall_s": round(time.monotonic() - start, 1),
            "latency": summary.get("stamp_to_wire_ms_samples", []),
            "arrival": summary.get("arrival_to_wire_ms_samples", []), "sim_behind_s": truth.get("max_behind_s")}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=20)
    parser.add_argument("--first-seed", type=int, default=1000)
    parser.add_argument("--real-time-factor", type=float, default=1.0)
    parser.add_argument("--out", default=None, help="write the per-world rows as JSON here")
    ns = parser.parse_args()

    from sim.scenarios.generated import generate_world

    rows, latencies, arrivals = [], [], []
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        for seed in range(ns.first_seed, ns.first_seed + ns.worlds):
            world = generate_world(seed)
            path = tmp / f"gen_{seed}.yaml"
            path.write_text(yaml.safe_dump(world))
            local = in_process(path)
            remote = through_dds(path, tmp, ns.real_time_factor, float(world.get("time_limit_s", 180.0)))
            latencies += remote.pop("latency")
            arrivals += remote.pop("arrival")
            rows.append({"seed": seed, "in_process": local, "dds": remote})
            print(f"world {seed}: in process {local['outcome']:>13} {local.get('sim_time_s', 0):6.1f}s | "
                  f"DDS {remote['outcome']:>13} {remote.get('sim_time_s', 0):6.1f}s "
                  f"({'ok' if remote['success'] else 'miss'})", flush=True)
    n = len(rows)
    local_ok = sum(r["in_process"]["success"] for r in rows)
    dds_ok = sum(r["dds"]["success"] for r in rows)
    print(f"\nsuccess (truth: within the radius, stopped): in process {local_ok}/{n}, through DDS {dds_ok}/{n}")
    both = sum(r["in_process"]["success"] == r["dds"]["success"] for r in rows)
    print(f"same result both ways on {both}/{n} worlds")
    if latencies:
        figures = describe(latencies)
        print(f"stamp -> command on the wire: median {figures['median']:.1f} ms, "
              f"p95 {figures['p95']:.1f} ms over {figures['n']} commands "
              f"(real-time factor {ns.real_time_factor:g}; the sim fell behind by at most "
              f"{max(r['dds'].get('sim_behind_s') or 0 for r in rows):.2f} s)")
    if arrivals:
        figures = describe(arrivals)
        print(f"frame arrival -> command on the wire (this process's share): median "
              f"{figures['median']:.1f} ms, p95 {figures['p95']:.1f} ms")
    if ns.out:
        Path(ns.out).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
