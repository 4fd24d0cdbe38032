"""Train the sim detector: YOLO11n from scratch on rendered frames, export ONNX, write a report.

Why: no pretrained weights can be downloaded on these machines, so treehound makes its own.
This module is the ``treehound train-detector`` command. It needs the optional ``[train]``
extra (Ultralytics, which is **AGPL-3.0**, with ``torch==2.14.1 torchvision==0.29.1``); the
runtime never imports it: missions run the exported ONNX file with onnxruntime.

Offline by construction: the network is built from ``yolo11n.yaml`` (no weights), plots are
off, dataloader workers are 0, Ultralytics' settings sync is off, ``YOLO_OFFLINE`` is set and
a TTF (DejaVu Sans from matplotlib, which Ultralytics depends on) is placed at
``$YOLO_CONFIG_DIR/Ultralytics/Arial.ttf`` so no font download is tried.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path
from typing import Any, Optional


def prepare_offline(config_dir: Path) -> None:
    """Points Ultralytics at a private config dir holding a font, and turns its network use off."""
    config_dir = Path(config_dir)
    (config_dir / "Ultralytics").mkdir(parents=True, exist_ok=True)
    os.environ["YOLO_CONFIG_DIR"] = str(config_dir)
    os.environ["YOLO_OFFLINE"] = "1"
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    import matplotlib

    font = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"
    for name in ("Arial.ttf", "Arial.Unicode.ttf"):
        target = config_dir / "Ultralytics" / name
        if not target.exists():
            shutil.copyfile(font, target)


def _import_ultralytics() -> Any:
    try:
        import ultralytics  # noqa: F401  (AGPL-3.0; only for training)
    except ImportError:
        raise SystemExit("train-detector needs the [train] extra: pip install -e '.[train]' "
                         "(Ultralytics, AGPL-3.0, with torch==2.14.1 torchvision==0.29.1)") from None
    from ultralytics import YOLO, settings

    settings.update({"sync": False})
    return YOLO


def train_detector(data_yaml: Path, out_dir: Path, epochs: int = 40, imgsz: int = 320, batch: int = 16,
                   seed: int = 0, run_dir: Path = Path("train_runs"), name: str = "sim_yolo11n",
                   hours: Optional[float] = None) -> dict:
    """Trains, exports and evaluates the sim detector.

    Args:
        data_yaml: the dataset's ``data.yaml`` (from ``treehound make-dataset``).
        out_dir: where ``<name>.onnx`` and ``<name>.report.json`` are written.
        epochs: training epochs.
        imgsz: square training/export input size.
        batch: batch size.
        seed: training seed.
        run_dir: Ultralytics' project folder for checkpoints and logs.
        name: the model's file stem.
        hours: optional wall-clock cap on training (Ultralytics' ``time``).

    Returns:
        The report (also written as JSON).
    """
    prepare_offline(Path(run_dir) / "yolo_config")
    YOLO = _import_ultralytics()
    model = YOLO("yolo11n.yaml")
    start = time.perf_counter()
    train_kwargs: dict[str, Any] = dict(
        data=str(data_yaml), epochs=epochs, imgsz=imgsz, batch=batch, workers=0, plots=False, device="cpu",
        seed=seed, deterministic=True, pretrained=False, amp=False, project=str(Path(run_dir).resolve()),
        name=name, exist_ok=True, verbose=True, patience=100, close_mosaic=5)
    if hours is not None:
        train_kwargs["time"] = hours
    model.train(**train_kwargs)
    train_seconds = time.perf_counter() - start
    best = Path(run_dir).resolve() / name / "weights" / "best.pt"
    trained = YOLO(str(best))
    metrics = trained.val(data=str(data_yaml), split="test", imgsz=imgsz, batch=batch, workers=0, plots=False,
                          device="cpu", verbose=False)
    names = trained.names
    per_class = {}
    for i, cls_index in enumerate(metrics.box.ap_class_index):
        p, r, ap50, ap = metrics.box.class_result(i)
        per_class[names[int(cls_index)]] = {"precision": round(float(p), 4), "recall": round(float(r), 4),
                                            "mAP50": round(float(ap50), 4), "mAP50-95": round(float(ap), 4)}
    onnx_path = Path(trained.export(format="onnx", opset=12, imgsz=imgsz, dynamic=False, simplify=True,
                                    device="cpu"))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{name}.onnx"
    shutil.copyfile(onnx_path, target)
    report = {
        "model": target.name,
        "architecture": "yolo11n (from yolo11n.yaml, no pretrained weights)",
        "classes": [names[i] for i in sorted(names)],
        "imgsz": imgsz,
        "epochs": epochs,
        "batch": batch,
        "seed": seed,
        "train_seconds": round(train_seconds, 1),
        "test_split": {"mAP50": round(float(metrics.box.map50), 4), "mAP50-95": round(float(metrics.box.map), 4),
                       "per_class": per_class},
        "dataset": str(data_yaml),
        "trainer": "Ultralytics (AGPL-3.0), training only; the runtime uses onnxruntime",
    }
    (out_dir / f"{name}.report.json").write_text(json.dumps(report, indent=2) + "\n")
    return report
