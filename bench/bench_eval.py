"""Benchmark of the ``treehound eval`` backends: episodes per minute, pool and Ray, 1 and 2 workers.

Runs the same suite (default: ``smoke``) four times, side by side in one run: the local
process pool with 1 and 2 workers, and a local Ray instance with 1 and 2 CPUs, each into a
fresh folder. Prints the wall time and episodes per minute of each (Ray's start-up is timed
apart), checks that every configuration produced the same trace hashes, and projects the
wall time of the ``generalise`` suite on a cluster of N machines from the measured
per-episode cost. It asserts nothing.

Run: ``nice -n 10 .venv/bin/python bench/bench_eval.py [--suite smoke] [--vlm-profile default]
[--detector yolo] [--machines 1,4,16] [--cores 16]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from treehound.evaluation.backends import RESULTS_FILE, read_records, run_suite  # noqa: E402
from treehound.evaluation.suite import load_suite  # noqa: E402


def one_config(suite, backend: str, workers: int, root: Path) -> dict:
    out = root / f"{backend}{workers}"
    startup = 0.0
    if backend == "ray":
        import ray

        t0 = time.perf_counter()
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, configure_logging=False,
                 runtime_env={"env_vars": {"MUJOCO_GL": os.environ["MUJOCO_GL"]}})
        startup = time.perf_counter() - t0
    t0 = time.perf_counter()
    run_suite(suite, out, workers, use_ray=backend == "ray", progress=False)
    wall = time.perf_counter() - t0
    records = read_records(out / RESULTS_FILE)
    return {"backend": backend, "workers": workers, "episodes": len(records), "wall_s": wall, "startup_s": startup,
            "per_min": 60.0 * len(records) / wall,
            "episode_wall_s": [r.get("wall_s", 0.0) for r in records],
            "hashes": {r["key"]: (r.get("summary") or {}).get("trace_sha256") for r in records},
            "errors": sum(r["outcome"] == "error" for r in records)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default="smoke")
    parser.add_argument("--vlm-profile", default="default", help="'default' until the realistic profile exists")
    parser.add_argument("--detector", default=None)
    parser.add_argument("--machines", default="1,4,16", help="cluster sizes to project generalise onto")
    parser.add_argument("--cores", type=int, default=16, help="cores per cluster machine")
    ns = parser.parse_args()
    suite = load_suite(ns.suite).with_overrides(vlm_profile=ns.vlm_profile, detector=ns.detector)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for backend in ("pool", "ray"):
            for workers in (1, 2):
                rows.append(one_config(suite, backend, workers, Path(tmp)))
                print(f"  done: {backend} x{workers} in {rows[-1]['wall_s']:.0f} s", flush=True)

    print(f"\nsuite {suite.name}: {len(suite.episodes())} episodes (VLM profile {ns.vlm_profile}); "
          f"{os.cpu_count()} cores on this machine, shared with whatever else runs")
    header = f"{'backend':8s} {'workers':>7s} {'wall (s)':>9s} {'episodes/min':>13s} {'speed-up':>9s} {'start-up (s)':>13s}"
    print(header)
    print("-" * len(header))
    base = {r["backend"]: r["per_min"] for r in rows if r["workers"] == 1}
    for r in rows:
        print(f"{r['backend']:8s} {r['workers']:7d} {r['wall_s']:9.1f} {r['per_min']:13.1f} "
              f"{r['per_min'] / base[r['backend']]:8.2f}x {r['startup_s']:13.1f}")
    same = all(r["hashes"] == rows[0]["hashes"] for r in rows)
    print(f"trace hashes identical across all four runs: {same}; error lines: {sum(r['errors'] for r in rows)}")

    # Projection: generalise's episodes at the single-worker cost of this suite's episodes,
    # scaled by its longer worlds (their time limits), spread over machines x cores, at the
    # parallel efficiency measured here; the longest episode bounds the tail.
    generalise = load_suite("generalise")
    one = next(r for r in rows if r["backend"] == "ray" and r["workers"] == 1)
    two = next(r for r in rows if r["backend"] == "ray" and r["workers"] == 2)
    efficiency = min(1.0, two["per_min"] / (2 * one["per_min"]))
    per_episode = statistics.mean(one["episode_wall_s"])
    scale = statistics.mean(w.scenario.time_limit_s for w in generalise.worlds) / \
        statistics.mean(s.world.scenario.time_limit_s for s in suite.episodes())
    serial = len(generalise.episodes()) * per_episode * scale
    print(f"\ngeneralise: {len(generalise.episodes())} episodes; at {per_episode:.1f} s/episode here x {scale:.1f} "
          f"(longer worlds) ~ {serial / 3600:.1f} h on one core; parallel efficiency at 2 workers {efficiency:.2f}")
    for machines in (int(m) for m in ns.machines.split(",") if m):
        slots = machines * ns.cores
        hours = serial / (slots * efficiency) / 3600 + one["startup_s"] / 3600
        print(f"  {machines:3d} machine(s) x {ns.cores} cores: ~{60 * hours:.0f} min "
              f"(no less than the longest episode, ~{per_episode * scale * 2:.0f} s)")


if __name__ == "__main__":
    main()
