"""Forward-pass backends for the YOLO detector, and the process's cache of loaded models.

Why: the forward pass is most of a tick's cost, and which runtime runs it fastest depends on
the CPU (see docs/detector.md). The letterbox, decode and NMS are the detector's own
(``perception.yolo``), identical whichever runtime runs the graph, so two backends' boxes
differ only by their forward pass. Three runtimes take the same ``.onnx`` file:

- ``onnxruntime``: the default (an ``InferenceSession`` with :func:`session_options`).
- ``openvino``: Intel's runtime, an optional extra (``pip install 'treehound[openvino]'``).
- ``opencv``: ``cv2.dnn``, which ships with the OpenCV the project needs anyway.

Loading a model costs from a tenth of a second (onnxruntime fp32) to seconds (OpenVINO
compiling the int8 graph), and an evaluation builds a detector per episode. A process-wide
cache keeps each loaded model, keyed by backend, resolved path, file size, ``mtime_ns`` and
thread count; an entry is served only while the file's sha256 is still the one it was loaded
from, so a rewritten file is loaded afresh and a file that fails to load is never cached (its
error is the one a first load gives). A cached model is shared; what is per detector (the
input buffer, the latency monitor, OpenVINO's infer request) stays with the detector.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from perception.yolo_format import ModelError

#: The runtimes a detector can run its forward pass on.
BACKENDS = ("onnxruntime", "openvino", "opencv")
#: The extra that brings OpenVINO (pyproject.toml).
OPENVINO_HINT = "pip install 'treehound[openvino]'"
#: Loaded models kept per process (least recently used dropped first): a suite uses two or three.
CACHE_SIZE = 8


class BackendUnavailableError(ModelError):
    """A backend whose runtime is not installed here."""


def check_backend(backend: str) -> None:
    """Refuses an unknown backend, or one whose runtime cannot be imported, before any work.

    Raises:
        ValueError: an unknown name.
        BackendUnavailableError: OpenVINO is not installed (the message names the extra).
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown detector backend {backend!r} (known: {', '.join(BACKENDS)})")
    if backend == "openvino":
        import importlib.util

        try:
            found = importlib.util.find_spec("openvino") is not None
        except (ImportError, ValueError):  # a module entry set to None, a broken install
            found = False
        if not found:
            raise BackendUnavailableError(f"the openvino backend needs OpenVINO: {OPENVINO_HINT}")


