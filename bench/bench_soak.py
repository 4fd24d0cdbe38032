"""Soak benchmark: back-to-back missions in one process, watching RSS, threads and descriptors.

Why: a robot runs mission after mission in one process for hours. Anything an episode leaves
behind (a detector session with its native thread pool, a GL context, an open file, a
reference cycle holding a MuJoCo model) grows the process a little per mission until it
falls over. This runs missions in the named worlds one after another until the simulated
time adds up to ``--sim-minutes`` and prints, per episode: resident memory (RSS, from
``/proc/self/status``), the process's thread count (``/proc/self/task``: native threads of
onnxruntime and OpenMP included, not only Python's) and its open file descriptors
(``/proc/self/fd``). Asserts nothing; the figures go into the README.

Run: ``nice -n 10 .venv/bin/python bench/bench_soak.py [--sim-minutes 30] [--detector yolo] [--memory]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

SCENARIOS = ("ball_in_view", "ball_behind_robot", "red_among_distractors", "ball_far", "only_blue_ball")


def rss_mb() -> float:
    """Resident set size of this process, MB (Linux ``VmRSS``)."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def threads() -> int:
    """Threads of this process, native ones included."""
    return len(os.listdir("/proc/self/task"))


def descriptors() -> int:
    """Open file descriptors of this process."""
    return len(os.listdir("/proc/self/fd"))


def thread_names() -> list[str]:
    """The kernel's names of this process's threads (``comm``), for finding which ones leak."""
    names = []
    for task in sorted(os.listdir("/proc/self/task")):
        try:
            names.append(Path(f"/proc/self/task/{task}/comm").read_text().strip())
        except OSError:
            pass
    return names


def rss_report(rss: list[float], skip: int = 5) -> str:
    """RSS after the first ``skip`` episodes: the band, the end-to-end change and the fitted slope.

    The allocator returns memory in steps (RSS saws up a few MB and falls back), so the
    least-squares slope over all episodes says more than the two end points.
    """
    after = rss[skip:]
    n = len(after)
    mean_x, mean_y = (n - 1) / 2.0, statistics.fmean(after)
    slope = (sum((i - mean_x) * (y - mean_y) for i, y in enumerate(after))
             / sum((i - mean_x) ** 2 for i in range(n)))
    return (f"RSS after the first {skip} episodes: {min(after):.1f}..{max(after):.1f} MB; episode {skip} "
            f"{after[0]:.1f} MB -> last {after[-1]:.1f} MB ({(after[-1] - after[0]) / (n - 1):+.2f} MB per "
            f"episode end to end); least-squares slope {slope:+.2f} MB per episode")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-minutes", type=float, default=30.0)
    parser.add_argument("--detector", default="yolo")
    parser.add_argument("--memory", action="store_true", help="memory-first missions on one memory file")
    parser.add_argument("--max-episodes", type=int, default=1000)
    parser.add_argument("--names", action="store_true", help="print the thread names after each episode")
    ns = parser.parse_args()

    os.environ.setdefault("MUJOCO_GL", "egl")
    from sim.episode import run_episode

    memory_dir = tempfile.TemporaryDirectory()
    memory = str(Path(memory_dir.name) / "soak.db") if ns.memory else None
    print(f"{'ep':>3} {'scenario':24s} {'outcome':8s} {'sim_s':>6} {'total_min':>9} {'wall_s':>6} "
          f"{'rss_MB':>7} {'threads':>7} {'fds':>4}", flush=True)
    rows = []
    total_sim = 0.0
    episode = 0
    while total_sim < 60.0 * ns.sim_minutes and episode < ns.max_episodes:
        name = SCENARIOS[episode % len(SCENARIOS)]
        start = time.perf_counter()
        result = run_episode(name, seed=episode, detector=ns.detector, memory=memory)
        wall = time.perf_counter() - start
        summary = result.summary
        del result
        total_sim += summary["sim_time_s"]
        row = (rss_mb(), threads(), descriptors())
        rows.append(row)
        print(f"{episode:3d} {name:24s} {summary['outcome']:8s} {summary['sim_time_s']:6.1f} "
              f"{total_sim / 60.0:9.2f} {wall:6.1f} {row[0]:7.1f} {row[1]:7d} {row[2]:4d}", flush=True)
        if ns.names:
            print("    threads:", ", ".join(thread_names()), flush=True)
        episode += 1
    memory_dir.cleanup()
    if len(rows) > 6:
        print(f"\n{len(rows)} episodes, {total_sim / 60.0:.1f} simulated minutes ({ns.detector} detector"
              f"{', memory-first' if ns.memory else ''})")
        print(rss_report([r[0] for r in rows]))
        after = rows[5:]  # the first episodes load models and caches: steady state is after them
        print(f"threads: {min(r[1] for r in after)}..{max(r[1] for r in after)}; "
              f"descriptors: {min(r[2] for r in after)}..{max(r[2] for r in after)} (after the first five)")


if __name__ == "__main__":
    main()
