"""The vision-language model client: open-vocabulary *locate* and *verify*, asynchronous, never trusted blindly.

Why: YOLO knows fixed classes; users ask for "the red ball". A VLM can answer that, but it is
slow (seconds), sometimes wrong, sometimes talks prose instead of JSON, and sometimes sees
things that are not there. So:

* A request returns a :class:`PendingAnswer` that a leaf polls each tick; it can be cancelled
  and it times out. Nothing here blocks a tick.
* The question is asked the way the backend's model family was trained to answer it
  (``perception.vlm_families``), and the model's text is *input data*:
  ``perception.vlm_parse`` reads the family's native answer, checks it against a schema and
  turns anything else into a rejection with a reason, counted, never a crash and never a move.

Backends produce the model's raw text: the OpenAI-compatible HTTP client
(``perception.vlm_openai``) and the simulated VLM (``sim.sim_vlm``). A backend names its
``box_format`` (the convention the ``canonical`` family is asked for, :data:`BOX_FORMATS`)
and may name a ``family`` (default ``canonical``), so the same parser runs in every test.

The parsing names (``parse_locate``, ``parse_verify``, ``LocateAnswer``, ``BOX_FORMATS``, ...)
live in ``perception.vlm_parse`` and are re-exported here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Protocol

import numpy as np

from perception import vlm_families
from perception.types import Box
from perception.vlm_trust import TrustPolicy, TrustRecord, control_description
from perception.vlm_parse import (BOX_FORMATS, MODEL_BOX_PRESETS, LocateAnswer, ValidationLimits, VerifyAnswer,
                                  box_format_for_model, box_to_pixels, extract_json_object, locate_rejection,
                                  parse_locate, parse_verify, pixels_to_box_values, validate_box,
                                  verify_rejection)

__all__ = [
    "BOX_FORMATS", "ControlledAnswer", "MODEL_BOX_PRESETS", "LocateAnswer", "PendingAnswer", "RawRequest", "ValidationLimits",
    "VerifyAnswer", "Vlm", "VlmBackend", "VlmStats", "VlmUnavailable", "box_format_for_model", "box_to_pixels",
    "extract_json_object", "locate_prompt", "locate_rejection", "parse_locate", "parse_verify",
    "pixels_to_box_values", "validate_box", "verify_prompt", "verify_rejection",
]


# --------------------------------------------------------------------------- prompts

def locate_prompt(description: str, box_format: str) -> str:
    """The canonical locate question (JSON in ``box_format``); see ``vlm_families.locate_prompt`` per family."""
    return vlm_families.locate_prompt(description, "canonical", box_format)


def verify_prompt(description: str, family: str = "canonical") -> str:
    """The verify question on a crop (``vlm_families.verify_prompt``)."""
    return vlm_families.verify_prompt(description, family)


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
    """Where the raw text comes from (an HTTP server, the simulated VLM).

    ``box_format`` is the convention the ``canonical`` family is asked for. A backend may
    also have a ``family`` attribute (``perception.vlm_families.FAMILIES``); without one it
    is ``canonical``, the JSON the client asks for.
    """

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
        monitor: optional latency recorder (``perception.latency.LatencyMonitor``): gets the
            robot-clock milliseconds from submit to answer as ``vlm_time_to_answer``.
        on_answer: optional callback given the answer once it is set (accepted, rejected or
            timed out), for recording; it decides nothing.
    """

    def __init__(self, request: RawRequest, parse, fail, stats: VlmStats, deadline: float, clock,
                 monitor=None, on_answer=None) -> None:
        self._request = request
        self._parse = parse
        self._fail = fail
        self._stats = stats
        self.deadline = deadline
        self._clock = clock
        self._monitor = monitor
        self._submitted_at = clock()
        self._answer = None
        self._on_answer = on_answer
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
            if self._monitor is not None:  # robot-clock time to answer, for monitoring only
                self._monitor.record("vlm_time_to_answer", (self._clock() - self._submitted_at) * 1e3)
            self._answer = answer
            if self._on_answer is not None:
                self._on_answer(answer)
            return answer
        if self._clock() >= self.deadline:
            self._request.cancel()
            self._stats.timeouts += 1
            self._answer = self._fail("timed out waiting for the VLM", "")
            self._stats.reject(self._answer.rejected)
            if self._on_answer is not None:
                self._on_answer(self._answer)
            return self._answer
        return None

    def cancel(self) -> None:
        """Drops the request (e.g. from a leaf's ``terminate()``)."""
        if self._answer is None and not self.cancelled:
            self._request.cancel()
            self._stats.cancelled += 1
        self.cancelled = True


class ControlledAnswer:
    """A verify answer paired with a control question about the same crop (``perception.vlm_trust``).

    ``poll()`` is ``None`` until both answers are in (they run concurrently, so this costs no
    extra latency). A "yes" to the control question turns a "yes" to the real question into a
    rejection: a model that agrees to what the crop cannot be has not looked.

    Args:
        main: the real verify question.
        control: the control question on the same crop.
        control_text: the control description (for the record).
        trust: the mission's trust record, updated when the control answer comes.
        stats: counters to update.
    """

    def __init__(self, main: PendingAnswer, control: PendingAnswer, control_text: str, trust: TrustRecord,
                 stats: VlmStats) -> None:
        self._main = main
        self._control = control
        self._control_text = control_text
        self._trust = trust
        self._stats = stats
        self.deadline = main.deadline
        self._answer = None
        self.cancelled = False

    def poll(self):
        """The real answer once both are ready (a rejection when the control caught the model)."""
        if self._answer is not None or self.cancelled:
            return self._answer
        main, control = self._main.poll(), self._control.poll()
        if main is None or control is None:
            return None
        caught = (not control.rejected) and self._trust.control_answered(control.match, self._control_text)
        if caught and main.match and not main.rejected:
            main = verify_rejection(f"untrusted: the VLM also said yes to the control question "
                                    f"{self._control_text!r}", main.text)
            self._stats.reject(main.rejected)
        self._answer = main
        return main

    def cancel(self) -> None:
        """Drops both requests."""
        self._main.cancel()
        self._control.cancel()
        self.cancelled = True


