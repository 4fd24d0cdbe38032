"""Benchmark of the hybrid mission patterns: prints a table, asserts nothing.

Each pattern and both baselines run over the same seeded "find the <colour> ball" worlds
(``sim.scenarios.seeded_colour_scenario``: the goal ball among one to three balls of other
colours, some with a crate in the way) plus a few worlds without the goal ball, with the
simulated VLM under one or both profiles (``realistic``: deterministic per view, errors
correlated with distance, size and look-alikes, heavy-tailed latency; ``ideal``: the
original independent-error oracle). Per pattern and profile it prints the success rate over
the worlds with the goal ball, false successes over all worlds, the median sim time to
success, VLM calls per mission, and how the worlds without a goal ended.

The worlds are seeds ``--first-seed`` on (default 7000, a range no constant was tuned on;
the empty worlds start at ``--first-seed + 1000``).

Run: ``nice -n 10 .venv/bin/python bench/bench_patterns.py [--worlds 30] [--empty 5]
[--profile realistic|ideal|both] [--patterns sequential,...] [--detector yolo] [--jobs 2]``
"""

from __future__ import annotations

import argparse
import statistics
from concurrent.futures import ProcessPoolExecutor

PATTERNS = ("sequential", "parallel", "adaptive", "yolo_only", "vlm_only")
PROFILES = ("realistic", "ideal")


def one(job: tuple[str, int, bool, str, str, str]) -> dict:
    import sim  # noqa: F401  (headless GL in the worker)
    from sim.episode import run_episode
    from sim.scenarios import seeded_colour_scenario

    pattern, seed, with_goal, detector, profile, family = job
    scenario = seeded_colour_scenario(seed, with_goal=with_goal)
    options = {"profile": profile} if profile == "ideal" else {"profile": profile, "family": family}
    s = run_episode(scenario, detector=detector, seed=seed, args={"pattern": pattern}, vlm_options=options).summary
    return {"pattern": pattern, "seed": seed, "goal": with_goal, "profile": profile, "outcome": s["outcome"],
            "sim_time_s": s["sim_time_s"], "vlm_calls": s["vlm_calls"], "wall_s": s["wall_s"]}


def table(rows: list[dict], patterns: list[str], profile: str) -> None:
    header = (f"{'pattern':12s} {'success':>9s} {'false succ.':>11s} {'median t (s)':>13s} "
              f"{'VLM calls':>10s} {'no goal: refused':>17s}")
    print(header)
    print("-" * len(header))
    for pattern in patterns:
        mine = [r for r in rows if r["pattern"] == pattern and r["profile"] == profile]
        if not mine:
            continue
        with_goal = [r for r in mine if r["goal"]]
        empty = [r for r in mine if not r["goal"]]
        wins = [r for r in with_goal if r["outcome"] == "success"]
        false = sum(r["outcome"] == "false_success" for r in mine)
        refused = sum(r["outcome"] in ("failure", "timeout") for r in empty)
        median_t = statistics.median(r["sim_time_s"] for r in wins) if wins else float("nan")
        calls = statistics.mean(r["vlm_calls"] for r in mine)
        rate = 100 * len(wins) / len(with_goal) if with_goal else float("nan")
        print(f"{pattern:12s} {rate:8.0f}% {false:11d} {median_t:13.1f} {calls:10.1f} {refused:>12d}/{len(empty)}")
    misses = [(r["pattern"], r["seed"], r["outcome"]) for r in rows
              if r["profile"] == profile and r["goal"] and r["outcome"] != "success"]
    false_ones = [(r["pattern"], r["seed"]) for r in rows
                  if r["profile"] == profile and not r["goal"] and r["outcome"] == "false_success"]
    if misses:
        print("not successful (pattern, seed, outcome):", misses)
    if false_ones:
        print("false success without a goal (pattern, seed):", false_ones)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=30, help="seeded worlds with the goal ball")
    parser.add_argument("--empty", type=int, default=5, help="seeded worlds without one")
    parser.add_argument("--first-seed", type=int, default=7000, help="first world seed")
    parser.add_argument("--detector", default="yolo")
    parser.add_argument("--profile", default="realistic", choices=list(PROFILES) + ["both"])
    parser.add_argument("--family", default="qwen2.5-vl", help="the realistic VLM's answer family")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--patterns", default=",".join(PATTERNS))
    ns = parser.parse_args()
    patterns = [p for p in ns.patterns.split(",") if p]
    unknown = [p for p in patterns if p not in PATTERNS]
    if unknown:
        parser.error(f"unknown pattern(s) {', '.join(unknown)} (known: {', '.join(PATTERNS)})")
    profiles = list(PROFILES) if ns.profile == "both" else [ns.profile]
    jobs = []
    for profile in profiles:
        for p in patterns:
            if profile == "ideal" and p == "yolo_only" and "realistic" in profiles:
                continue  # no VLM: the same runs under either profile
            jobs += [(p, ns.first_seed + i, True, ns.detector, profile, ns.family) for i in range(ns.worlds)]
            jobs += [(p, ns.first_seed + 1000 + i, False, ns.detector, profile, ns.family) for i in range(ns.empty)]
    with ProcessPoolExecutor(max_workers=ns.jobs) as pool:
        rows = list(pool.map(one, jobs))

    for profile in profiles:
        described = ("realistic: deterministic per view, correlated errors, lognormal latency median 2.5 s, "
                     f"family {ns.family}" if profile == "realistic" else
                     "ideal: 3 s +- 1 s latency, 3 % independent misses / wrong answers / hallucinations / "
                     "malformed text")
        print(f"\nworlds: seeds {ns.first_seed}.. ({ns.worlds} with the goal ball) + {ns.first_seed + 1000}.. "
              f"({ns.empty} without); detector: {ns.detector}; simulated VLM {described}")
        table(rows + ([r | {"profile": profile} for r in rows if r["pattern"] == "yolo_only"]
                      if profile == "ideal" and "realistic" in profiles else []), patterns, profile)


if __name__ == "__main__":
    main()
