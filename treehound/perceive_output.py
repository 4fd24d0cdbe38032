"""What ``treehound perceive`` writes: labels read and scored, the Foxglove recording, annotated PNGs.

Why: a team compares two detectors or two VLMs on its own recordings by numbers (precision and
recall against labels, or against the sim's truth for a bag the sim wrote) and by looking (the
boxes, tracks and verdicts over the camera in Foxglove, or as PNGs). The labels are user input:
every line is checked, and a bad one is named by its line number before any work.

Labels file (JSON lines, one object per labelled frame)::

    {"stamp": 12.3, "boxes": [{"label": "sports ball", "x1": 10, "y1": 20, "x2": 40, "y2": 50}]}

``stamp`` is the frame's header stamp in seconds (matched within 5 ms); boxes are pixels of
that frame. A frame with no objects is ``"boxes": []``; frames without a line are not scored.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Optional, Sequence

import cv2
import numpy as np
from foxglove import messages as fxm

from behaviours import keys
from perception.metrics import evaluate, match_detections
from perception.types import Box, Detection, iou
from treehound.recording.messages import box_points, stamp
from treehound.recording.recorder import VLM_BOX_HOLD_S, Recorder
from treehound.usage import UsageError

#: Seconds between a label's stamp and a frame's within which they are the same frame.
STAMP_TOLERANCE_S = 0.005
#: IoU for a detection (or the target track) to count as a true object.
IOU = 0.5


def read_labels(path: Path) -> list[tuple[float, tuple[tuple[str, Box], ...]]]:
    """The labels of a JSON-lines file, sorted by stamp.

    Raises:
        UsageError: the file cannot be read, or a line is not a labels object (its number said).
    """
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise UsageError(f"--labels {path}: cannot be read ({type(error).__name__})") from None
    frames = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            frames.append(_label_line(json.loads(line)))
        except (ValueError, TypeError, KeyError) as error:
            raise UsageError(f"--labels {path} line {number}: {str(error).splitlines()[0][:200]}") from None
    return sorted(frames, key=lambda f: f[0])


def _number(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def _label_line(data: Any) -> tuple[float, tuple[tuple[str, Box], ...]]:
    if not isinstance(data, dict) or set(data) != {"stamp", "boxes"}:
        raise ValueError('expected {"stamp": seconds, "boxes": [...]}')
    if not isinstance(data["boxes"], list):
        raise ValueError("boxes must be a list")
    boxes = []
    for box in data["boxes"]:
        if not isinstance(box, dict) or set(box) != {"label", "x1", "y1", "x2", "y2"}:
            raise ValueError('a box is {"label": ..., "x1": ..., "y1": ..., "x2": ..., "y2": ...}')
        if not isinstance(box["label"], str) or not box["label"]:
            raise ValueError("a box's label must be a non-empty string")
        x1, y1, x2, y2 = (_number(box[k], k) for k in ("x1", "y1", "x2", "y2"))
        if not (x2 > x1 and y2 > y1):
            raise ValueError(f"a box needs x2 > x1 and y2 > y1, got {[x1, y1, x2, y2]}")
        boxes.append((box["label"], Box(x1, y1, x2, y2)))
    return _number(data["stamp"], "stamp"), tuple(boxes)


def labels_at(labels: Sequence[tuple[float, Any]], when: float) -> Optional[Any]:
    """The labels of the frame stamped ``when`` (None: that frame is not labelled)."""
    best = min(labels, key=lambda entry: abs(entry[0] - when), default=None)
    return best[1] if best is not None and abs(best[0] - when) <= STAMP_TOLERANCE_S else None


def detector_scores(frames: Sequence[tuple[Sequence[Detection], Sequence[tuple[str, Box]]]]) -> dict[str, Any]:
    """Precision and recall at IoU 0.5, per class and overall, over labelled frames the detector ran on."""
    dets, truths = [f[0] for f in frames], [f[1] for f in frames]
    per_class = {label: {"precision": round(c.precision, 4), "recall": round(c.recall, 4), "ground_truth": c.ground_truth,
                         "ap50": round(c.ap, 4)} for label, c in evaluate(dets, truths, IOU).items()}
    hits = [h for d, t in frames for _, _, h in match_detections(d, t, IOU)]
    total = sum(len(t) for t in truths)
    return {"frames": len(frames), "iou": IOU, "per_class": per_class,
            "overall": {"precision": round(sum(hits) / len(hits), 4) if hits else None,
                        "recall": round(sum(hits) / total, 4) if total else None,
                        "detections": len(hits), "ground_truth": total}}


def target_truth(track: Any, truths: Optional[Sequence[tuple[str, Box]]], target_class: str) -> Optional[dict]:
    """Whether the track the mission settled on was a true object of the query's class then."""
    if track is None or truths is None:
        return None
    overlaps = [(iou(track.box, box), label) for label, box in truths if label == target_class]
    best = max((o for o, _ in overlaps), default=0.0)
    return {"track_id": track.track_id, "stamp": round(track.stamp, 3), "label": track.label,
            "iou": round(best, 3), "true_object": bool(best >= IOU)}


