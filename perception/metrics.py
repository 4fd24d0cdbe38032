"""Detection metrics: precision, recall and average precision at an IoU threshold.

Why: "the detector is good enough" must be a number measured on frames it never saw, with
the same definition in the tests, the benchmark and the training report. AP here is the
area under the interpolated precision-recall curve (all-point interpolation, as VOC2010+ and
Ultralytics compute it), per class; mAP is the mean over classes that have ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from perception.types import Box, Detection, iou


@dataclass(frozen=True)
class ClassMetrics:
    """Metrics of one class.

    Args:
        ap: average precision at the IoU threshold.
        precision: at the detector's own confidence threshold (all detections given).
        recall: likewise.
        ground_truth: number of ground-truth boxes.
    """

    ap: float
    precision: float
    recall: float
    ground_truth: int


def match_detections(detections: Sequence[Detection], truths: Sequence[tuple[str, Box]], iou_threshold: float
                     ) -> list[tuple[str, float, bool]]:
    """Greedy matching (highest score first) of one image's detections to its ground truth.

    Returns:
        ``(label, score, is_true_positive)`` per detection.
    """
    used = [False] * len(truths)
    results = []
    for det in sorted(detections, key=lambda d: -d.score):
        best, best_iou = -1, iou_threshold
        for j, (label, box) in enumerate(truths):
            if used[j] or label != det.label:
                continue
            overlap = iou(det.box, box)
            if overlap >= best_iou:
                best, best_iou = j, overlap
        if best >= 0:
            used[best] = True
        results.append((det.label, det.score, best >= 0))
    return results


def average_precision(recall: np.ndarray, precision: np.ndarray) -> float:
    """Area under the precision envelope (all-point interpolation)."""
    r = np.concatenate([[0.0], recall, [1.0]])
    p = np.concatenate([[1.0], precision, [0.0]])
    p = np.flip(np.maximum.accumulate(np.flip(p)))
    steps = np.flatnonzero(r[1:] != r[:-1])
    return float(np.sum((r[steps + 1] - r[steps]) * p[steps + 1]))


def evaluate(per_image_detections: Sequence[Sequence[Detection]],
             per_image_truths: Sequence[Sequence[tuple[str, Box]]], iou_threshold: float = 0.5
             ) -> dict[str, ClassMetrics]:
    """Per-class AP, precision and recall over a set of images.

    Args:
        per_image_detections: each image's detections.
        per_image_truths: each image's ``(label, box)`` ground truth.
        iou_threshold: IoU for a detection to count as a hit.

    Returns:
        ``{label: ClassMetrics}`` for every label with ground truth.
    """
    if len(per_image_detections) != len(per_image_truths):
        raise ValueError("detections and ground truth must cover the same images")
    matches: dict[str, list[tuple[float, bool]]] = {}
    counts: dict[str, int] = {}
    for dets, truths in zip(per_image_detections, per_image_truths):
        for label, _ in truths:
            counts[label] = counts.get(label, 0) + 1
        for label, score, hit in match_detections(dets, truths, iou_threshold):
            matches.setdefault(label, []).append((score, hit))
    result = {}
    for label, total in sorted(counts.items()):
        entries = sorted(matches.get(label, []), key=lambda e: -e[0])
        hits = np.array([h for _, h in entries], dtype=float)
        tp = np.cumsum(hits)
        fp = np.cumsum(1.0 - hits)
        recall = tp / total if len(entries) else np.zeros(0)
        precision = tp / np.maximum(tp + fp, 1e-12) if len(entries) else np.zeros(0)
        result[label] = ClassMetrics(ap=average_precision(recall, precision) if len(entries) else 0.0,
                                     precision=float(precision[-1]) if len(entries) else 0.0,
                                     recall=float(recall[-1]) if len(entries) else 0.0, ground_truth=total)
    return result


def mean_ap(metrics: dict[str, ClassMetrics]) -> float:
    """Mean AP over the classes."""
    return float(np.mean([m.ap for m in metrics.values()])) if metrics else 0.0
