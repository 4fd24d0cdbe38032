"""Benchmark of spatial memory: store throughput, and memory-first vs blind missions. Asserts nothing.

Part 1 (the SQLite store, ``perception.memory``): inserts of 10k and 100k observations
(bulk transactions of 1000, and single durable commits), then per-query latency (median,
p95) of a recency-weighted text query, the latest verified sighting of a description, and
"what is within 1 m of a point". Descriptions are colour x object x wording combinations
(a few hundred distinct texts, as a robot's memory would hold); positions are spread over a
40 m x 40 m site. Text queries run with the sentence model when the ``[memory]`` extra is
installed (query embeddings cached, as a robot repeats its words; the cold first query is
printed too), else with the lexical fallback.

Part 2 (missions): over seeded "find the <colour> ball" worlds (``seeded_colour_scenario``,
from ``--first-seed``: pick seeds no constant was tuned on), episode 1 finds the ball and
writes a fresh memory file; episode 2 starts the robot elsewhere (``sim.scenarios.revisit``)
and runs once blind and once memory-first. Three cases: the object not moved; moved since
(``goal_moved``); and an object seen but never searched for — episode 2 looks for another
ball of the world, one that episode 1's memory holds a sighting of (any tier; worlds where it
saw none are left out and counted). Printed per case: success rates, median sim time to
success, the ratio of medians and the median of the per-world ratios blind / memory, and
the worlds where memory failed and blind succeeded.

Run: ``.venv/bin/python bench/bench_memory.py [--sizes 10000,100000] [--worlds 20] [--moved 5] [--seen 10]
[--first-seed 0] [--jobs 2]``
"""

from __future__ import annotations

import argparse
import multiprocessing
import statistics
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

COLOURS = ["red", "blue", "green", "yellow", "purple", "orange", "white", "black", "grey", "brown", "pink", "cyan"]
OBJECTS = [("sports ball", "ball"), ("sports ball", "football"), ("bottle", "bottle"), ("cup", "cup"),
           ("cup", "mug"), ("suitcase", "suitcase"), ("chair", "chair"), ("backpack", "backpack")]
WORDINGS = ["{c} {o}", "the {c} {o}", "a small {c} {o}", "{c} {o} on the floor"]


def _rows(n: int, rng: np.random.Generator) -> list[tuple]:
    rows = []
    for i in range(n):
        label, noun = OBJECTS[int(rng.integers(len(OBJECTS)))]
        text = WORDINGS[int(rng.integers(len(WORDINGS)))].format(c=COLOURS[int(rng.integers(len(COLOURS)))], o=noun)
        x, y = (float(v) for v in rng.uniform(-20, 20, size=2))
        source = "vlm_verified" if rng.random() < 0.3 else "yolo"
        rows.append((label, text, (x, y, 0.15), float(i), source, float(rng.uniform(0.3, 1.0))))
    return rows


def _timed(fn, repeats: int) -> tuple[float, float]:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    samples.sort()
    return statistics.median(samples) * 1e3, samples[int(0.95 * (len(samples) - 1))] * 1e3