class Vlm:
    """The client leaves use: asks locate/verify questions and hands back pending answers.

    The question is asked in the backend's model family (``backend.family``; ``canonical``
    when the backend names none) and its answer is read in that family's native format.

    Args:
        backend: the raw-text backend.
        clock: the robot's clock (``robot.now``); timeouts are in its seconds.
        timeout_s: robot seconds a request may take before it counts as timed out.
        limits: box sanity limits.
        verify_padding: fraction of the box added on each side of a verify crop.
        trust: when verify questions carry a control question and when the VLM is
            distrusted (``perception.vlm_trust``); the record is :attr:`trust`.
        monitor: optional latency recorder (``perception.latency``): time to answer (robot
            clock) per question, and an HTTP backend's wall round trips.

    :attr:`observer` (None unless a recorder sets it) is called as ``observer(event, info)``
    with ``event`` ``"request"`` or ``"answer"`` and a dict (``id``, ``kind``, ``description``,
    ``stamp``; a request's ``prompt``, ``region`` and ``sent_size``; an answer's ``answer``
    object). It watches and decides nothing.

    Raises:
        ValueError: a non-positive timeout, an unknown box format or family.
    """

    def __init__(self, backend: VlmBackend, clock, timeout_s: float = 20.0,
                 limits: ValidationLimits = ValidationLimits(), verify_padding: float = 0.15,
                 trust: TrustPolicy = TrustPolicy(), monitor=None) -> None:
        if not (math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f"VLM timeout_s must be > 0, got {timeout_s!r}")
        if backend.box_format not in BOX_FORMATS:
            raise ValueError(f"unknown box format {backend.box_format!r} (known: {', '.join(BOX_FORMATS)})")
        self.family = vlm_families.check_family(getattr(backend, "family", "canonical") or "canonical")
        self.backend = backend
        self.clock = clock
        self.timeout_s = timeout_s
        self.limits = limits
        self.verify_padding = verify_padding
        self.stats = VlmStats()
        self.trust = TrustRecord(policy=trust)
        self.monitor = monitor
        self.observer = None
        self._requests = 0
        if monitor is not None and hasattr(backend, "monitor"):
            backend.monitor = monitor  # an HTTP backend times its round trips

    def locate(self, image: np.ndarray, description: str) -> PendingAnswer:
        """Asks where ``description`` is in ``image``; the answer's box is in ``image``'s pixels."""
        self.stats.calls += 1
        box_format, family, limits = self.backend.box_format, self.family, self.limits
        prompt = vlm_families.locate_prompt(description, family, box_format)
        # The size as sent matters beyond scaling: Qwen2.5-VL answers in pixels of its own resize of it.
        request, (w, h), scale = self.backend.submit("locate", prompt, image, None)
        return PendingAnswer(request,
                             lambda text: parse_locate(text, box_format, w, h, limits, scale, family=family,
                                                       description=description),
                             locate_rejection, self.stats, self.clock() + self.timeout_s, self.clock,
                             self.monitor, self._observe("locate", description, prompt, None, (w, h)))

    def verify(self, image: np.ndarray, box: Box, description: str) -> "PendingAnswer | ControlledAnswer":
        """Asks whether the (padded) crop of ``box`` in ``image`` is ``description``.

        Some verify questions carry a control question on the same crop (see
        ``perception.vlm_trust``); once the VLM is distrusted, its "yes" answers are rejections.
        """
        height, width = image.shape[:2]
        region = box.padded(self.verify_padding).clipped(width, height)
        main = self._ask_verify(image, region, description, screen=True)
        if not self.trust.wants_control():
            return main
        control_text = control_description(description, self.trust.controls)
        self.trust.controls += 1
        control = self._ask_verify(image, region, control_text, screen=False)
        return ControlledAnswer(main, control, control_text, self.trust, self.stats)

    def _ask_verify(self, image: np.ndarray, region: Box, description: str, screen: bool) -> PendingAnswer:
        self.stats.calls += 1
        prompt = verify_prompt(description, self.family)
        request, sent_size, _ = self.backend.submit("verify", prompt, image, region)
        trust = self.trust

        def parse(text: str) -> VerifyAnswer:
            answer = parse_verify(text)
            if screen and trust.distrusted and answer.match and not answer.rejected:
                return verify_rejection("untrusted: this VLM said yes to control questions", text)
            return answer

        return PendingAnswer(request, parse, verify_rejection, self.stats, self.clock() + self.timeout_s, self.clock,
                             self.monitor, self._observe("verify", description, prompt, region, sent_size))

    def _observe(self, kind: str, description: str, prompt: str, region: Optional[Box], sent_size):
        """Tells the observer (if any) of a request; returns the answer callback for it, or None."""
        observer = self.observer
        if observer is None:
            return None
        self._requests += 1
        info = {"id": self._requests, "kind": kind, "description": description}
        observer("request", {**info, "stamp": self.clock(), "prompt": prompt, "region": region,
                             "sent_size": tuple(sent_size)})
        return lambda answer: observer("answer", {**info, "stamp": self.clock(), "answer": answer})
