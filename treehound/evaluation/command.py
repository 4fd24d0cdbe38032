"""The ``treehound eval`` subcommand: run a suite, write its report, compare two runs.

Why: the command line is where a person asks "is this tree better than that one?"; the
work lives in the package, and this module only turns options into calls and bad input
into one line (``SuiteError`` and friends; the CLI maps them to exit status 2).

    treehound eval SUITE [--out DIR] [--workers N] [--ray [ADDRESS]] [--vlm-profile NAME]
                         [--detector NAME] [--max-worlds N] [--retry-errors] [--wall-limit S] [--memory-mb MB]
                         [--compare OTHER_DIR] [--no-plots] [--quiet] [--record DIR]
                         [--one-process-per-episode] [--detector-threads N]

Exit status: 0 when every episode has a record and none is an error, 1 when some are
errors, 2 on bad input, 130 when interrupted (what is done is kept; rerun to resume). Bad
input is found before any episode runs: the options first (``--workers`` in [1, 4 per CPU],
``--wall-limit`` in (0, 86400] s, ``--memory-mb`` 0 or in [256, 1048576] and within the host's
hard address-space limit, ``--vlm-profile`` and ``--detector`` known, ``--out`` a folder that
can be written), then the suite (:mod:`treehound.evaluation.suite_checks`).
"""

from __future__ import annotations

import argparse
import os
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Adds ``eval`` to the CLI's subparsers."""
    ev = sub.add_parser("eval", help="run a suite of episodes (pool or Ray) and report success rates")
    ev.add_argument("suite", help="a shipped suite (smoke, generalise, hard, agreeing) or a suite .yaml file")
    ev.add_argument("--out", default=None, metavar="DIR",
                    help="the run's folder: episodes.jsonl, report.md, PNGs (default: eval-<suite name>)")
    ev.add_argument("--workers", type=int, default=None, metavar="N",
                    help="episodes at once (pool) or CPUs of a local Ray instance (default: the cores; at most 4 "
                         "per core)")
    ev.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                    help="run on Ray: alone, a local instance; with an address (ray://host:10001, auto), a cluster")
    ev.add_argument("--vlm-profile", default=None, metavar="NAME",
                    help="one simulated-VLM profile for every episode, instead of the suite's "
                         "('default' passes none)")
    ev.add_argument("--detector", default=None, help="one detector for every episode, instead of the suite's")
    ev.add_argument("--max-worlds", type=int, default=None, metavar="N",
                    help="only the first N worlds, shared among the suite's world items in proportion "
                         "(a quick look; a later full run resumes from it)")
    ev.add_argument("--retry-errors", action="store_true", help="run again the episodes whose record is an error")
    ev.add_argument("--wall-limit", type=float, default=None, metavar="S",
                    help="wall seconds per episode before its worker is killed, at most 86400 (default: the suite's)")
    ev.add_argument("--memory-mb", type=int, default=None, metavar="MB",
                    help="address-space limit per episode worker, 0 for none, else 256 or more and within "
                         "the host's hard limit (default: the suite's)")
    ev.add_argument("--compare", default=None, metavar="OTHER_DIR",
                    help="print the difference from another run's episodes.jsonl (Fisher's exact test)")
    ev.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    ev.add_argument("--quiet", action="store_true", help="no progress bar")
    ev.add_argument("--one-process-per-episode", action="store_true",
                    help="start a fresh child for every episode instead of workers that run one after another "
                         "(the same records, slower: a fresh interpreter, world and detector session each time)")
    ev.add_argument("--detector-threads", type=int, default=None, metavar="N",
                    help="detector threads per worker (default: the cores shared among the workers)")
    ev.add_argument("--record", default=None, metavar="DIR",
                    help="record every episode as DIR/<episode key>.mcap (for Foxglove, replay and movie)")
    return ev


