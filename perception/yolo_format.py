"""The Ultralytics YOLO export format: letterboxed input, the head's output, class names.

Why: an exported YOLOv8/YOLO11 model is a fixed-size input and a ``[1, 4 + nc, N]`` head;
turning a frame into that input and the head back into boxes is the same small pure
arithmetic whichever runtime runs the model (onnxruntime, OpenCV DNN in the bench), so it is
written once, here, testable without a model: letterbox the RGB frame into the model's input
(grey 114 padding, aspect kept), decode the head (``cx, cy, w, h`` then one score per class),
confidence threshold, per-class NMS, boxes mapped back to the original frame; and the class
names read from the export's metadata or a names file.
"""

from __future__ import annotations

import ast
import json
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np


class ModelError(ValueError):
    """A model file that cannot serve as a detector (missing, not a model, wrong head)."""


def letterbox(image: np.ndarray, new_shape: tuple[int, int], pad_value: int = 114
              ) -> tuple[np.ndarray, float, tuple[float, float]]:
    """Resizes keeping aspect ratio and pads to ``new_shape`` (Ultralytics' letterbox).

    Args:
        image: ``(H, W, 3)`` uint8.
        new_shape: ``(height, width)`` of the model input.
        pad_value: grey level of the padding.

    Returns:
        ``(padded image, scale, (pad_left, pad_top))`` such that an input pixel ``(u, v)``
        lands at ``(u * scale + pad_left, v * scale + pad_top)``.
    """
    import cv2

    h, w = image.shape[:2]
    new_h, new_w = new_shape
    scale = min(new_h / h, new_w / w)
    resized_w, resized_h = int(round(w * scale)), int(round(h * scale))
    pad_w, pad_h = (new_w - resized_w) / 2.0, (new_h - resized_h) / 2.0
    if (resized_w, resized_h) != (w, h):
        image = cv2.resize(image, (resized_w, resized_h), interpolation=cv2.INTER_LINEAR)
    top, bottom = int(round(pad_h - 0.1)), int(round(pad_h + 0.1))
    left, right = int(round(pad_w - 0.1)), int(round(pad_w + 0.1))
    padded = cv2.copyMakeBorder(image, top, bottom, left, right, cv2.BORDER_CONSTANT,
                                value=(pad_value, pad_value, pad_value))
    return padded, scale, (float(left), float(top))


def unletterbox_boxes(xyxy: np.ndarray, scale: float, pad: tuple[float, float],
                      image_shape: tuple[int, int]) -> np.ndarray:
    """Maps ``(N, 4)`` boxes from model-input pixels back to the original image, clipped."""
    out = xyxy.astype(np.float64).copy()
    out[:, [0, 2]] = (out[:, [0, 2]] - pad[0]) / scale
    out[:, [1, 3]] = (out[:, [1, 3]] - pad[1]) / scale
    h, w = image_shape
    out[:, [0, 2]] = out[:, [0, 2]].clip(0, w)
    out[:, [1, 3]] = out[:, [1, 3]].clip(0, h)
    return out


def nms(xyxy: np.ndarray, scores: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Greedy non-maximum suppression; returns kept indices, best score first (ties: lower index)."""
    order = np.lexsort((np.arange(len(scores)), -scores))
    x1, y1, x2, y2 = xyxy[:, 0], xyxy[:, 1], xyxy[:, 2], xyxy[:, 3]
    areas = np.maximum(0.0, x2 - x1) * np.maximum(0.0, y2 - y1)
    keep = []
    while order.size:
        i = order[0]
        keep.append(i)
        rest = order[1:]
        iw = np.maximum(0.0, np.minimum(x2[i], x2[rest]) - np.maximum(x1[i], x1[rest]))
        ih = np.maximum(0.0, np.minimum(y2[i], y2[rest]) - np.maximum(y1[i], y1[rest]))
        inter = iw * ih
        union = areas[i] + areas[rest] - inter
        iou = np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)
        order = rest[iou <= iou_threshold]
    return np.array(keep, dtype=np.int64)


def decode_output(output: np.ndarray, conf_threshold: float, iou_threshold: float,
                  class_filter: Optional[Sequence[int]] = None, max_detections: int = 100,
                  agnostic: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Decodes an Ultralytics detection head.

    Args:
        output: ``(1, 4 + nc, N)``: per anchor ``cx, cy, w, h`` (input pixels) and ``nc`` class scores.
        conf_threshold: minimum class score.
        iou_threshold: NMS overlap threshold (per class).
        class_filter: class indices to keep (default all).
        max_detections: cap on the result.
        agnostic: after per-class NMS, also suppress overlapping boxes of *other* classes, so
            one object gets one label (the best-scoring one).

    Returns:
        ``(xyxy (K, 4), scores (K,), class ids (K,))`` in model-input pixels, best first.
    """
    if output.ndim != 3 or output.shape[0] != 1 or output.shape[1] < 5:
        raise ModelError(f"expected a detection head of shape [1, 4+nc, N], got {list(output.shape)}")
    preds = output[0].T.astype(np.float64)  # (N, 4 + nc)
    class_scores = preds[:, 4:]
    class_ids = class_scores.argmax(axis=1)
    scores = class_scores[np.arange(len(preds)), class_ids]
    mask = scores >= conf_threshold
    if class_filter is not None:
        mask &= np.isin(class_ids, np.asarray(list(class_filter), dtype=np.int64))
    preds, scores, class_ids = preds[mask], scores[mask], class_ids[mask]
    cx, cy, w, h = preds[:, 0], preds[:, 1], preds[:, 2], preds[:, 3]
    xyxy = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1)
    kept = []
    for cls in np.unique(class_ids):
        idx = np.flatnonzero(class_ids == cls)
        kept.extend(idx[nms(xyxy[idx], scores[idx], iou_threshold)])
    kept = np.array(sorted(kept, key=lambda i: (-scores[i], i)), dtype=np.int64)
    if agnostic and kept.size:
        kept = kept[nms(xyxy[kept], scores[kept], iou_threshold)]
    kept = kept[:max_detections]
    if kept.size == 0:
        return np.zeros((0, 4)), np.zeros(0), np.zeros(0, dtype=np.int64)
    return xyxy[kept], scores[kept], class_ids[kept]


def parse_names(raw: Union[str, dict, list, None]) -> Optional[list[str]]:
    """Class names from Ultralytics metadata (``"{0: 'person', ...}"``), a dict or a list."""
    if raw is None:
        return None
    if isinstance(raw, str):
        try:
            raw = ast.literal_eval(raw)
        except (ValueError, SyntaxError):
            return None
    if isinstance(raw, dict):
        try:
            return [str(raw[k]) for k in sorted(raw, key=int)]
        except (TypeError, ValueError):
            return None
    if isinstance(raw, (list, tuple)):
        return [str(n) for n in raw]
    return None


def load_names_file(path: Union[str, Path]) -> list[str]:
    """Class names from a ``.json``/``.yaml`` (list, dict, or ``names:`` key) or a text file, one per line."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"names file not found: {path}")
    text = path.read_text(encoding="utf-8")
    if path.suffix.lower() in (".json", ".yaml", ".yml"):
        import yaml

        data = json.loads(text) if path.suffix.lower() == ".json" else yaml.safe_load(text)
        if isinstance(data, dict) and "names" in data:
            data = data["names"]
        names = parse_names(data)
        if not names:
            raise ModelError(f"no class names in {path}")
        return names
    return [line.strip() for line in text.splitlines() if line.strip()]
