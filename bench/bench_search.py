"""Benchmark of the search: exploration from the seen map beside the fixed vantage list, same worlds.

Why: the exploring search must pay for itself in robot time and metres, not only in success.
This runs one suite twice in one invocation — ``search: explore`` (the default) and
``search: vantage`` (the ring of vantage points the simulator computes from the arena, the
baseline) — through ``treehound eval`` (same runner, same seeds, same worlds), then prints per
pattern and family: success, false successes, and on the worlds both searches solved the
median robot-clock time to the goal and the median metres driven, with their ratio (explore /
vantage, below 1 is better), side by side from this one run.

Run: ``nice -n 10 .venv/bin/python bench/bench_search.py [--suite hard] [--max-worlds N]
[--workers 2] [--out runs/search] [--explore-run DIR]``; a rerun resumes both halves.
``--explore-run`` takes the explore half from a finished ``treehound eval`` of the same suite
(the default search is ``explore``), so only the baseline is run; the table pairs the episodes
both halves hold.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

import yaml

SEARCHES = ("explore", "vantage")


def suite_with_search(suite: str, search: str, folder: Path) -> Path:
    """A copy of ``suite`` whose episodes all run with ``search`` (its ``args`` otherwise kept)."""
    from treehound.evaluation.suite import suite_path

    source = suite_path(suite)
    data = yaml.safe_load(source.read_text())
    data["name"] = f"{data['name']}-{search}"
    data["args"] = {**data.get("args", {}), "search": search}
    for item in data.get("worlds", []):  # world files named relative to the suite stay found
        if isinstance(item, dict) and isinstance(item.get("file"), str):
            item["file"] = str((source.parent / item["file"]).resolve())
    out = folder / f"{data['name']}.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def read_records(path: Path) -> dict[tuple, dict]:
    """Episode records by (world, pattern, seed)."""
    records = {}
    for line in path.read_text().splitlines():
        record = json.loads(line)
        records[(record["world"], record["pattern"], record["seed"])] = record
    return records


def _median(values: list[float]) -> str:
    return f"{statistics.median(values):.1f}" if values else "-"


def _row(runs: dict[str, dict[tuple, dict]], labels: list[str], episode_keys: list[tuple]) -> str:
    """One table row: successes, false successes and, on the episodes both searches solved,
    the median time and metres of each with their ratio (explore / vantage)."""
    got = {s: [runs[s][k] for k in episode_keys] for s in SEARCHES}
    wins = {s: sum(r["outcome"] == "success" for r in got[s]) for s in SEARCHES}
    false = {s: sum(r["outcome"] == "false_success" for r in got[s]) for s in SEARCHES}
    both = [k for k in episode_keys if all(runs[s][k]["outcome"] == "success" for s in SEARCHES)]
    times = {s: [runs[s][k]["summary"]["sim_time_s"] for k in both] for s in SEARCHES}
    metres = {s: [runs[s][k]["summary"].get("distance_m", 0.0) for k in both] for s in SEARCHES}

    def ratio(values: dict[str, list[float]]) -> str:
        if not both or statistics.median(values["vantage"]) <= 0:
            return "-"
        return f"{statistics.median(values['explore']) / statistics.median(values['vantage']):.2f}"

    return (f"| {' | '.join(labels)} | {len(episode_keys)} | {wins['explore']} / {wins['vantage']} | "
            f"{false['explore']} / {false['vantage']} | {len(both)} | {_median(times['explore'])} / "
            f"{_median(times['vantage'])}, {ratio(times)} | {_median(metres['explore'])} / "
            f"{_median(metres['vantage'])}, {ratio(metres)} |")


def compare(runs: dict[str, dict[tuple, dict]]) -> str:
    """The side-by-side tables (Markdown) of the two searches' records: per pattern (and all
    patterns together), then per pattern and family."""
    paired = [key for key in runs["explore"] if key in runs["vantage"]]  # the run's own order
    families: dict[tuple, list[tuple]] = defaultdict(list)
    patterns: dict[str, list[tuple]] = defaultdict(list)
    for key in paired:
        record = runs["explore"][key]
        families[(record["pattern"], record["family"])].append(key)
        patterns[record["pattern"]].append(key)
    columns = ("episodes | success explore / vantage | false success | both found | time to goal s (explore / "
               "vantage, ratio) | metres driven (explore / vantage, ratio) |")
    rows = [f"| pattern | {columns}", "|---|---|---|---|---|---|---|"]
    rows += [_row(runs, [pattern], keys) for pattern, keys in patterns.items()]
    rows += [_row(runs, ["all"], paired), "", f"| pattern | family | {columns}", "|---|---|---|---|---|---|---|---|"]
    rows += [_row(runs, [pattern, family], keys) for (pattern, family), keys in sorted(families.items())]
    return "\n".join(rows)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default="hard", help="a shipped suite or a suite .yaml file")
    parser.add_argument("--max-worlds", type=int, default=None, metavar="N")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="runs/search", help="parent folder of the two run folders")
    parser.add_argument("--explore-run", default=None, metavar="DIR",
                        help="an eval run of the suite with the default search, used as the explore half")
    ns = parser.parse_args()

    from treehound.cli import main as treehound

    status = 0
    runs = {}
    with tempfile.TemporaryDirectory() as folder:
        for search in SEARCHES:
            if search == "explore" and ns.explore_run is not None:
                runs[search] = read_records(Path(ns.explore_run) / "episodes.jsonl")
                continue
            suite = suite_with_search(ns.suite, search, Path(folder))
            out = Path(ns.out) / f"{Path(ns.suite).stem}-{search}"
            argv = ["eval", str(suite), "--out", str(out), "--workers", str(ns.workers), "--quiet", "--no-plots"]
            if ns.max_worlds is not None:
                argv += ["--max-worlds", str(ns.max_worlds)]
            print(f"$ treehound {' '.join(argv)}", flush=True)
            status = max(status, treehound(argv))
            runs[search] = read_records(out / "episodes.jsonl")
    print(compare(runs))
    return status


if __name__ == "__main__":
    sys.exit(main())
