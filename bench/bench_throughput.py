"""Benchmark of a suite's cost: episodes per CPU-hour, the old way beside the new, on the same worlds.

Runs the same episodes three times, one after another in one run, on this machine's cores:

    * ``old``: a child process per episode, the fp32 detector with its default threads (how
      every suite ran before workers lived);
    * ``workers``: living workers (:mod:`treehound.evaluation.workers`), the same fp32 detector,
      the cores shared among the workers' detectors; its trace hashes must equal ``old``'s
      episode by episode (the bench says so, or lists the ones that differ);
    * ``new``: living workers and ``yolo-auto``, resolved once for the run (the backend this
      CPU runs fastest among those that agree with fp32).

The episodes: ``--worlds`` generated worlds with the ``generalise`` suite's knobs and fresh
seeds (from ``--first-seed``; no constant was tuned on them), each with one pattern, the
patterns taken in turn, the realistic simulated VLM. Episodes per CPU-hour is episodes over
(wall hours x workers). Prints medians of per-episode wall time, the ratio new / old, a
projection of the ``generalise`` suite (600 episodes) on N machines, and asserts nothing.

With ``--old-code CHECKOUT`` (a worktree of an earlier commit, e.g. the one before workers
lived: ``git worktree add /tmp/before 6ea4094``) the old configuration also runs first with that
code, and the bench compares its trace hashes with today's child-per-episode fp32 run: the
lighter tick (identical frames reusing their boxes, the kept GL context) must change no trace.

Run: ``nice -n 10 .venv/bin/python bench/bench_throughput.py [--worlds 20] [--workers 2]
[--first-seed 5000] [--machines 1,4,16] [--cores 16] [--old-code CHECKOUT]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from treehound.evaluation.backends import run_pool  # noqa: E402
from treehound.evaluation.suite import Suite, suite_from_dict  # noqa: E402

PATTERNS = ("sequential", "parallel", "adaptive", "yolo_only", "vlm_only")
GENERALISE_EPISODES = 600


def bench_suite(worlds: int, first_seed: int, detector: str) -> Suite:
    """``worlds`` generated worlds (the generalise knobs), every pattern; see :func:`one_pattern_each`."""
    return suite_from_dict(bench_data(worlds, first_seed, detector))


def bench_data(worlds: int, first_seed: int, detector: str) -> dict:
    return {
        "name": "throughput",
        "worlds": [{"generate": {"seeds": {"start": first_seed, "stop": first_seed + worlds}, "arena": [8, 10],
                                 "distractors": [1, 4], "obstacles": [0, 2], "goal_distance": [1.5, 6.0],
                                 "time_limit_s": 180}, "family": "colour"}],
        "patterns": list(PATTERNS), "detectors": [detector], "vlm_profiles": ["realistic"],
        "limits": {"wall_s": 900, "memory_mb": 6144},
    }


def one_pattern_each(suite: Suite) -> list:
    """World i with pattern i mod 5: every world once, every pattern on a fifth of them."""
    return [spec for spec in suite.episodes()
            if PATTERNS.index(spec.pattern) == [w.id for w in suite.worlds].index(spec.world.id) % len(PATTERNS)]


def run_config(name: str, specs: list, suite: Suite, workers: int, reuse: bool) -> dict:
    records: list[dict] = []
    start = time.perf_counter()
    run_pool(specs, workers, suite.wall_s, suite.memory_mb, records.append, reuse_workers=reuse)
    wall = time.perf_counter() - start
    return summarise_records(name, records, wall, workers)


def summarise_records(name: str, records: list, wall: float, workers: int) -> dict:
    by_world = {r["key"].split("|detector=")[0]: r for r in records}
    return {"name": name, "wall_s": wall, "episodes": len(records),
            "per_cpu_hour": len(records) / (wall * workers / 3600.0),
            "episode_wall_s": [r.get("wall_s", 0.0) for r in records],
            "outcomes": {k: r["outcome"] for k, r in by_world.items()},
            "hashes": {k: (r.get("summary") or {}).get("trace_sha256") for k, r in by_world.items()},
            "errors": sum(r["outcome"] == "error" for r in records)}


#: Runs the ``old`` configuration with another checkout's code (``--old-code``): only what
#: every version of the suite API has (``suite_from_dict``, ``run_pool``), records as JSON lines.
OLD_CODE_SCRIPT = """
import json, os, sys
os.environ.setdefault("MUJOCO_GL", "egl")
from treehound.evaluation.backends import run_pool
from treehound.evaluation.suite import suite_from_dict

def main():
    data, patterns, workers = json.loads(sys.argv[1])
    suite = suite_from_dict(data)
    ids = [w.id for w in suite.worlds]
    specs = [s for s in suite.episodes() if patterns.index(s.pattern) == ids.index(s.world.id) % len(patterns)]
    run_pool(specs, workers, suite.wall_s, suite.memory_mb, lambda r: print(json.dumps(r), flush=True))

if __name__ == "__main__":
    main()