def file_sha256(path: Path) -> str:
    """The hex sha256 of a file's bytes (10 MB in about 10 ms)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def model_precision(path: Path, input_dtype: np.dtype) -> str:
    """``"int8"`` for a quantised graph (QDQ pairs or QLinear operators), else the input's float type.

    Operator types are plain strings in the ONNX protobuf, so a byte search finds them
    without parsing the graph (onnx is not a run-time dependency).
    """
    data = path.read_bytes()
    if b"QuantizeLinear" in data or b"QLinearConv" in data:
        return "int8"
    return {np.dtype(np.float16): "fp16", np.dtype(np.float64): "fp64"}.get(np.dtype(input_dtype), "fp32")


# --------------------------------------------------------------------------- runtimes

def session_options(threads: int = 2):
    """onnxruntime CPU session options, as measured fastest here (see ``bench/bench_yolo.py``).

    Sequential execution (the graph is one chain; parallel mode only adds scheduling), all
    graph optimisations (they fuse the int8 model's QDQ pairs into integer kernels),
    ``threads`` intra-op threads with one inter-op thread, and intra-op threads that sleep
    rather than spin while they wait for work. Spinning buys latency on an idle machine (the
    int8 model: 5.8 against 7.6 ms here), but a robot's cores also run the renderer or camera
    driver, the tree and the servo: a spinning worker takes their time slices, and on this
    machine shared with other jobs it made every forward pass about twice as slow (the
    bench's ``--options`` row "spinning").
    """
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    options.log_severity_level = 3
    return options



def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


def _load_onnxruntime(path: Path, threads: int) -> Any:
    import onnxruntime as ort

    try:
        return ort.InferenceSession(str(path), sess_options=session_options(threads), providers=["CPUExecutionProvider"])
    except Exception as error:  # onnxruntime raises its own types for unparsable files
        raise ModelError(f"{path} is not a loadable ONNX model: {_first_line(error)}") from None


def _load_openvino(path: Path, threads: int) -> Any:
    check_backend("openvino")
    import openvino as ov

    # fp32 inference precision: on CPUs with AMX OpenVINO would otherwise run an fp32 graph in
    # bf16, and a model called fp32 must be one. One stream: a detector runs one frame at a
    # time. No pinning: a robot's cores are shared with the renderer and the tree.
    config = {"INFERENCE_NUM_THREADS": int(threads), "NUM_STREAMS": 1, "PERFORMANCE_HINT": "LATENCY",
              "INFERENCE_PRECISION_HINT": "f32", "ENABLE_CPU_PINNING": False}
    try:
        core = ov.Core()
        return core.compile_model(core.read_model(str(path)), "CPU", config)
    except Exception as error:
        raise ModelError(f"{path} is not a model OpenVINO can compile: {_first_line(error)}") from None


def _load_opencv(path: Path, threads: int) -> Any:
    import cv2

    try:
        return cv2.dnn.readNetFromONNX(str(path))
    except Exception as error:  # cv2.error
        raise ModelError(f"{path} is not a model OpenCV DNN can read: {_first_line(error)}") from None


_LOADERS: dict[str, Callable[[Path, int], Any]] = {"onnxruntime": _load_onnxruntime, "openvino": _load_openvino,
                                                   "opencv": _load_opencv}


@dataclass
class _Entry:
    sha256: str
    model: Any
    lock: threading.Lock  # OpenCV's net holds its input and runs one forward at a time


_cache: "OrderedDict[tuple, _Entry]" = OrderedDict()
_cache_lock = threading.Lock()
#: Loads performed (not served from the cache), per backend: what tests and benches count.
loads: dict[str, int] = {name: 0 for name in BACKENDS}


def _entry(backend: str, path: Path, threads: int) -> _Entry:
    """The cached model of ``path`` for ``backend`` and ``threads``, loaded when absent or stale."""
    check_backend(backend)
    resolved = path.resolve()
    stat = resolved.stat()
    key = (backend, str(resolved), stat.st_size, stat.st_mtime_ns, int(threads))
    sha = file_sha256(resolved)
    with _cache_lock:
        entry = _cache.get(key)
        if entry is not None and entry.sha256 == sha:
            _cache.move_to_end(key)
            return entry
    model = _LOADERS[backend](resolved, int(threads))  # raises ModelError; nothing is cached then
    entry = _Entry(sha256=sha, model=model, lock=threading.Lock())
    with _cache_lock:
        loads[backend] += 1
        for old in [k for k in _cache if k[:2] == key[:2] and k[4] == key[4]]:
            del _cache[old]  # the same file before it was rewritten
        _cache[key] = entry
        while len(_cache) > CACHE_SIZE:
            _cache.popitem(last=False)
    return entry


def clear_cache() -> None:
    """Drops every cached model (each is freed once no detector holds it)."""
    with _cache_lock:
        _cache.clear()


def onnxruntime_session(path: Path, threads: int) -> Any:
    """The (cached) onnxruntime session of ``path``: every backend's signature and class names come from it."""
    return _entry("onnxruntime", path, threads).model


def forward_runner(backend: str, path: Path, threads: int, input_name: str) -> Callable[[np.ndarray], np.ndarray]:
    """A function that runs one forward pass of ``path`` on ``backend`` and returns the head's output.

    Args:
        backend: one of :data:`BACKENDS`.
        path: the ``.onnx`` file.
        threads: the backend's threads: onnxruntime's intra-op threads, OpenVINO's
            ``INFERENCE_NUM_THREADS``; OpenCV's count is process-wide (``cv2.setNumThreads``),
            so it is set for the duration of each forward pass and the previous count put back.
        input_name: the graph's image input.

    Returns:
        ``run(tensor) -> output`` for a ``[1, 3, H, W]`` tensor; the output is the detector's
        own array (a copy where the runtime would reuse its buffer).

    Raises:
        ModelError: the runtime cannot load the file; BackendUnavailableError: not installed.
    """
    entry = _entry(backend, path, threads)
    model = entry.model
    if backend == "onnxruntime":
        return lambda tensor: model.run(None, {input_name: tensor})[0]
    if backend == "openvino":
        request = model.create_infer_request()  # per detector: it holds the input and output tensors

        def run_openvino(tensor: np.ndarray) -> np.ndarray:
            return np.array(request.infer({0: tensor})[0], copy=True)

        return run_openvino
    import cv2

    def run_opencv(tensor: np.ndarray) -> np.ndarray:
        with entry.lock:
            previous = cv2.getNumThreads()
            cv2.setNumThreads(int(threads))
            try:
                model.setInput(np.ascontiguousarray(tensor, dtype=np.float32))
                return np.array(model.forward(), copy=True)
            finally:
                cv2.setNumThreads(previous)

    return run_opencv


def backend_versions() -> dict[str, Optional[str]]:
    """The installed version of each backend's runtime (None where absent)."""
    import cv2
    import onnxruntime

    versions: dict[str, Optional[str]] = {"onnxruntime": onnxruntime.__version__, "opencv": cv2.__version__,
                                          "openvino": None}
    try:
        check_backend("openvino")
        import openvino

        versions["openvino"] = str(openvino.__version__)
    except (ImportError, ModelError):
        pass
    return versions
