"""Benchmark of the hybrid mission patterns: a thin call of ``treehound eval`` on ``generalise``.

Why a thin call: the pattern figures in the README must come from one place, the same
suite, runner and report a team uses to compare its own trees. This script only runs
``treehound eval generalise`` once per simulated-VLM profile (``realistic``: deterministic
per view, errors correlated with distance, size and look-alikes, heavy-tailed latency,
answers in a real family's format; ``ideal``: the original independent-error oracle) into
``--out/generalise-<profile>`` and prints each report: per pattern, success rate with its
95 % Wilson interval over the worlds with a goal, false successes and timeouts over all
worlds, median and p90 robot-clock time to the goal, median VLM and detector calls.

The suite's worlds are generated from seeds 1000-1119, a range no constant was tuned on.
Each run resumes: a rerun (or ``treehound eval`` with the same ``--out``) skips the episodes
already recorded, so ``--max-worlds`` first and the whole suite later costs nothing twice.

Run: ``nice -n 10 .venv/bin/python bench/bench_patterns.py [--profile realistic|ideal|both]
[--max-worlds N] [--workers 2] [--out runs]``
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

PROFILES = ("realistic", "ideal")


def eval_argv(suite: str, out: Path, profile: str, workers: int, max_worlds: int | None) -> list[str]:
    """The ``treehound`` arguments that run ``suite`` under one VLM profile."""
    argv = ["eval", suite, "--out", str(out), "--workers", str(workers), "--vlm-profile", profile, "--quiet"]
    if max_worlds is not None:
        argv += ["--max-worlds", str(max_worlds)]
    return argv


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default="generalise", help="a shipped suite or a suite .yaml file")
    parser.add_argument("--profile", default="both", choices=list(PROFILES) + ["both"])
    parser.add_argument("--max-worlds", type=int, default=None, metavar="N",
                        help="only the first N worlds of the suite (shared among its world items)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="runs", help="parent folder of the per-profile run folders")
    ns = parser.parse_args()

    from treehound.cli import main as treehound

    status = 0
    for profile in PROFILES if ns.profile == "both" else (ns.profile,):
        name = Path(ns.suite).stem
        argv = eval_argv(ns.suite, Path(ns.out) / f"{name}-{profile}", profile, ns.workers, ns.max_worlds)
        print(f"\n$ treehound {' '.join(shlex.quote(a) for a in argv)}", flush=True)
        status = max(status, treehound(argv))
    return status


if __name__ == "__main__":
    sys.exit(main())
