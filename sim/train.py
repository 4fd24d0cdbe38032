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


def require_ultralytics() -> None:
    """Exits with a clear message when the optional ``[train]`` extra is not installed."""
    import importlib.util

    if importlib.util.find_spec("ultralytics") is None:
        raise SystemExit("train-detector needs the [train] extra: pip install -e '.[train]' "
                         "(Ultralytics, AGPL-3.0, with torch==2.14.1 torchvision==0.29.1)")


def _import_ultralytics() -> Any:
    require_ultralytics()
    from ultralytics import YOLO, settings  # AGPL-3.0; only for training

    settings.update({"sync": False})
    return YOLO


def train_detector(data_yaml: Path, out_dir: Path, epochs: int = 40, imgsz: int = 320, batch: int = 16,
                   seed: int = 0, run_dir: Path = Path("train_runs"), name: str = "sim_yolo11n",
                   hours: Optional[float] = None, init_weights: Optional[Path] = None,
                   export_shape: tuple[int, int] = (256, 320), scale: float = 0.5) -> dict:
    """Trains, exports and evaluates the sim detector.

    Args:
        data_yaml: the dataset's ``data.yaml`` (from ``treehound make-dataset``).
        out_dir: where ``<name>.onnx`` and ``<name>.report.json`` are written.
        epochs: training epochs.
        imgsz: square training input size.
        batch: batch size.
        seed: training seed.
        run_dir: Ultralytics' project folder for checkpoints and logs.
        name: the model's file stem.
        hours: optional wall-clock cap on training (Ultralytics' ``time``).
        init_weights: continue from one of our own checkpoints instead of ``yolo11n.yaml``.
        export_shape: fixed ONNX input ``(height, width)``; 256x320 fits 4:3 frames with
            little padding.
        scale: Ultralytics' random zoom (+/- this fraction). Its default 0.5 halves far balls
            below what a labeller keeps; a smaller one keeps training near the camera's scale.

    Returns:
        The report (also written as JSON).
    """
    require_ultralytics()
    prepare_offline(Path(run_dir) / "yolo_config")
    YOLO = _import_ultralytics()
    model = YOLO(str(init_weights) if init_weights else "yolo11n.yaml")
    # Ultralytics drops a loaded checkpoint's weights when told pretrained=False, so that flag
    # must follow --init: from scratch without it, from our own checkpoint with it.
    start = time.perf_counter()
    train_kwargs: dict[str, Any] = dict(
        data=str(data_yaml), epochs=epochs, imgsz=imgsz, batch=batch, workers=0, plots=False, device="cpu",
        seed=seed, deterministic=True, pretrained=init_weights is not None, amp=False, scale=scale,
        project=str(Path(run_dir).resolve()), name=name, exist_ok=True, verbose=True, patience=100,
        close_mosaic=min(10, max(1, epochs // 4)))
    if hours is not None:
        train_kwargs["time"] = hours
    model.train(**train_kwargs)
    train_seconds = time.perf_counter() - start
    best = Path(run_dir).resolve() / name / "weights" / "best.pt"
    return export_and_report(best, data_yaml, out_dir, name=name, imgsz=imgsz, export_shape=export_shape,
                             batch=batch, train_seconds=train_seconds,
                             history=[{"epochs": epochs, "data": str(data_yaml), "seconds": round(train_seconds, 1),
                                       "init": str(init_weights) if init_weights else "yolo11n.yaml", "scale": scale}])


def export_and_report(weights: Path, data_yaml: Path, out_dir: Path, name: str = "sim_yolo11n", imgsz: int = 320,
                      export_shape: tuple[int, int] = (256, 320), batch: int = 16, train_seconds: float = 0.0,
                      history: Optional[list] = None) -> dict:
    """Evaluates a checkpoint on the test split, exports it to ONNX and writes the report.

    Args:
        weights: the ``.pt`` checkpoint.
        data_yaml: the dataset (its ``test`` split is evaluated).
        out_dir: where ``<name>.onnx`` and ``<name>.report.json`` go.
        name: file stem.
        imgsz: evaluation size.
        export_shape: fixed ONNX input ``(height, width)``.
        batch: evaluation batch.
        train_seconds: total training time, for the report.
        history: the training stages, for the report.

    Returns:
        The report.
    """
    require_ultralytics()
    prepare_offline(Path(weights).parent / "yolo_config")
    YOLO = _import_ultralytics()
    trained = YOLO(str(weights))
    metrics = trained.val(data=str(data_yaml), split="test", imgsz=imgsz, batch=batch, workers=0, plots=False,
                          device="cpu", verbose=False)
    names = trained.names
    per_class = {}
    for i, cls_index in enumerate(metrics.box.ap_class_index):
        p, r, ap50, ap = metrics.box.class_result(i)
        per_class[names[int(cls_index)]] = {"precision": round(float(p), 4), "recall": round(float(r), 4),
                                            "mAP50": round(float(ap50), 4), "mAP50-95": round(float(ap), 4)}
    onnx_path = Path(trained.export(format="onnx", opset=12, imgsz=list(export_shape), dynamic=False,
                                    simplify=True, device="cpu"))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{name}.onnx"
    shutil.copyfile(onnx_path, target)
    report = {
        "model": target.name,
        "architecture": "yolo11n (built from yolo11n.yaml, no pretrained weights)",
        "classes": [names[i] for i in sorted(names)],
        "train_imgsz": imgsz,
        "onnx_input_hw": list(export_shape),
        "opset": 12,
        "train_seconds": round(train_seconds, 1),
        "training": history or [],
        "test_split": {"images": "images/test", "mAP50": round(float(metrics.box.map50), 4),
                       "mAP50-95": round(float(metrics.box.map), 4), "per_class": per_class},
        "dataset": Path(data_yaml).name,
        "trainer": "Ultralytics (AGPL-3.0), training only; the runtime uses onnxruntime",
    }
    (out_dir / f"{name}.report.json").write_text(json.dumps(report, indent=2) + "\n")
    return report