"""


def run_old_code(checkout: Path, worlds: int, first_seed: int, workers: int) -> dict:
    """The ``old`` row with the code of ``checkout`` (e.g. a worktree of the commit before workers lived)."""
    data = bench_data(worlds, first_seed, "yolo")
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", OLD_CODE_SCRIPT, json.dumps([data, list(PATTERNS), workers])],
                         cwd=checkout, env=env, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - start
    records = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]
    return summarise_records(f"old code ({checkout.name})", records, wall, workers)


def resolve_auto(threads: int) -> str:
    """The detector ``yolo-auto`` stands for on this machine (measured once, then cached)."""
    from sim.detector_choice import resolve_auto as resolve

    return resolve(threads=threads).kind


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--first-seed", type=int, default=5000)
    parser.add_argument("--machines", default="1,4,16", help="Ray cluster sizes to project generalise onto")
    parser.add_argument("--cores", type=int, default=16, help="cores per cluster machine")
    parser.add_argument("--old-code", type=Path, default=None, metavar="CHECKOUT",
                        help="also run the old configuration with this checkout's code (a worktree of an earlier "
                             "commit), first, and compare with it")
    ns = parser.parse_args()
    from treehound.evaluation.workers import default_threads

    auto = resolve_auto(default_threads(ns.workers))
    rows = []
    before = None
    if ns.old_code is not None:
        before = run_old_code(ns.old_code.resolve(), ns.worlds, ns.first_seed, ns.workers)
        print(f"  {before['name']}: {before['episodes']} episodes in {before['wall_s']:.0f} s", flush=True)
    for name, detector, reuse in (("old", "yolo", False), ("workers", "yolo", True), ("new", auto, True)):
        suite = bench_suite(ns.worlds, ns.first_seed, detector)
        rows.append(run_config(name, one_pattern_each(suite), suite, ns.workers, reuse))
        print(f"  {name}: {rows[-1]['episodes']} episodes in {rows[-1]['wall_s']:.0f} s", flush=True)
    old, workers, new = rows
    print(f"\n{ns.worlds} generated worlds (seeds {ns.first_seed}..{ns.first_seed + ns.worlds - 1}), one pattern each, "
          f"{ns.workers} workers on {os.cpu_count()} cores; yolo-auto chose {auto}\n")
    print("| configuration | detector | episodes | wall s | episodes per CPU-hour | median episode s | errors |")
    print("|---|---|---|---|---|---|---|")
    labels = {"old": ("a child per episode", "yolo (fp32)"), "workers": ("living workers", "yolo (fp32)"),
              "new": ("living workers", f"yolo-auto ({auto})")}
    if before is not None:
        print(f"| a child per episode, {before['name']} | yolo (fp32) | {before['episodes']} | {before['wall_s']:.0f} | "
              f"{before['per_cpu_hour']:.0f} | {statistics.median(before['episode_wall_s']):.2f} | {before['errors']} |")
    for row in rows:
        how, det = labels[row["name"]]
        print(f"| {how} | {det} | {row['episodes']} | {row['wall_s']:.0f} | {row['per_cpu_hour']:.0f} | "
              f"{statistics.median(row['episode_wall_s']):.2f} | {row['errors']} |")
    print(f"\nnew / old: {new['per_cpu_hour'] / old['per_cpu_hour']:.2f}x episodes per CPU-hour; "
          f"workers / old (detector unchanged): {workers['per_cpu_hour'] / old['per_cpu_hour']:.2f}x")
    if before is not None:
        same = sum(before["hashes"][k] == old["hashes"].get(k) for k in before["hashes"])
        print(f"new / {before['name']}: {new['per_cpu_hour'] / before['per_cpu_hour']:.2f}x episodes per CPU-hour; "
              f"trace hashes, {before['name']} vs old (same detector, code before and after): "
              f"{same}/{len(before['hashes'])} identical")
    differ = sorted(k for k in old["hashes"] if old["hashes"][k] != workers["hashes"].get(k))
    print(f"trace hashes, old vs workers (same detector): {len(old['hashes']) - len(differ)}/{len(old['hashes'])} "
          f"identical" + (f"; differ: {', '.join(differ)}" if differ else ""))
    same_outcome = sum(old["outcomes"][k] == new["outcomes"].get(k) for k in old["outcomes"])
    print(f"outcomes, old vs new (detector changed): {same_outcome}/{len(old['outcomes'])} the same")
    cpu_s = ns.workers * new["wall_s"] / max(new["episodes"], 1)
    print(f"\nper episode now: {cpu_s:.1f} CPU-s; generalise ({GENERALISE_EPISODES} episodes): "
          f"{GENERALISE_EPISODES * cpu_s / 3600:.2f} CPU-hours, {GENERALISE_EPISODES * cpu_s / ns.workers / 60:.0f} min "
          f"on this machine's {ns.workers} workers")
    for machines in (int(m) for m in ns.machines.split(",") if m):
        print(f"  on {machines} Ray node(s) of {ns.cores} cores: "
              f"{GENERALISE_EPISODES * cpu_s / (machines * ns.cores) / 60:.1f} min (the suite's episodes spread evenly)")


if __name__ == "__main__":
    main()