class BagRecorder(Recorder):
    """The house recorder over a bag: no world geometry, and the target track drawn beside the boxes.
    (The frames and the camera pose are the observations the tree took, as on any robot that
    renders nothing.)"""

    def _write_scene(self) -> None:
        return  # a bag has no world model to draw

    def _annotations(self, now: float, frame_t: float) -> fxm.ImageAnnotations:
        """The detector's boxes on this frame, the target track (with its verdict) and the VLM's recent boxes."""
        ts = stamp(frame_t)
        self._vlm_boxes = [b for b in self._vlm_boxes if now - b[0] <= VLM_BOX_HOLD_S]
        points, texts = [], []
        for text, color, (x1, y1, x2, y2) in annotation_boxes(now, self._vlm_boxes):
            c = fxm.Color(r=color[0] / 255, g=color[1] / 255, b=color[2] / 255, a=1.0)
            points.append(fxm.PointsAnnotation(timestamp=ts, type=fxm.PointsAnnotationType.LineLoop,
                                               points=box_points(x1, y1, x2, y2), outline_color=c, thickness=2.0))
            texts.append(fxm.TextAnnotation(timestamp=ts, position=fxm.Point2(x=x1, y=max(y1 - 2.0, 10.0)),
                                            text=text, font_size=10.0, text_color=c,
                                            background_color=fxm.Color(r=0.0, g=0.0, b=0.0, a=0.6)))
        return fxm.ImageAnnotations(timestamp=ts, points=points, texts=texts)


def annotation_boxes(now: float, vlm_boxes: Sequence[Any] = ()) -> list[tuple[str, tuple[int, int, int], tuple]]:
    """``(text, RGB colour, box)`` to draw now: detections green, the target track yellow, VLM magenta."""
    out = []
    for det in keys.peek(keys.DETECTIONS) or ():
        out.append((f"{det.label} {det.score:.2f}", (25, 255, 50), (det.box.x1, det.box.y1, det.box.x2, det.box.y2)))
    track, verdict = keys.peek(keys.TARGET_TRACK), keys.peek(keys.VERDICT)
    if track is not None:
        said = ""
        if verdict is not None and verdict.track_id == track.track_id:
            said = f" {'yes' if verdict.match else 'no'} {verdict.confidence:.2f}"
        b = track.box
        out.append((f"track {track.track_id} {track.label} x{track.hits}{said}", (255, 220, 0), (b.x1, b.y1, b.x2, b.y2)))
    for _, label, score, box in vlm_boxes:
        out.append((f"vlm: {label} {score:.2f}", (255, 80, 230), box))
    return out


def write_png(path: Path, rgb: np.ndarray, boxes: Sequence[tuple[str, tuple[int, int, int], tuple]]) -> None:
    """One annotated frame as PNG."""
    image = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    for text, (r, g, b), (x1, y1, x2, y2) in boxes:
        cv2.rectangle(image, (int(x1), int(y1)), (int(x2), int(y2)), (b, g, r), 1)
        cv2.putText(image, text, (int(x1), max(int(y1) - 3, 9)), cv2.FONT_HERSHEY_SIMPLEX, 0.33, (b, g, r), 1)
    if not cv2.imwrite(str(path), image):
        raise OSError(f"cannot write {path}")
