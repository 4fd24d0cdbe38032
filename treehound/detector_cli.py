"""The detector's own commands: render a dataset, train the sim detector, quantise it to int8,
and time its backends on this machine.

Why: they make and check the shipped model and touch no mission; keeping them beside
``treehound/cli.py`` rather than in it leaves the mission commands readable there. Bad input is
a :class:`treehound.usage.UsageError` (one line, exit 2).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from treehound.usage import UsageError, one_line


def add_detector_parsers(sub: "argparse._SubParsersAction") -> None:
    """Adds ``make-dataset``, ``train-detector``, ``quantize-detector`` and ``bench-detector``."""
    data = sub.add_parser("make-dataset", help="render a labelled Ultralytics dataset from random worlds")
    data.add_argument("out")
    data.add_argument("--train", type=int, default=700)
    data.add_argument("--val", type=int, default=100)
    data.add_argument("--test", type=int, default=150)
    data.add_argument("--far-balls", type=int, default=0, metavar="N",
                      help="add N training images that each hold a sports ball under 16 px (hard cases)")
    train = sub.add_parser("train-detector", help="train YOLO11n from scratch (needs the [train] extra, AGPL-3.0)")
    train.add_argument("--data", required=True, help="the dataset's data.yaml")
    train.add_argument("--epochs", type=int, default=40)
    train.add_argument("--imgsz", type=int, default=320)
    train.add_argument("--batch", type=int, default=16)
    train.add_argument("--hours", type=float, default=None)
    train.add_argument("--scale", type=float, default=0.5, help="random zoom augmentation, +/- this fraction")
    train.add_argument("--init", default=None, help="continue from one of our own .pt checkpoints")
    train.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "perception" / "models"))
    quant = sub.add_parser("quantize-detector",
                           help="make the int8 detector (onnxruntime static QDQ, calibrated on rendered frames)")
    quant.add_argument("--model", default=None, help="the fp32 .onnx (default: the shipped model)")
    quant.add_argument("--out", default=None, help="the int8 .onnx (default: beside the model, .int8.onnx)")
    quant.add_argument("--calibration", type=int, default=200, metavar="N",
                       help="frames to calibrate on (rendered from training-range seeds)")
    quant.add_argument("--eval", type=int, default=1000, metavar="N",
                       help="held-out frames to compare fp32 and int8 on (0: skip)")
    bench = sub.add_parser("bench-detector",
                           help="time the detector's backends here, check each against fp32, choose yolo-auto's")
    bench.add_argument("--frames", type=int, default=None, metavar="N",
                       help="held-out frames to measure on (default: yolo-auto's own, 200)")
    bench.add_argument("--rounds", type=int, default=None, metavar="N",
                       help="timing rounds over those frames (default: yolo-auto's own, 1)")
    bench.add_argument("--threads", type=int, default=None, metavar="N",
                       help="each backend's threads (default 2; an eval worker runs 1)")
    bench.add_argument("--json", action="store_true", help="print the measurement as one JSON object")


def run_detector_command(ns: argparse.Namespace) -> int:
    """Runs one of the detector's commands."""
    return {"make-dataset": _cmd_make_dataset, "train-detector": _cmd_train,
            "quantize-detector": _cmd_quantize, "bench-detector": _cmd_bench}[ns.command](ns)


def _cmd_make_dataset(ns: argparse.Namespace) -> int:
    from sim.dataset import write_dataset
    from treehound.cli_checks import check_output_dir

    for name in ("train", "val", "test", "far_balls"):
        if getattr(ns, name) < 0:
            raise UsageError(f"--{name.replace('_', '-')} must be >= 0")
    check_output_dir(Path(ns.out), "make-dataset")

    def progress(split: str, done: int, total: int) -> None:
        if done % 50 == 0 or done == total:
            print(f"{split}: {done}/{total}", flush=True)

    try:
        print(write_dataset(Path(ns.out), ns.train, ns.val, ns.test, progress=progress, far_balls=ns.far_balls))
    except OSError as error:  # a disk that filled up, a folder removed while writing
        raise UsageError(f"make-dataset {ns.out}: writing failed ({one_line(error)})") from None
    return 0


