"""The vision-language model: open-vocabulary *locate* and *verify*, asynchronous, never trusted blindly.

Why: YOLO knows fixed classes; users ask for "the red ball". A VLM can answer that, but it is
slow (seconds), sometimes wrong, sometimes talks prose instead of JSON, and sometimes sees
things that are not there. So:

* A request returns a :class:`PendingAnswer` that a leaf polls each tick; it can be cancelled
  and it times out. Nothing here blocks a tick.
* The model's text is *input data*. :func:`parse_locate` and :func:`parse_verify` check it
  against a schema (JSON object, required fields and types, ``found`` consistent with
  ``box``, the box inside the image, a sane size and aspect ratio) and turn anything else
  into a rejection with a reason, counted, never a crash and never a move.

Backends produce the model's raw text: the OpenAI-compatible HTTP client
(``perception.vlm_openai``) and the simulated VLM (``sim.sim_vlm``) both answer in the same
text, so the same parser runs in every test.

Box conventions differ by model family and are a setting (:data:`BOX_FORMATS`):
``xyxy_norm`` (x1, y1, x2, y2 in [0, 1]), ``xyxy_1000`` (the same on a 0-1000 grid, Qwen-VL),
``yxyx_1000`` (Gemma / PaliGemma's y_min, x_min, y_max, x_max on 0-1000) and ``xyxy_pixels``
(absolute pixels of the image as sent, Qwen2.5-VL).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from typing import Any, Optional, Protocol

import numpy as np

from perception.types import Box

BOX_FORMATS = {
    "xyxy_norm": "x1, y1, x2, y2 as fractions of the image width and height, each between 0 and 1",
    "xyxy_1000": "x1, y1, x2, y2 on a 0-1000 grid over the image width and height",
    "yxyx_1000": "y_min, x_min, y_max, x_max on a 0-1000 grid over the image height and width",
    "xyxy_pixels": "x1, y1, x2, y2 in pixels of the image",
}

#: Model-name fragments -> box convention; first match wins (see :func:`box_format_for_model`).
MODEL_BOX_PRESETS: tuple[tuple[str, str], ...] = (
    ("paligemma", "yxyx_1000"),
    ("gemma", "yxyx_1000"),
    ("qwen2.5-vl", "xyxy_pixels"),
    ("qwen2_5_vl", "xyxy_pixels"),
    ("qwen3-vl", "xyxy_1000"),
    ("qwen-vl", "xyxy_1000"),
    ("qwen2-vl", "xyxy_1000"),
    ("gpt-4", "xyxy_norm"),
    ("gpt-5", "xyxy_norm"),
    ("llava", "xyxy_norm"),
)


def box_format_for_model(model: str, default: str = "xyxy_norm") -> str:
    """The box convention a model family answers in, from its name (a documented preset table)."""
    name = model.lower()
    for fragment, box_format in MODEL_BOX_PRESETS:
        if fragment in name:
            return box_format
    return default


# --------------------------------------------------------------------------- answers

@dataclass(frozen=True)
class ValidationLimits:
    """What a sane box looks like.

    Args:
        min_side_px: a box side shorter than this is not an object.
        max_area_fraction: a box covering more of the image than this is not a localisation.
        max_aspect: width/height (or height/width) above this is not an object of interest.
        edge_tolerance: how far (as a fraction of the image) a box may stick out before it is
            rejected rather than clipped (models round coordinates).
    """

    min_side_px: float = 3.0
    max_area_fraction: float = 0.9
    max_aspect: float = 8.0
    edge_tolerance: float = 0.02


@dataclass(frozen=True)
class LocateAnswer:
    """The VLM's answer to "find <description>".

    Args:
        found: the model says the object is in the image (and the box passed validation).
        box: the box in pixels of the frame the request was made on, when found.
        rejected: why the answer was rejected ("" when it was accepted).
        text: the model's raw words.
    """

    found: bool
    box: Optional[Box]
    rejected: str = ""
    text: str = ""

    @property
    def ok(self) -> bool:
        return not self.rejected


@dataclass(frozen=True)
class VerifyAnswer:
    """The VLM's answer to "is this <description>?".

    Args:
        match: yes or no.
        confidence: the model's stated confidence in its answer, [0, 1].
        reason: the model's words about why.
        rejected: why the answer was rejected ("" when it was accepted).
        text: the raw text.
    """

    match: bool
    confidence: float
    reason: str = ""
    rejected: str = ""
    text: str = ""

    @property
    def ok(self) -> bool:
        return not self.rejected


def locate_rejection(reason: str, text: str) -> LocateAnswer:
    return LocateAnswer(found=False, box=None, rejected=reason, text=text)


def verify_rejection(reason: str, text: str) -> VerifyAnswer:
    return VerifyAnswer(match=False, confidence=0.0, rejected=reason, text=text)


# --------------------------------------------------------------------------- prompts

def locate_prompt(description: str, box_format: str) -> str:
    """The locate question, asking for JSON in the configured box convention."""
    return (f"Find {description} in the image. Reply with one JSON object and nothing else: "
            f'{{"found": true, "box": [a, b, c, d]}} where the box is {BOX_FORMATS[box_format]}, '
            f'or {{"found": false, "box": null}} if it is not visible.')


def verify_prompt(description: str) -> str:
    """The verify question on a crop."""
    return (f"Is the main object in this image {description}? Reply with one JSON object and nothing else: "
            f'{{"match": true or false, "confidence": a number from 0 to 1, "reason": "a few words"}}.')


# --------------------------------------------------------------------------- parsing

_FENCE = re.compile(r"```(?:json)?\s*(.*?)```", re.S | re.I)


def extract_json_object(text: str) -> tuple[Optional[dict], str]:
    """Finds the one JSON object in a model's reply (bare, or inside a code fence).

    Returns:
        ``(object, "")`` or ``(None, reason)``.
    """
    if not isinstance(text, str) or not text.strip():
        return None, "empty answer"
    candidates = [m.group(1) for m in _FENCE.finditer(text)] + [text]
    for candidate in candidates:
        candidate = candidate.strip()
        start = candidate.find("{")
        if start < 0:
            continue
        try:
            obj, _ = json.JSONDecoder().raw_decode(candidate[start:])
        except json.JSONDecodeError:
            continue
        if isinstance(obj, dict):
            return obj, ""
    if "{" in text:
        return None, "malformed JSON (truncated or invalid)"
    return None, "no JSON object in the answer (prose)"


def _finite_numbers(values: Any, count: int) -> Optional[list[float]]:
    if not isinstance(values, (list, tuple)) or len(values) != count:
        return None
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return None
        out.append(float(v))
    return out


def box_to_pixels(values: list[float], box_format: str, width: int, height: int) -> Box:
    """Converts a box in ``box_format`` over a ``width`` x ``height`` image into pixels (unchecked)."""
    a, b, c, d = values
    if box_format == "xyxy_norm":
        return Box(a * width, b * height, c * width, d * height)
    if box_format == "xyxy_1000":
        return Box(a * width / 1000.0, b * height / 1000.0, c * width / 1000.0, d * height / 1000.0)
    if box_format == "yxyx_1000":
        return Box(b * width / 1000.0, a * height / 1000.0, d * width / 1000.0, c * height / 1000.0)
    if box_format == "xyxy_pixels":
        return Box(a, b, c, d)
    raise ValueError(f"unknown box format {box_format!r} (known: {', '.join(BOX_FORMATS)})")


def pixels_to_box_values(box: Box, box_format: str, width: int, height: int) -> list[float]:
    """The inverse of :func:`box_to_pixels` (what a model would write for a pixel box)."""
    if box_format == "xyxy_norm":
        return [box.x1 / width, box.y1 / height, box.x2 / width, box.y2 / height]
    if box_format == "xyxy_1000":
        return [1000.0 * box.x1 / width, 1000.0 * box.y1 / height, 1000.0 * box.x2 / width, 1000.0 * box.y2 / height]
    if box_format == "yxyx_1000":
        return [1000.0 * box.y1 / height, 1000.0 * box.x1 / width, 1000.0 * box.y2 / height, 1000.0 * box.x2 / width]
    if box_format == "xyxy_pixels":
        return [box.x1, box.y1, box.x2, box.y2]
    raise ValueError(f"unknown box format {box_format!r} (known: {', '.join(BOX_FORMATS)})")


def validate_box(box: Box, width: int, height: int, limits: ValidationLimits = ValidationLimits()
                 ) -> tuple[Optional[Box], str]:
    """Checks a pixel box against the image and the limits; returns ``(clipped box, "")`` or ``(None, reason)``."""
    if box.x2 <= box.x1 or box.y2 <= box.y1:
        return None, f"degenerate box ({box.x1:.0f}, {box.y1:.0f}, {box.x2:.0f}, {box.y2:.0f}): corners out of order"
    tol_x, tol_y = limits.edge_tolerance * width, limits.edge_tolerance * height
    if box.x1 < -tol_x or box.y1 < -tol_y or box.x2 > width + tol_x or box.y2 > height + tol_y:
        return None, (f"box ({box.x1:.0f}, {box.y1:.0f}, {box.x2:.0f}, {box.y2:.0f}) outside the "
                      f"{width}x{height} image")
    box = box.clipped(width, height)
    if box.width < limits.min_side_px or box.height < limits.min_side_px:
        return None, f"box too small ({box.width:.1f} x {box.height:.1f} px)"
    if box.area > limits.max_area_fraction * width * height:
        return None, f"box covers {100 * box.area / (width * height):.0f}% of the image"
    aspect = max(box.width / box.height, box.height / box.width)
    if aspect > limits.max_aspect:
        return None, f"implausible aspect ratio {aspect:.1f}"
    return box, ""


def parse_locate(text: str, box_format: str, width: int, height: int,
                 limits: ValidationLimits = ValidationLimits(), scale: float = 1.0) -> LocateAnswer:
    """Parses and validates a locate answer.

    Args:
        text: the model's reply.
        box_format: the convention the model was asked to answer in.
        width: width of the image *as sent* to the model.
        height: its height.
        limits: box sanity limits.
        scale: factor from the sent image to the original frame (pixels); 1 when not resized.

    Returns:
        A :class:`LocateAnswer`; ``rejected`` says why when the answer is unusable.
    """
    obj, reason = extract_json_object(text)
    if obj is None:
        return locate_rejection(reason, text)
    found = obj.get("found")
    if not isinstance(found, bool):
        return locate_rejection("field 'found' missing or not true/false", text)
    raw_box = obj.get("box")
    if not found:
        if raw_box not in (None, [], ""):
            return locate_rejection("inconsistent: found is false but a box was given", text)
        return LocateAnswer(found=False, box=None, text=text)
    if raw_box is None:
        return locate_rejection("inconsistent: found is true but no box was given", text)
    values = _finite_numbers(raw_box, 4)
    if values is None:
        return locate_rejection("field 'box' is not a list of four finite numbers", text)
    box = box_to_pixels(values, box_format, width, height)
    box, reason = validate_box(box, width, height, limits)
    if box is None:
        return locate_rejection(reason, text)
    if scale != 1.0:
        box = Box(box.x1 * scale, box.y1 * scale, box.x2 * scale, box.y2 * scale)
    return LocateAnswer(found=True, box=box, text=text)


def parse_verify(text: str) -> VerifyAnswer:
    """Parses and validates a verify answer (``match`` bool, ``confidence`` in [0, 1], ``reason``)."""
    obj, reason = extract_json_object(text)
    if obj is None:
        return verify_rejection(reason, text)
    match = obj.get("match")
    if not isinstance(match, bool):
        return verify_rejection("field 'match' missing or not true/false", text)
    confidence = obj.get("confidence")
    if isinstance(confidence, bool) or not isinstance(confidence, (int, float)) or not math.isfinite(confidence):
        return verify_rejection("field 'confidence' missing or not a number", text)
    if not 0.0 <= confidence <= 1.0:
        return verify_rejection(f"confidence {confidence} outside [0, 1]", text)
    words = obj.get("reason", "")
    if not isinstance(words, str):
        words = str(words)
    return VerifyAnswer(match=match, confidence=float(confidence), reason=words[:500], text=text)


# --------------------------------------------------------------------------- requests

class RawRequest(Protocol):
    """A backend's in-flight request for the model's raw text."""

    def done(self) -> bool:
        """Whether the answer (or an error) is available."""
        ...

    def text(self) -> str:
        """The model's reply; raises :class:`VlmUnavailable` for a transport failure."""
        ...

    def cancel(self) -> None:
        """Gives up on the request (its answer, if it comes, is dropped)."""
        ...


