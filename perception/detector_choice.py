"""Choosing the detector's backend by measurement: the fastest that agrees with fp32 onnxruntime.

Why: which runtime and precision runs the YOLO forward pass fastest depends on the CPU (VNNI,
AMX, AVX2 only) and its load, so no default is right everywhere; a measurement on this
machine is. A faster candidate is worth taking only if it sees what the reference sees, so
every candidate is checked against onnxruntime fp32 (``"yolo"``) on the same frames:

- **Timing**: each candidate's forward pass on the same packed frames, interleaved round by
  round (a busy machine slows every candidate alike, not the one that happened to run
  during a burst), after one warm-up pass; the median and p95 in milliseconds.
- **Boxes agree**: per frame, the candidate's and the reference's detections at the
  detector's own operating point (its confidence threshold, one label per object) are
  matched one to one, same class at IoU >= :data:`AGREE_IOU`. A frame agrees when neither
  side has an unmatched box scoring at least :data:`CLEAR_MARGIN` above the threshold: a box
  near the threshold may cross it under another precision, a box one side sees clearly and
  the other misses may not. A candidate's boxes agree when at least
  :data:`MIN_FRAME_AGREEMENT` of the frames agree.
- **Accuracy holds**: its mAP50 against the frames' labels (``perception.metrics``; the mAP
  protocol's low threshold and per-class NMS, decoded from the same forward pass) is at most
  :data:`MAX_MAP_DROP` below the reference's.

The fastest candidate that passes both wins; the reference when none is faster. The choice
is measured once per machine and cached as JSON, keyed by what decides it (CPU model and
core count, the models' sha256, the runtimes' versions, the thread count). This module is
pure: the frames, their labels and the clock are handed in (``sim.detector_choice``
renders held-out frames; a robot could hand in its own labelled frames).
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence

import numpy as np

from perception.metrics import evaluate, mean_ap
from perception.types import Box, Detection, iou

#: The reference every candidate is judged against: onnxruntime running the fp32 model.
REFERENCE = "yolo"
AGREE_IOU = 0.5
CLEAR_MARGIN = 0.15
MIN_FRAME_AGREEMENT = 0.95
MAX_MAP_DROP = 0.01
#: The mAP protocol (as tests/test_yolo_model.py and sim.quantize): the whole ranking.
MAP_CONF = 0.001
#: Bumped when the rule changes, so an old cached choice is measured again.
RULE_VERSION = 1
#: Where the cached choices live unless ``$TREEHOUND_CACHE_DIR`` says otherwise.
DEFAULT_CACHE_DIR = Path("~/.cache/treehound")


@dataclass(frozen=True)
class Measurement:
    """One candidate's figures.

    Args:
        kind: the detector's name (``"yolo-int8"``).
        backend_name: its backend and precision (``"onnxruntime-int8"``).
        median_ms, p95_ms: its forward pass.
        map50: on the labelled frames.
        agreement: the fraction of frames whose boxes agree with the reference's.
        agrees: boxes agree and the accuracy holds (the reference always agrees).
        reason: why it does not agree ("" when it does).
    """

    kind: str
    backend_name: str
    median_ms: float
    p95_ms: float
    map50: float
    agreement: float
    agrees: bool
    reason: str = ""


@dataclass(frozen=True)
class Choice:
    """What was chosen, and the figures it was chosen on.

    Args:
        kind: the chosen detector's name, one a mission's ``--detector`` takes (``"yolo-int8"``).
        backend_name: its backend and precision.
        measurements: every candidate measured, fastest first.
        skipped: candidates not measured, with the reason (``"openvino: not installed ..."``).
        threads, frames, rounds: how it was measured.
        key: what the choice depends on (see :func:`machine_key`).
    """

    kind: str
    backend_name: str
    measurements: tuple[Measurement, ...]
    skipped: dict[str, str] = field(default_factory=dict)
    threads: int = 2
    frames: int = 0
    rounds: int = 0
    key: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "Choice":
        """Raises KeyError/TypeError/ValueError on a malformed record."""
        measurements = tuple(Measurement(**m) for m in data["measurements"])
        choice = cls(kind=str(data["kind"]), backend_name=str(data["backend_name"]), measurements=measurements,
                     skipped={str(k): str(v) for k, v in dict(data["skipped"]).items()},
                     threads=int(data["threads"]), frames=int(data["frames"]), rounds=int(data["rounds"]),
                     key=dict(data["key"]))
        if choice.kind not in {m.kind for m in measurements}:
            raise ValueError(f"the chosen {choice.kind!r} is not among the measured")
        return choice

    def describe(self) -> str:
        """One line: what was chosen and why."""
        chosen = next(m for m in self.measurements if m.kind == self.kind)
        reference = next((m for m in self.measurements if m.kind == REFERENCE), chosen)
        return (f"{self.kind} ({self.backend_name}): {chosen.median_ms:.2f} ms median against fp32's "
                f"{reference.median_ms:.2f} ms, mAP50 {chosen.map50:.4f} (fp32 {reference.map50:.4f}), boxes agree "
                f"on {chosen.agreement:.0%} of {self.frames} frames")


# --------------------------------------------------------------------------- agreement

def frame_agrees(candidate: Sequence[Detection], reference: Sequence[Detection], conf_threshold: float,
                 iou_threshold: float = AGREE_IOU, margin: float = CLEAR_MARGIN) -> bool:
    """Whether one frame's boxes agree (the rule in the module docstring).

    Matching is greedy, the reference's highest score first, each box used once.
    """
    used = [False] * len(candidate)
    unmatched = []
    for ref in sorted(reference, key=lambda d: -d.score):
        best, best_iou = -1, iou_threshold
        for j, det in enumerate(candidate):
            if not used[j] and det.label == ref.label and (overlap := iou(det.box, ref.box)) >= best_iou:
                best, best_iou = j, overlap
        if best < 0:
            unmatched.append(ref)
        else:
            used[best] = True
    unmatched += [d for j, d in enumerate(candidate) if not used[j]]
    return all(d.score < conf_threshold + margin for d in unmatched)


def judge(kind: str, backend_name: str, times_ms: Sequence[float], operating: Sequence[Sequence[Detection]],
          map50: float, reference_operating: Sequence[Sequence[Detection]], reference_map50: float,
          conf_threshold: float) -> Measurement:
    """A candidate's :class:`Measurement` from its timings and detections beside the reference's."""
    agreeing = [frame_agrees(c, r, conf_threshold) for c, r in zip(operating, reference_operating)]
    agreement = float(np.mean(agreeing)) if agreeing else 1.0
    reasons = []
    if kind != REFERENCE and agreement < MIN_FRAME_AGREEMENT:
        reasons.append(f"boxes agree on {agreement:.0%} of frames (< {MIN_FRAME_AGREEMENT:.0%})")
    if kind != REFERENCE and map50 < reference_map50 - MAX_MAP_DROP:
        reasons.append(f"mAP50 {map50:.4f} is more than {MAX_MAP_DROP} below fp32's {reference_map50:.4f}")
    times = np.asarray(times_ms, dtype=float)
    return Measurement(kind=kind, backend_name=backend_name, median_ms=round(float(np.median(times)), 3),
                       p95_ms=round(float(np.percentile(times, 95)), 3), map50=round(float(map50), 4),
                       agreement=round(agreement, 4), agrees=not reasons, reason="; ".join(reasons))


def choose(measurements: Sequence[Measurement]) -> Measurement:
    """The fastest (lowest median) candidate that agrees; the reference when none is faster.

    Raises:
        ValueError: the reference is not among ``measurements``.
    """
    reference = next((m for m in measurements if m.kind == REFERENCE), None)
    if reference is None:
        raise ValueError(f"the reference {REFERENCE!r} must be measured")
    return min((m for m in measurements if m.agrees), key=lambda m: (m.median_ms, m.kind != REFERENCE))


# --------------------------------------------------------------------------- measuring

def measure(candidates: Mapping[str, Any], frames: Sequence[np.ndarray], truths: Sequence[Sequence[tuple[str, Box]]],
            rounds: int, clock: Callable[[], float], threads: int, skipped: Optional[Mapping[str, str]] = None,
            key: Optional[Mapping[str, Any]] = None) -> Choice:
    """Times and checks every candidate on ``frames`` and chooses.

    Args:
        candidates: ``{kind: detector}`` (``perception.yolo.YoloOnnxDetector``s, with the
            reference among them), all at the same settings.
        frames: ``(H, W, 3) uint8`` RGB frames.
        truths: each frame's labelled ``(label, box)``.
        rounds: timing rounds over all frames (the first also gives the detections).
        clock: seconds, for measuring (``time.perf_counter``).
        threads: the candidates' thread count (recorded).
        skipped: candidates that could not be built, with the reason.
        key: what the choice depends on (recorded).

    Raises:
        ValueError: no reference, no frames, or ``rounds < 1``.
    """
    if REFERENCE not in candidates:
        raise ValueError(f"the reference {REFERENCE!r} must be a candidate")
    if not frames or len(frames) != len(truths):
        raise ValueError("measuring needs frames, each with its labels")
    if rounds < 1:
        raise ValueError(f"rounds must be >= 1, got {rounds}")
    kinds = list(candidates)
    packed = {}
    for kind in kinds:
        detector = candidates[kind]
        packed[kind] = [(t.copy(), scale, pad) for t, scale, pad in map(detector.preprocess, frames)]
        detector.forward(packed[kind][0][0])  # warm-up: first-run allocations are not the backend's speed
    times: dict[str, list[float]] = {k: [] for k in kinds}
    outputs: dict[str, list[np.ndarray]] = {k: [] for k in kinds}
    for round_index in range(rounds):
        shift = round_index % len(kinds)
        for kind in kinds[shift:] + kinds[:shift]:  # who goes first rotates, too
            forward = candidates[kind].forward
            for tensor, _, _ in packed[kind]:
                start = clock()
                output = forward(tensor)
                times[kind].append((clock() - start) * 1e3)
                if round_index == 0:
                    outputs[kind].append(output)
    truths = [list(t) for t in truths]
    operating, map50 = {}, {}
    for kind in kinds:
        detector = candidates[kind]
        decoded = [(detector.decode(out, scale, pad, frame.shape[:2]),
                    detector.decode(out, scale, pad, frame.shape[:2], conf_threshold=MAP_CONF, agnostic_nms=False))
                   for out, (_, scale, pad), frame in zip(outputs[kind], packed[kind], frames)]
        operating[kind] = [d[0] for d in decoded]
        map50[kind] = mean_ap(evaluate([d[1] for d in decoded], truths, iou_threshold=0.5))
    conf = float(candidates[REFERENCE].conf_threshold)
    measurements = sorted((judge(k, candidates[k].backend_name, times[k], operating[k], map50[k],
                                 operating[REFERENCE], map50[REFERENCE], conf) for k in kinds),
                          key=lambda m: m.median_ms)
    winner = choose(measurements)
    return Choice(kind=winner.kind, backend_name=winner.backend_name, measurements=tuple(measurements),
                  skipped=dict(skipped or {}), threads=threads, frames=len(frames), rounds=rounds, key=dict(key or {}))


# --------------------------------------------------------------------------- the cache

def cpu_model() -> str:
    """The CPU's model string (``/proc/cpuinfo``'s ``model name`` on Linux)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as info:
            for line in info:
                if line.startswith("model name"):
                    return line.partition(":")[2].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_key(model_sha256: Mapping[str, str], versions: Mapping[str, Optional[str]], threads: int) -> dict:
    """What a choice depends on: CPU model, core counts, models, runtime versions, threads."""
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count() or 1
    return {"cpu": cpu_model(), "cores": os.cpu_count() or 1, "usable_cores": usable,
            "models": dict(sorted(model_sha256.items())), "versions": dict(sorted(versions.items())),
            "threads": int(threads), "rule": RULE_VERSION}