def _cmd_train(ns: argparse.Namespace) -> int:
    from sim.train import train_detector

    if not Path(ns.data).is_file():
        raise UsageError(f"dataset file not found: {ns.data}")
    if ns.epochs < 1 or ns.imgsz < 32 or ns.imgsz % 32:
        raise UsageError("--epochs must be >= 1 and --imgsz a multiple of 32")
    if not 0.0 <= ns.scale < 1.0:
        raise UsageError("--scale must be in [0, 1)")
    report = train_detector(Path(ns.data), Path(ns.out), epochs=ns.epochs, imgsz=ns.imgsz, batch=ns.batch,
                            hours=ns.hours, init_weights=Path(ns.init) if ns.init else None,
                            scale=ns.scale)
    print(json.dumps(report, indent=2))
    return 0


def _cmd_quantize(ns: argparse.Namespace) -> int:
    from perception.yolo import DEFAULT_MODEL
    from sim.quantize import quantize_detector

    model = Path(ns.model) if ns.model else DEFAULT_MODEL
    if not model.is_file():
        raise UsageError(f"model file not found: {model}")
    if ns.calibration < 1 or ns.eval < 0:
        raise UsageError("--calibration must be >= 1 and --eval >= 0")
    out = Path(ns.out) if ns.out else model.with_name(model.stem + ".int8.onnx")
    report = quantize_detector(model, out, calibration_frames=ns.calibration, eval_frames=ns.eval,
                               progress=lambda text: print(text, flush=True))
    print(json.dumps(report, indent=2))
    return 0


def _cmd_bench(ns: argparse.Namespace) -> int:
    from sim.detector_choice import measure_here
    from sim.quantize import HELD_OUT_SEEDS

    from sim.detector_choice import DEFAULT_FRAMES, DEFAULT_ROUNDS

    ns.frames = DEFAULT_FRAMES if ns.frames is None else ns.frames
    ns.rounds = DEFAULT_ROUNDS if ns.rounds is None else ns.rounds
    if not 1 <= ns.frames <= len(HELD_OUT_SEEDS):
        raise UsageError(f"--frames must be in [1, {len(HELD_OUT_SEEDS)}], got {ns.frames}")
    if ns.rounds < 1:
        raise UsageError(f"--rounds must be >= 1, got {ns.rounds}")
    if ns.threads is not None and ns.threads < 1:
        raise UsageError(f"--threads must be >= 1, got {ns.threads}")
    from perception.detector_choice import cache_path

    choice = measure_here(ns.threads, frames=ns.frames, rounds=ns.rounds)
    cache = cache_path(choice.key)
    if ns.json:
        print(json.dumps({**choice.to_dict(), "cache": str(cache)}))
        return 0
    print(f"{choice.frames} held-out frames x {choice.rounds} rounds, {choice.threads} thread(s), "
          f"{choice.key.get('cpu')} ({choice.key.get('usable_cores')} cores); forward pass in ms")
    print(f"{'detector':20s} {'backend':18s} {'median':>7s} {'p95':>7s} {'mAP50':>7s} {'boxes':>6s}  agrees  chosen")
    for m in choice.measurements:
        print(f"{m.kind:20s} {m.backend_name:18s} {m.median_ms:7.2f} {m.p95_ms:7.2f} {m.map50:7.4f} "
              f"{m.agreement:6.0%}  {'yes' if m.agrees else 'no':6s}  {'*' if m.kind == choice.kind else ''}")
        if m.reason:
            print(f"    {m.reason}")
    for kind, reason in choice.skipped.items():
        print(f"{kind:20s} skipped: {reason}")
    print(f"chosen: {choice.describe()}")
    print(f"cached in {cache}" if cache.is_file() else f"not cached: {cache} could not be written")
    return 0