class VlmUnavailable(RuntimeError):
    """The VLM could not answer: server down, HTTP error, network timeout."""


class VlmBackend(Protocol):
    """Where the raw text comes from (an HTTP server, the simulated VLM)."""

    box_format: str

    def submit(self, kind: str, prompt: str, image: np.ndarray, region: Optional[Box]) -> tuple[RawRequest, tuple[int, int], float]:
        """Sends a question about ``image`` (cropped to ``region`` when given).

        Returns:
            ``(request, (width, height) of the image as sent, scale from sent to original)``.
        """
        ...


@dataclass
class VlmStats:
    """Counters a mission reports."""

    calls: int = 0
    rejections: int = 0
    unavailable: int = 0
    timeouts: int = 0
    cancelled: int = 0
    reasons: list[str] = field(default_factory=list)

    def reject(self, reason: str) -> None:
        self.rejections += 1
        if len(self.reasons) < 50:
            self.reasons.append(reason)


class PendingAnswer:
    """A request a leaf polls: ``poll()`` is ``None`` until an answer (or a rejection) is ready.

    Args:
        request: the backend's raw request.
        parse: turns the raw text into an answer.
        fail: makes a rejection answer from a reason.
        stats: counters to update.
        deadline: robot-clock time after which the request counts as timed out.
        clock: the robot's clock.
    """

    def __init__(self, request: RawRequest, parse, fail, stats: VlmStats, deadline: float, clock) -> None:
        self._request = request
        self._parse = parse
        self._fail = fail
        self._stats = stats
        self.deadline = deadline
        self._clock = clock
        self._answer = None
        self.cancelled = False

    def poll(self):
        """The answer once ready (accepted or rejected), ``None`` while waiting."""
        if self._answer is not None or self.cancelled:
            return self._answer
        if self._request.done():
            try:
                answer = self._parse(self._request.text())
            except VlmUnavailable as error:
                self._stats.unavailable += 1
                answer = self._fail(f"VLM unavailable: {error}", "")
            if answer.rejected:
                self._stats.reject(answer.rejected)
            self._answer = answer
            return answer
        if self._clock() >= self.deadline:
            self._request.cancel()
            self._stats.timeouts += 1
            self._answer = self._fail("timed out waiting for the VLM", "")
            self._stats.reject(self._answer.rejected)
            return self._answer
        return None

    def cancel(self) -> None:
        """Drops the request (e.g. from a leaf's ``terminate()``)."""
        if self._answer is None and not self.cancelled:
            self._request.cancel()
            self._stats.cancelled += 1
        self.cancelled = True