def store_bench(sizes: list[int]) -> None:
    from perception.memory import SpatialMemory
    from perception.text_similarity import default_embedder

    embedder = default_embedder()
    print(f"text embedder: {embedder.name}")
    rng = np.random.default_rng(0)
    queries = ["crimson ball", "red football", "a blue mug", "green bottle", "brown suitcase", "the yellow ball"]
    header = (f"{'size':>7s} {'bulk ins/s':>10s} {'durable ins/s':>13s} {'open ms':>8s} {'text ms (p95)':>14s} "
              f"{'cold text ms':>12s} {'latest ms (p95)':>16s} {'near 1m ms (p95)':>17s}")
    print(header)
    print("-" * len(header))
    with tempfile.TemporaryDirectory() as tmp:
        for size in sizes:
            path = Path(tmp) / f"m{size}.db"
            rows = _rows(size, rng)
            memory = SpatialMemory(path, embedder=embedder, durable=False)
            start = time.perf_counter()
            for i in range(0, size, 1000):
                memory.remember_many(rows[i:i + 1000])
            bulk = size / (time.perf_counter() - start)
            memory.close()
            start = time.perf_counter()
            memory = SpatialMemory(path, embedder=embedder)  # durable: synchronous=FULL
            opened_ms = (time.perf_counter() - start) * 1e3
            extra = _rows(200, rng)
            start = time.perf_counter()
            for row in extra:
                memory.remember(*row[:3], float(size + 1), *row[4:])
            durable = len(extra) / (time.perf_counter() - start)
            now = float(size + 2)
            cold_start = time.perf_counter()
            memory.query_text(f"a scarlet sphere near wall {size}", now=now)  # not in the cache yet
            cold_ms = (time.perf_counter() - cold_start) * 1e3
            for q in queries:  # warm the query-embedding cache, as a robot repeats its words
                memory.query_text(q, now=now)
            qi = iter(range(10**9))
            text_ms = _timed(lambda: memory.query_text(queries[next(qi) % len(queries)], now=now, k=5), 200)
            latest_ms = _timed(lambda: memory.latest_verified(queries[next(qi) % len(queries)]), 200)
            points = rng.uniform(-20, 20, size=(200, 2))
            pi = iter(range(10**9))
            near_ms = _timed(lambda: memory.query_near(*points[next(pi) % 200], 1.0), 200)
            memory.close()
            print(f"{size:7d} {bulk:10.0f} {durable:13.0f} {opened_ms:8.1f} {text_ms[0]:6.2f} ({text_ms[1]:5.2f}) "
                  f"{cold_ms:12.1f} {latest_ms[0]:7.2f} ({latest_ms[1]:5.2f}) {near_ms[0]:8.2f} ({near_ms[1]:5.2f})")


CASES = {"same": "object not moved", "moved": "object moved", "seen": "seen, never searched for"}


def seen_other(scenario, memory_path: Path):
    """Another ball of the world that the memory holds a sighting of (None when it holds none).

    The ball is the nearest-to-a-sighting of the world's other balls; its query is its colour
    (a generated world names each ball by its colour).
    """
    from dataclasses import replace

    from perception.memory import SpatialMemory

    with SpatialMemory(memory_path) as memory:
        records = [o for o in memory.all() if o.label == "sports ball" and not o.verified]
    best = None
    for obj in scenario.objects:
        if obj.name == scenario.goal or obj.cls != "sports ball":
            continue
        d = min((((o.position[0] - obj.x) ** 2 + (o.position[1] - obj.y) ** 2) ** 0.5 for o in records),
                default=float("inf"))
        if d <= 0.5 and (best is None or d < best[0]):
            best = (d, obj)
    if best is None:
        return None
    obj = best[1]
    return replace(scenario, name=f"{scenario.name}_{obj.name}", goal=obj.name, query=f"{obj.name} ball")


def world(job: tuple[int, str, str]) -> dict:
    import sim  # noqa: F401  (headless GL in the worker)
    from sim.episode import run_episode
    from sim.scenarios import goal_moved, revisit, seeded_colour_scenario

    seed, detector, case = job
    first = seeded_colour_scenario(seed)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "memory.db"
        e1 = run_episode(first, detector=detector, seed=seed, memory=path).summary
        if case == "seen":
            other = seen_other(first, path)
            if other is None:
                return {"seed": seed, "case": case, "first": e1["outcome"], "skipped": True}
            second = revisit(other, seed)
        else:
            second = revisit(goal_moved(first, seed) if case == "moved" else first, seed)
        blind = run_episode(second, detector=detector, seed=seed + 1).summary
        recall = run_episode(second, detector=detector, seed=seed + 1, memory=path).summary
    hit = recall["memory_recalled"]
    return {"seed": seed, "case": case, "first": e1["outcome"], "blind": blind["outcome"], "skipped": False,
            "blind_t": blind["sim_time_s"], "memory": recall["outcome"], "memory_t": recall["sim_time_s"],
            "recalled": hit is not None, "tier": None if hit is None else hit["source"],
            "stale": len(recall["memory_marked_stale"]), "remembered": len(recall["memory_remembered"]),
            "noted": sum(recall.get("memory_noted", {}).values()), "query": second.query,
            "local_s": recall.get("memory_effect", {}).get("local_search_s", 0.0),
            "wall_s": e1["wall_s"] + blind["wall_s"] + recall["wall_s"]}