def cache_dir() -> Path:
    """``$TREEHOUND_CACHE_DIR``, else ``~/.cache/treehound``."""
    configured = os.environ.get("TREEHOUND_CACHE_DIR")
    return Path(configured).expanduser() if configured else DEFAULT_CACHE_DIR.expanduser()


def cache_path(key: Mapping[str, Any], directory: Optional[Path] = None) -> Path:
    """The file holding the choice for ``key``: one file per key, named by its hash."""
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
    return (directory or cache_dir()) / f"detector-choice-{digest}.json"


def read_cached(key: Mapping[str, Any], directory: Optional[Path] = None) -> Optional[Choice]:
    """The cached choice for ``key``; None when there is none, or it is unreadable, corrupt or another key's."""
    try:
        data = json.loads(cache_path(key, directory).read_text(encoding="utf-8"))
        choice = Choice.from_dict(data)
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    return choice if choice.key == dict(key) else None


def write_cached(choice: Choice, directory: Optional[Path] = None) -> Optional[Path]:
    """Writes ``choice`` under its key (atomically: a reader never sees half a file).

    Returns:
        The file, or None when it could not be written (a read-only home: the choice is
        then measured again by the next process, never a crash).
    """
    path = cache_path(choice.key, directory)
    temporary = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary.write_text(json.dumps(choice.to_dict(), indent=2) + "\n", encoding="utf-8")
        os.replace(temporary, path)
    except OSError:
        try:
            temporary.unlink()
        except OSError:
            pass
        return None
    return path
