"""Benchmark of the hybrid mission patterns: prints a table, asserts nothing.

Each pattern and both baselines run over the same seeded "find the <colour> ball" worlds
(``sim.scenarios.seeded_colour_scenario``: the goal ball among one to three balls of other
colours, some with a crate in the way) plus a few worlds without the goal ball, with the
simulated VLM at its default latency and error rates. Per pattern it prints the success
rate over the worlds with the goal ball, false successes over all worlds, the median sim time
to success, and VLM calls per mission.

Run: ``.venv/bin/python bench/bench_patterns.py [--worlds 20] [--empty 5] [--detector yolo] [--jobs 2]``
"""

from __future__ import annotations

import argparse
import statistics
from concurrent.futures import ProcessPoolExecutor

PATTERNS = ("sequential", "parallel", "adaptive", "yolo_only", "vlm_only")


def one(job: tuple[str, int, bool, str]) -> dict:
    import sim  # noqa: F401  (headless GL in the worker)
    from sim.episode import run_episode
    from sim.scenarios import seeded_colour_scenario

    pattern, seed, with_goal, detector = job
    scenario = seeded_colour_scenario(seed, with_goal=with_goal)
    s = run_episode(scenario, detector=detector, seed=seed, args={"pattern": pattern}).summary
    return {"pattern": pattern, "seed": seed, "goal": with_goal, "outcome": s["outcome"],
            "sim_time_s": s["sim_time_s"], "vlm_calls": s["vlm_calls"], "wall_s": s["wall_s"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=20, help="seeded worlds with the goal ball")
    parser.add_argument("--empty", type=int, default=5, help="seeded worlds without one")
    parser.add_argument("--detector", default="yolo")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--patterns", default=",".join(PATTERNS))
    ns = parser.parse_args()
    patterns = [p for p in ns.patterns.split(",") if p]
    jobs = [(p, seed, True, ns.detector) for p in patterns for seed in range(ns.worlds)]
    jobs += [(p, 1000 + seed, False, ns.detector) for p in patterns for seed in range(ns.empty)]
    with ProcessPoolExecutor(max_workers=ns.jobs) as pool:
        rows = list(pool.map(one, jobs))

    print(f"worlds: {ns.worlds} with the goal ball + {ns.empty} without; detector: {ns.detector}; simulated VLM "
          "(3 s +- 1 s latency, 3 % misses / wrong answers / hallucinations / malformed text)")
    header = (f"{'pattern':12s} {'success':>9s} {'false succ.':>11s} {'median t (s)':>13s} "
              f"{'VLM calls':>10s} {'refused (no goal)':>17s}")
    print(header)
    print("-" * len(header))
    for pattern in patterns:
        mine = [r for r in rows if r["pattern"] == pattern]
        with_goal = [r for r in mine if r["goal"]]
        empty = [r for r in mine if not r["goal"]]
        wins = [r for r in with_goal if r["outcome"] == "success"]
        false = sum(r["outcome"] == "false_success" for r in mine)
        refused = sum(r["outcome"] in ("failure", "timeout") for r in empty)
        median_t = statistics.median(r["sim_time_s"] for r in wins) if wins else float("nan")
        calls = statistics.mean(r["vlm_calls"] for r in mine)
        print(f"{pattern:12s} {100 * len(wins) / len(with_goal):8.0f}% {false:11d} {median_t:13.1f} "
              f"{calls:10.1f} {refused:>11d}/{len(empty)}")
    failures = [(r["pattern"], r["seed"], r["outcome"]) for r in rows if r["goal"] and r["outcome"] != "success"]
    if failures:
        print("\nnot successful (pattern, seed, outcome):", failures)


if __name__ == "__main__":
    main()