def _commit() -> str:
    """The driver's git commit (``unknown`` outside a checkout)."""
    root = Path(__file__).resolve().parents[2]
    try:
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=5)
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5)
        return (out.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")) if out.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def run(ns: argparse.Namespace) -> int:
    """Runs the ``eval`` subcommand.

    Raises:
        SuiteError: bad suite, options or comparison folder (the CLI prints it, exit 2).
    """
    from treehound.evaluation import backends, report
    from treehound.evaluation import suite_checks as checks
    from treehound.evaluation.suite import SuiteError, load_suite

    # Every option is checked before the suite is read (its worlds may take a while to generate).
    workers = ns.workers if ns.workers is not None else (os.cpu_count() or 1)
    checks.check_workers(workers)
    checks.check_limits(ns.wall_limit, ns.memory_mb, names=("--wall-limit", "--memory-mb"))
    if ns.memory_mb is not None:
        checks.check_host_memory(ns.memory_mb, "--memory-mb")
    if ns.vlm_profile is not None:
        checks.check_vlm([ns.vlm_profile], {}, where="--vlm-profile", indexed=False)
    if ns.detector is not None:
        checks.check_detectors([ns.detector], where="--detector", indexed=False)
    if ns.detector_threads is not None and not 1 <= ns.detector_threads <= 4 * (os.cpu_count() or 1):
        raise SuiteError(f"--detector-threads must be in [1, {4 * (os.cpu_count() or 1)}] (4 per CPU), "
                         f"got {ns.detector_threads}")
    if ns.max_worlds is not None and ns.max_worlds < 1:
        raise SuiteError(f"--max-worlds must be >= 1, got {ns.max_worlds}")
    if ns.out is not None:
        checks.check_out_dir(Path(ns.out), "--out", files=(backends.RESULTS_FILE, "report.md"))
    other = None
    if ns.compare is not None:
        other = backends.read_records(Path(ns.compare) / backends.RESULTS_FILE)
        if not other:
            raise SuiteError(f"--compare: no records in {Path(ns.compare) / backends.RESULTS_FILE}")
    suite = load_suite(ns.suite).with_overrides(vlm_profile=ns.vlm_profile, detector=ns.detector,
                                                max_worlds=ns.max_worlds)
    out = Path(ns.out or f"eval-{suite.name}")
    checks.check_out_dir(out, "--out", files=(backends.RESULTS_FILE, "report.md"))
    if ns.memory_mb is None:
        checks.check_host_memory(suite.memory_mb)
    record_dir = None
    if ns.record is not None:
        record_dir = Path(ns.record)
        if record_dir.exists() and not record_dir.is_dir():
            raise SuiteError(f"--record {record_dir}: exists and is not a directory")
        try:
            record_dir.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise SuiteError(f"--record {record_dir}: cannot create it ({error.strerror})") from None
        record_dir = str(record_dir.resolve())
    if ns.ray is not None:
        try:
            import ray  # noqa: F401
        except ImportError:
            raise SuiteError("--ray needs Ray: pip install 'treehound[ray]'") from None
        try:  # started (or joined) here so that a wrong address is one line, not a traceback
            backends.ray_init(ns.ray, workers)
        except Exception as error:
            first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            raise SuiteError(f"--ray {ns.ray}: cannot start or join Ray: {first}") from None
    total = len(suite.episodes())
    print(f"suite {suite.name}: {len(suite.worlds)} worlds x {len(suite.seeds)} seeds x {len(suite.trees)} trees x "
          f"{len(suite.patterns)} patterns x {len(suite.detectors)} detectors x {len(suite.vlm_profiles)} VLM profiles "
          f"= {total} episodes -> {out}/{backends.RESULTS_FILE} "
          f"({'Ray ' + ns.ray if ns.ray else f'pool of {workers}'})", flush=True)
    interrupted = False
    try:
        ran, skipped = backends.run_suite(suite, out, workers, ray_address=ns.ray, use_ray=ns.ray is not None,
                                          retry_errors=ns.retry_errors, progress=not ns.quiet,
                                          wall_s=ns.wall_limit, memory_mb=ns.memory_mb,
                                          extra={"driver_commit": _commit()}, record_dir=record_dir,
                                          reuse_workers=not ns.one_process_per_episode,
                                          threads=ns.detector_threads)
        print(f"ran {ran}, skipped {skipped} already in the file", flush=True)
    except KeyboardInterrupt:
        interrupted = True
        print("\ninterrupted: what is done is kept; run the same command again to resume", file=sys.stderr)
    latest = backends.latest_records(backends.read_records(out / backends.RESULTS_FILE))
    # In the suite's order (not the order episodes finished in): rows follow the suite's patterns.
    records = [latest[spec.key] for spec in suite.episodes() if spec.key in latest]
    command = "treehound eval " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if sys.argv[1:2] == ["eval"] \
        else None
    text = report.markdown_report(records, f"Suite {suite.name}: {len(records)} of {total} episodes", command)
    if other is not None:
        text += "\n## Compared with " + ns.compare + "\n\n" + report.compare(records, other, str(out), ns.compare) + "\n"
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.md").write_text(text, encoding="utf-8")
    if not ns.no_plots and records:
        report.plot(records, out, f"{suite.name} ({len(records)} episodes)")
    print(text)
    if interrupted:
        return 130
    return 1 if any(r.get("outcome") == "error" for r in records) else 0