def mission_bench(worlds: int, moved: int, seen: int, detector: str, jobs: int, first_seed: int = 0) -> None:
    work = ([(first_seed + s, detector, "same") for s in range(worlds)]
            + [(first_seed + s, detector, "moved") for s in range(moved)]
            + [(first_seed + s, detector, "seen") for s in range(seen)])
    # spawn, not fork: the store benchmark may have started torch's thread pools in this process,
    # and a forked child of a threaded torch can hang.
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        rows = list(pool.map(world, work))
    print(f"\nmissions: sequential pattern, detector {detector}, simulated VLM; seeds from {first_seed}; "
          "episode 2 starts the robot elsewhere")
    for case, label in CASES.items():
        subset = [r for r in rows if r["case"] == case and not r["skipped"]]
        skipped = [r for r in rows if r["case"] == case and r["skipped"]]
        if not subset:
            continue
        both = [r for r in subset if r["blind"] == "success" and r["memory"] == "success" and r["first"] == "success"]
        ratios = [r["blind_t"] / r["memory_t"] for r in both]
        worse = [r["seed"] for r in subset if r["blind"] == "success" and r["memory"] != "success"]
        left_out = f" ({len(skipped)} left out: nothing of another ball remembered)" if skipped else ""
        print(f"{label}: {len(subset)} worlds{left_out}; "
              f"episode 1 success {sum(r['first'] == 'success' for r in subset)}/"
              f"{len(subset)}; episode 2 blind success {sum(r['blind'] == 'success' for r in subset)}, "
              f"memory-first success {sum(r['memory'] == 'success' for r in subset)}; "
              f"memory failed where blind succeeded: {worse or 'none'}")
        if both:
            blind_median = statistics.median(r["blind_t"] for r in both)
            memory_median = statistics.median(r["memory_t"] for r in both)
            print(f"  median sim time to success: blind {blind_median:.1f} s, memory-first {memory_median:.1f} s; "
                  f"ratio blind/memory median {statistics.median(ratios):.2f}x "
                  f"(min {min(ratios):.2f}, max {max(ratios):.2f}; ratio of medians "
                  f"{blind_median / memory_median:.2f}x)")
        tiers = {t: sum(r["tier"] == t for r in subset) for t in ("vlm_verified", "vlm_named", "yolo")}
        print(f"  recalled {sum(r['recalled'] for r in subset)} (by tier {tiers}), marked stale "
              f"{sum(r['stale'] for r in subset)}, remembered {sum(r['remembered'] for r in subset)}, "
              f"noted on the way {sum(r['noted'] for r in subset)}; the search at the recalled place took "
              f"{statistics.median(r['local_s'] for r in subset):.1f} s (median)")
        for r in subset:
            print(f"    seed {r['seed']:3d} {r['query']!r:16s}: ep1 {r['first']:8s} blind {r['blind']:8s} "
                  f"{r['blind_t']:6.1f} s  memory {r['memory']:8s} {r['memory_t']:6.1f} s  recalled {r['tier']}  "
                  f"stale {r['stale']}  local search {r['local_s']:5.1f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10000,100000")
    parser.add_argument("--worlds", type=int, default=20)
    parser.add_argument("--moved", type=int, default=5)
    parser.add_argument("--seen", type=int, default=5, help="worlds of the seen-never-searched case")
    parser.add_argument("--first-seed", type=int, default=0, help="the first world seed of every case")
    parser.add_argument("--detector", default="yolo")
    parser.add_argument("--jobs", type=int, default=2)
    ns = parser.parse_args()
    sizes = [int(s) for s in ns.sizes.split(",") if s]
    if sizes:
        store_bench(sizes)
    if ns.worlds or ns.moved or ns.seen:
        mission_bench(ns.worlds, ns.moved, ns.seen, ns.detector, ns.jobs, ns.first_seed)


if __name__ == "__main__":
    main()