class Vlm:
    """The client leaves use: asks locate/verify questions and hands back pending answers.

    Args:
        backend: the raw-text backend.
        clock: the robot's clock (``robot.now``); timeouts are in its seconds.
        timeout_s: robot seconds a request may take before it counts as timed out.
        limits: box sanity limits.
        verify_padding: fraction of the box added on each side of a verify crop.
    """

    def __init__(self, backend: VlmBackend, clock, timeout_s: float = 20.0,
                 limits: ValidationLimits = ValidationLimits(), verify_padding: float = 0.15) -> None:
        if not (math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f"VLM timeout_s must be > 0, got {timeout_s!r}")
        if backend.box_format not in BOX_FORMATS:
            raise ValueError(f"unknown box format {backend.box_format!r} (known: {', '.join(BOX_FORMATS)})")
        self.backend = backend
        self.clock = clock
        self.timeout_s = timeout_s
        self.limits = limits
        self.verify_padding = verify_padding
        self.stats = VlmStats()

    def locate(self, image: np.ndarray, description: str) -> PendingAnswer:
        """Asks where ``description`` is in ``image``; the answer's box is in ``image``'s pixels."""
        self.stats.calls += 1
        prompt = locate_prompt(description, self.backend.box_format)
        request, (w, h), scale = self.backend.submit("locate", prompt, image, None)
        box_format, limits = self.backend.box_format, self.limits
        return PendingAnswer(request, lambda text: parse_locate(text, box_format, w, h, limits, scale),
                             locate_rejection, self.stats, self.clock() + self.timeout_s, self.clock)

    def verify(self, image: np.ndarray, box: Box, description: str) -> PendingAnswer:
        """Asks whether the (padded) crop of ``box`` in ``image`` is ``description``."""
        self.stats.calls += 1
        height, width = image.shape[:2]
        region = box.padded(self.verify_padding).clipped(width, height)
        request, _, _ = self.backend.submit("verify", verify_prompt(description), image, region)
        return PendingAnswer(request, parse_verify, verify_rejection, self.stats, self.clock() + self.timeout_s,
                             self.clock)
