"""Benchmark of recording a run (``--record``): prints figures, asserts nothing.

Figures (medians over repeats, measured side by side in one run, with and without recording
alternating so that a busy machine weighs on both alike):
    * the real-time factor of whole missions (simulated seconds per wall second, the
      recorder's closing writes included) without and with ``--record``, and the slowdown;
    * the recording's size per simulated minute.

Targets: under 20 % slower, under 20 MB per simulated minute. With the ground-truth detector
the recorder renders the colour frame the run did not (its detector reads segmentation), so
it costs more there than with YOLO, whose frames it only compresses.

With ``--live`` it measures the live view instead: the median tick (the summary's
``latency_ms.tick``: the tree's own tick), the wall milliseconds per tick (the tick plus the
recorder's ``on_tick``, where a viewer that made the run wait would show) and the real-time
factor, of runs without a recorder, recording to a file only, served to a reading viewer and with a viewer that subscribed and
stopped reading; the trace hashes must be the same.

Run: ``nice -n 10 .venv/bin/python bench/bench_record.py [--scenario NAME] [--repeats N] [--detector D ...] [--live]``
(``PYTHONPATH=.``: ``--live`` uses the tests' viewer, ``tests/live_viewer.py``).
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import sim  # noqa: F401  (headless GL)
from sim.episode import run_episode
from treehound.recording.recorder import Recorder


def one_run(scenario: str, detector: str, query: str, record: Path | None) -> tuple[float, float, int, str]:
    """One episode: (simulated seconds, wall seconds, file bytes, trace hash)."""
    recorder = Recorder(record) if record is not None else None
    start = time.perf_counter()
    episode = run_episode(scenario, detector=detector, args={"query": query} if query else None, recorder=recorder)
    if recorder is not None:
        recorder.finish(episode.summary)
    wall = time.perf_counter() - start
    size = record.stat().st_size if record is not None else 0
    return episode.summary["sim_time_s"], wall, size, episode.summary["trace_sha256"]


def live_run(scenario: str, detector: str, query: str, viewer: str) -> dict:
    """One episode with no recorder (``viewer="none"``), recorded to a file only (``"file"``), or
    served live (no file) to a ``reading`` or ``stalled`` viewer."""
    recorder = None
    if viewer == "file":
        folder = tempfile.mkdtemp()
        recorder = Recorder(Path(folder) / "run.mcap")
    elif viewer != "none":
        from tests.live_viewer import Viewer
        from treehound.recording import topics

        recorder = Recorder(None, live=("127.0.0.1", 0))
        client = Viewer(recorder.writer.url, stalled=viewer == "stalled")
        client.subscribe_all(set(topics.SCHEMAS) - {topics.LLM})
        while recorder.writer.viewers.subscriptions < len(client.channels):
            time.sleep(0.02)
    episode = run_episode(scenario, detector=detector, args={"query": query} if query else None, recorder=recorder)
    if recorder is not None:
        recorder.finish(episode.summary)
        if viewer == "file":
            shutil.rmtree(folder)
        else:
            client.close()
    return episode.summary


def main_live(ns: argparse.Namespace, detectors: list[str]) -> None:
    kinds = ("none", "file", "reading", "stalled")
    print(f"scenario {ns.scenario}, query {ns.query!r}, {ns.repeats} repeats each, alternating")
    print(f"{'detector':10s} {'viewer':8s} {'tick median ms':>15s} {'wall ms/tick':>13s} {'RTF':>6s}  hash")
    for detector in detectors:
        live_run(ns.scenario, detector, ns.query, "none")  # warm-up: models loaded, caches filled
        figures: dict[str, list[tuple[float, float, float]]] = {k: [] for k in kinds}
        hashes = set()
        for _ in range(ns.repeats):
            for kind in kinds:
                summary = live_run(ns.scenario, detector, ns.query, kind)
                figures[kind].append((summary["latency_ms"]["tick"]["median"],
                                      1e3 * summary["wall_s"] / summary["ticks"], summary["real_time_factor"]))
                hashes.add(summary["trace_sha256"])
        for kind in kinds:
            tick, wall, rtf = (statistics.median(f[i] for f in figures[kind]) for i in range(3))
            print(f"{detector:10s} {kind:8s} {tick:15.3f} {wall:13.2f} {rtf:6.1f}  "
                  f"{'same' if len(hashes) == 1 else 'DIFFERENT'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="ball_behind_robot")
    parser.add_argument("--query", default="red ball", help="a VLM mission ('' for the detector-only tree)")
    parser.add_argument("--detector", action="append", default=None, help="detectors to measure (default: yolo, truth)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--live", action="store_true", help="measure the live view (see the docstring)")
    ns = parser.parse_args()
    detectors = ns.detector or ["yolo", "truth"]
    if ns.live:
        return main_live(ns, detectors)
    print(f"scenario {ns.scenario}, query {ns.query!r}, {ns.repeats} repeats each, alternating")
    print(f"{'detector':10s} {'sim s':>6s} {'RTF plain':>10s} {'RTF record':>11s} {'slower':>7s} {'MB/sim min':>11s}  hash")
    with tempfile.TemporaryDirectory() as folder:
        for detector in detectors:
            plain, recorded, sizes, hashes = [], [], [], set()
            one_run(ns.scenario, detector, ns.query, None)  # warm-up: models loaded, caches filled
            for i in range(ns.repeats):
                sim_s, wall, _, digest = one_run(ns.scenario, detector, ns.query, None)
                plain.append(sim_s / wall)
                hashes.add(digest)
                path = Path(folder) / f"{detector}-{i}.mcap"
                sim_s, wall, size, digest = one_run(ns.scenario, detector, ns.query, path)
                recorded.append(sim_s / wall)
                sizes.append(size / 1e6 / (sim_s / 60.0))
                hashes.add(digest)
            rtf_plain, rtf_rec = statistics.median(plain), statistics.median(recorded)
            print(f"{detector:10s} {sim_s:6.1f} {rtf_plain:10.1f} {rtf_rec:11.1f} {100 * (rtf_plain / rtf_rec - 1):6.1f}% "
                  f"{statistics.median(sizes):11.2f}  {'same' if len(hashes) == 1 else 'DIFFERENT'}")


if __name__ == "__main__":
    main()
