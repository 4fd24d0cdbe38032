"""``yolo-auto``: the detector backend chosen on this machine, on held-out rendered frames (SIMULATION).

Why: ``perception.detector_choice`` chooses from frames and labels it is handed; the frames
this project has labels for are the simulator's. The held-out seeds (``sim.quantize``'s,
never trained or calibrated on) are rendered with their labelled boxes, every named YOLO
detector that can be built here is a candidate, and the choice is cached per machine so a
mission, a suite or an eval driver measures once, not per episode.
"""

from __future__ import annotations

import sys
import time
from typing import Any, Optional, Sequence

from perception.detector_choice import REFERENCE, Choice, cache_path, machine_key, measure, read_cached, write_cached
from perception.yolo import DEFAULT_THREADS, NAMED_DETECTORS, named_detector
from perception.yolo_backends import backend_versions, file_sha256
from perception.yolo_format import ModelError
from sim.dataset import CLASS_NAMES, LabelledFrame, render_labelled
from sim.quantize import HELD_OUT_SEEDS

#: yolo-auto's own measurement when nothing is cached: 200 held-out frames, once each per
#: candidate (about 20 s on the 2-core EPYC idle, 36 s with a suite running beside it; frames
#: rendered, five models loaded, OpenVINO's int8 compile some 3 s). Fewer frames estimate
#: mAP50 too loosely for a 0.01 bound: int8's drop here was 0.000 on 24 frames, 0.013 on 64,
#: 0.0055 on 200 and 0.004 on 1000. ``treehound bench-detector --frames N`` measures again
#: and rewrites the cache.
DEFAULT_FRAMES = 200
DEFAULT_ROUNDS = 1
#: The candidates, the reference first.
CANDIDATES = tuple(NAMED_DETECTORS)
#: Measurements this process has made (what tests count: a cached choice adds none).
measurements = 0
_announced = False


def held_out_frames(count: int) -> list[LabelledFrame]:
    """The first ``count`` held-out frames, rendered with their labelled boxes."""
    if not 1 <= count <= len(HELD_OUT_SEEDS):
        raise ValueError(f"frames must be in [1, {len(HELD_OUT_SEEDS)}], got {count}")
    return [render_labelled(seed) for seed in list(HELD_OUT_SEEDS)[:count]]


def current_key(threads: int) -> dict:
    """The cache key here: this CPU, the named models' contents, the runtimes' versions, ``threads``."""
    models = {path.name: file_sha256(path) for path in sorted({m for _, m in NAMED_DETECTORS.values()})}
    return machine_key(models, backend_versions(), threads)


def build_candidates(threads: int, kinds: Sequence[str] = CANDIDATES) -> tuple[dict[str, Any], dict[str, str]]:
    """``({kind: detector}, {kind: why it was skipped})`` for the named detectors buildable here.

    Raises:
        ModelError: the reference itself cannot be built (nothing to judge the others by).
    """
    built, skipped = {}, {}
    for kind in kinds:
        try:
            built[kind] = named_detector(kind, threads=threads)
        except ModelError as error:  # a runtime not installed, a model a runtime cannot read
            if kind == REFERENCE:
                raise
            skipped[kind] = str(error)
    return built, skipped


def measure_here(threads: Optional[int] = None, frames: int = DEFAULT_FRAMES, rounds: int = DEFAULT_ROUNDS,
                 kinds: Sequence[str] = CANDIDATES, write: bool = True) -> Choice:
    """Measures every candidate on held-out frames, and caches the choice (unless ``write`` is False).

    Raises:
        ValueError: ``frames`` or ``rounds`` out of range, checked before any work.
    """
    global measurements
    threads = DEFAULT_THREADS if threads is None else threads
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads must be an integer >= 1, got {threads!r}")
    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 1:
        raise ValueError(f"rounds must be an integer >= 1, got {rounds!r}")
    if REFERENCE not in kinds:
        kinds = (REFERENCE, *kinds)
    labelled = held_out_frames(frames)
    candidates, skipped = build_candidates(threads, kinds)
    measurements += 1
    choice = measure(candidates, [f.rgb for f in labelled],
                     [[(CLASS_NAMES[c], box) for c, box in f.boxes] for f in labelled],
                     rounds=rounds, clock=time.perf_counter, threads=threads, skipped=skipped,
                     key=current_key(threads))
    if write:
        write_cached(choice)
    return choice


def resolve_auto(threads: Optional[int] = None, frames: int = DEFAULT_FRAMES, rounds: int = DEFAULT_ROUNDS) -> Choice:
    """The cached choice for this machine and ``threads``, measured (once) and cached when there is none.

    An eval driver calls this once before starting its workers and hands each episode the
    concrete ``choice.kind``. A corrupt or unreadable cache file counts as none: it is
    measured again and the file rewritten.
    """
    global _announced
    threads = DEFAULT_THREADS if threads is None else threads
    cached = read_cached(current_key(threads))
    if cached is not None:
        return cached
    if not _announced:
        _announced = True
        print(f"treehound: choosing the detector backend on this machine ({frames} held-out frames x {rounds} "
              f"rounds; cached in {cache_path(current_key(threads)).parent})", file=sys.stderr, flush=True)
    return measure_here(threads, frames, rounds)
