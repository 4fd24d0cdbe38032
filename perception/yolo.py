"""YOLO detectors: an Ultralytics-format YOLOv8/YOLO11 ONNX export run by onnxruntime, OpenVINO or OpenCV.

Why: missions must see through a real model. The same detector takes treehound's shipped
sim-trained ``sim_yolo11n.onnx`` or a COCO ``yolo11n.onnx`` exported on a real robot; an
optional backend runs ``.pt`` files through Ultralytics when that is installed (it is never
needed at run time here).

The pipeline is the one Ultralytics exports expect: letterbox, one forward pass, decode
(the format's pure functions are in ``perception.yolo_format`` and importable from here).
The forward pass runs on one of ``perception.yolo_backends.BACKENDS``; everything around it is
this module's, so two backends' boxes differ only by their forward pass. Loaded models are
cached per process (same file, backend and threads: no second load).

A model is fed the element type its input declares (an fp32 export, a float16 conversion, a
uint8-input graph) and its head is read whatever float type it has, so a model of another
precision is a drop-in file; ``INT8_MODEL`` is the shipped model quantised to int8 (its graph
takes float32 and quantises inside).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np

from perception.latency import LatencyMonitor
from perception.params import require_fraction
from perception.types import Box, Detection
from perception.yolo_backends import (BACKENDS, check_backend, forward_runner, model_precision,  # noqa: F401
                                      onnxruntime_session, session_options)
# The format's functions stay importable from here (nms is not used here, only handed on).
from perception.yolo_format import (ModelError, decode_output, letterbox, load_names_file, nms,  # noqa: F401
                                     parse_names, unletterbox_boxes)

#: The detector shipped with treehound (trained on rendered frames; see the README).
DEFAULT_MODEL = Path(__file__).resolve().parent / "models" / "sim_yolo11n.onnx"
#: The same model quantised to int8 (static QDQ, per-channel weights; ``treehound quantize-detector``).
INT8_MODEL = DEFAULT_MODEL.with_name("sim_yolo11n.int8.onnx")
#: The named detectors: ``(backend, model)`` for each name a mission's ``--detector`` takes.
NAMED_DETECTORS = {"yolo": ("onnxruntime", DEFAULT_MODEL), "yolo-int8": ("onnxruntime", INT8_MODEL),
                   "yolo-openvino": ("openvino", DEFAULT_MODEL), "yolo-openvino-int8": ("openvino", INT8_MODEL),
                   "yolo-opencv": ("opencv", DEFAULT_MODEL)}
#: Intra-op threads of a detector unless told otherwise (these machines have 2 cores).
DEFAULT_THREADS = 2

#: onnxruntime's tensor element types that an image input may declare, as numpy dtypes.
#: Float inputs take pixels scaled to [0, 1]; a uint8 input takes the raw pixels.
_INPUT_DTYPES = {"tensor(float)": np.float32, "tensor(float16)": np.float16, "tensor(double)": np.float64,
                 "tensor(uint8)": np.uint8}
_FLOAT_OUTPUTS = ("tensor(float)", "tensor(float16)", "tensor(double)")


def check_image(image: np.ndarray) -> None:
    """Raises ``ValueError`` unless ``image`` is an ``(H, W, 3) uint8`` array."""
    if not isinstance(image, np.ndarray):
        raise ValueError(f"expected an RGB image as a numpy array, got {type(image).__name__}")
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] < 2 or image.shape[1] < 2:
        raise ValueError(f"expected an (H, W, 3) RGB image, got shape {image.shape}")
    if image.dtype != np.uint8:
        raise ValueError(f"expected a uint8 image, got dtype {image.dtype}")


class YoloOnnxDetector:
    """Runs an Ultralytics-format YOLO ONNX export on a CPU runtime (onnxruntime unless told otherwise).

    Args:
        model_path: the ``.onnx`` file (default: the shipped sim detector).
        conf_threshold: minimum class score, in [0, 1].
        iou_threshold: NMS overlap threshold, in [0, 1].
        classes: class names to report (default all); unknown names are an error.
        names: class names overriding the model's metadata: a list, or a names file path.
        threads: the backend's threads (default 2: these machines have 2 cores); see
            :func:`perception.yolo_backends.forward_runner` for what each backend does with it.
        monitor: where the pre-processing, inference and post-processing wall times go
            (``detector_pre``, ``detector_inference``, ``detector_post``, milliseconds); None: nowhere.
        agnostic_nms: one label per object: overlapping boxes of different classes keep only
            the best-scoring one (a robot acting on "the ball" must not act on a cup that the
            model also half-believes is a ball).
        backend: which runtime runs the forward pass, one of ``perception.yolo_backends.BACKENDS``.
            The model's signature and class names are always read through onnxruntime (the
            reference), so every backend accepts and refuses the same files.

    Attributes:
        backend_name: the backend and the model's precision, e.g. ``"onnxruntime-int8"``.

    Raises:
        ModelError: missing file, not an ONNX model, no class names, or not a detection head;
            ``BackendUnavailableError`` (a ModelError) when the backend is not installed.
        ValueError: thresholds out of range, unknown class names or an unknown backend.
    """

    source = "yolo"
    #: ``detect`` depends on the image alone (a session holds no state between frames).
    image_only = True

    def __init__(self, model_path: Union[str, Path] = DEFAULT_MODEL, conf_threshold: float = 0.25,
                 iou_threshold: float = 0.45, classes: Optional[Sequence[str]] = None,
                 names: Union[Sequence[str], str, Path, None] = None, threads: int = 2,
                 agnostic_nms: bool = True, monitor: Optional[LatencyMonitor] = None,
                 backend: str = "onnxruntime") -> None:
        require_fraction("conf_threshold", conf_threshold)
        require_fraction("iou_threshold", iou_threshold)
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"threads must be an integer >= 1, got {threads!r}")
        check_backend(backend)
        path = Path(model_path)
        if not path.is_file():
            raise ModelError(f"model file not found: {path}")
        self.session = onnxruntime_session(path, threads)
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        if len(inputs) != 1 or len(inputs[0].shape) != 4:
            raise ModelError(f"{path}: expected one image input [1, 3, H, W], got "
                             f"{[list(i.shape) for i in inputs]}")
        shape = inputs[0].shape
        if not all(isinstance(d, int) for d in shape[2:]):
            raise ModelError(f"{path}: the input size must be fixed (export with dynamic=False), got {shape}")
        if shape[1] != 3:
            raise ModelError(f"{path}: expected 3 input channels, got {shape[1]}")
        if inputs[0].type not in _INPUT_DTYPES:
            raise ModelError(f"{path}: the image input is {inputs[0].type}; expected one of "
                             f"{', '.join(_INPUT_DTYPES)}")
        if outputs[0].type not in _FLOAT_OUTPUTS:
            raise ModelError(f"{path}: the output is {outputs[0].type}, not a float detection head")
        #: The input's element type: frames are fed as the model declares (float16 included).
        self.input_dtype = np.dtype(_INPUT_DTYPES[inputs[0].type])
        self.input_name = inputs[0].name
        self.input_shape = (int(shape[2]), int(shape[3]))
        out_shape = outputs[0].shape
        if len(outputs) < 1 or len(out_shape) != 3 or not isinstance(out_shape[1], int) or out_shape[1] < 5:
            raise ModelError(f"{path}: output {outputs[0].name} has shape {out_shape}, "
                             "not a YOLO detection head [1, 4+nc, N]")
        num_classes = int(out_shape[1]) - 4
        if names is None:
            metadata = self.session.get_modelmeta().custom_metadata_map
            resolved = parse_names(metadata.get("names"))
        elif isinstance(names, (str, Path)):
            resolved = load_names_file(names)
        else:
            resolved = [str(n) for n in names]
        if not resolved:
            raise ModelError(f"{path}: no class names in the model's metadata; pass names=")
        if len(resolved) != num_classes:
            raise ModelError(f"{path}: the head has {num_classes} classes but {len(resolved)} names were given")
        self.class_names = resolved
        if classes is not None:
            unknown = [c for c in classes if c not in resolved]
            if unknown:
                raise ValueError(f"unknown class(es) {unknown} (the model knows: {', '.join(resolved)})")
            self.class_filter: Optional[list[int]] = [resolved.index(c) for c in classes]
        else:
            self.class_filter = None
        self.conf_threshold = conf_threshold
        self.iou_threshold = iou_threshold
        self.agnostic_nms = agnostic_nms
        self.model_path = path
        self.monitor = monitor
        self.backend = backend
        self.threads = threads
        self.backend_name = f"{backend}-{model_precision(path, self.input_dtype)}"
        self._forward = forward_runner(backend, path, threads, self.input_name)
        # One input buffer for the detector's life: a frame is packed into it, not into a new array.
        self._tensor = np.empty((1, 3, *self.input_shape), dtype=self.input_dtype)

    def preprocess(self, image: np.ndarray) -> tuple[np.ndarray, float, tuple[float, float]]:
        """Letterboxes and packs an RGB frame into the model's ``[1, 3, H, W]`` input.

        Returns:
            ``(tensor, scale, pad)``; the tensor is the detector's own buffer, overwritten by
            the next call, in the dtype the model's input declares.
        """
        check_image(image)
        padded, scale, pad = letterbox(image, self.input_shape)
        chw = padded.transpose(2, 0, 1)
        if self.input_dtype == np.uint8:
            self._tensor[0] = chw
        else:
            np.divide(chw, self.input_dtype.type(255.0), out=self._tensor[0], casting="unsafe")
        return self._tensor, scale, pad

    def forward(self, tensor: np.ndarray) -> np.ndarray:
        """The head's raw ``[1, 4 + nc, N]`` output for a packed input (see :meth:`preprocess`)."""
        return self._forward(tensor)

    def decode(self, output: np.ndarray, scale: float, pad: tuple[float, float], image_shape: tuple[int, int],
               conf_threshold: Optional[float] = None, agnostic_nms: Optional[bool] = None) -> list[Detection]:
        """Detections from a head's output, with the detector's thresholds unless others are given.

        Args:
            output: from :meth:`forward`.
            scale, pad: from :meth:`preprocess`.
            image_shape: the original frame's ``(height, width)``.
            conf_threshold, agnostic_nms: override the detector's (one forward pass, two readings:
                the mAP protocol reads the whole ranking, a mission its operating point).
        """
        conf = self.conf_threshold if conf_threshold is None else conf_threshold
        agnostic = self.agnostic_nms if agnostic_nms is None else agnostic_nms
        xyxy, scores, class_ids = decode_output(output, conf, self.iou_threshold, self.class_filter, agnostic=agnostic)
        boxes = unletterbox_boxes(xyxy, scale, pad, image_shape)
        return [Detection(box=Box(*map(float, b)), label=self.class_names[int(c)], score=float(s), source=self.source)
                for b, s, c in zip(boxes, scores, class_ids) if b[2] > b[0] and b[3] > b[1]]

    def detect(self, image: np.ndarray) -> list[Detection]:
        """Detects objects in an ``(H, W, 3) uint8`` RGB frame."""
        start = time.perf_counter()
        tensor, scale, pad = self.preprocess(image)
        inferred = time.perf_counter()
        output = self._forward(tensor)
        decoded = time.perf_counter()
        detections = self.decode(output, scale, pad, image.shape[:2])
        if self.monitor is not None:
            end = time.perf_counter()
            self.monitor.record("detector_pre", (inferred - start) * 1e3)
            self.monitor.record("detector_inference", (decoded - inferred) * 1e3)
            self.monitor.record("detector_post", (end - decoded) * 1e3)
        return detections


# --------------------------------------------------------------------------- optional .pt

class UltralyticsDetector:
    """Runs a ``.pt`` model through Ultralytics (optional; AGPL-3.0; never needed at run time).

    Args:
        model_path: the ``.pt`` file.
        conf_threshold: minimum score.
        iou_threshold: NMS threshold.
        classes: class names to report (default all).
        imgsz: inference size.
    """

    source = "yolo-pt"
    backend_name = "ultralytics"

    def __init__(self, model_path: Union[str, Path], conf_threshold: float = 0.25, iou_threshold: float = 0.45,
                 classes: Optional[Sequence[str]] = None, imgsz: int = 320) -> None:
        path = Path(model_path)
        if not path.is_file():
            raise ModelError(f"model file not found: {path}")
        try:
            from ultralytics import YOLO
        except ImportError:
            raise ModelError(".pt models need Ultralytics: pip install -e '.[train]' (AGPL-3.0), "
                             "or export the model to ONNX") from None
        try:
            self.model = YOLO(str(path))
        except Exception as error:
            raise ModelError(f"{path} is not a loadable Ultralytics model: {error}") from None
        self.class_names = [self.model.names[i] for i in sorted(self.model.names)]
        self.class_filter = None if classes is None else [self.class_names.index(c) for c in classes]
        self.conf_threshold, self.iou_threshold, self.imgsz = conf_threshold, iou_threshold, imgsz

    def detect(self, image: np.ndarray) -> list[Detection]:
        check_image(image)
        result = self.model.predict(image[..., ::-1], imgsz=self.imgsz, conf=self.conf_threshold,
                                    iou=self.iou_threshold, classes=self.class_filter, verbose=False, device="cpu")[0]
        out = []
        for xyxy, score, cls in zip(result.boxes.xyxy.numpy(), result.boxes.conf.numpy(), result.boxes.cls.numpy()):
            out.append(Detection(box=Box(*map(float, xyxy)), label=self.class_names[int(cls)], score=float(score),
                                 source=self.source))
        return out


def load_detector(model_path: Union[str, Path] = DEFAULT_MODEL, **kwargs) -> Union[YoloOnnxDetector, UltralyticsDetector]:
    """A YOLO detector for a ``.onnx`` (onnxruntime) or ``.pt`` (Ultralytics) file."""
    path = Path(model_path)
    if path.suffix.lower() == ".pt":
        return UltralyticsDetector(path, **kwargs)
    return YoloOnnxDetector(path, **kwargs)


def named_detector(kind: str, threads: int = DEFAULT_THREADS, **kwargs) -> YoloOnnxDetector:
    """The detector of one of :data:`NAMED_DETECTORS` (``"yolo-openvino-int8"`` ...).

    Args:
        kind: the name.
        threads: the backend's threads.
        kwargs: the rest of :class:`YoloOnnxDetector`'s settings (thresholds, monitor).

    Raises:
        ValueError: an unknown name; ModelError as :class:`YoloOnnxDetector` raises it.
    """
    if kind not in NAMED_DETECTORS:
        raise ValueError(f"unknown YOLO detector {kind!r} (known: {', '.join(NAMED_DETECTORS)})")
    backend, model = NAMED_DETECTORS[kind]
    return YoloOnnxDetector(model, threads=threads, backend=backend, **kwargs)
