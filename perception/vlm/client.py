"""The vision-language model client: open-vocabulary *locate* and *verify*, asynchronous, never trusted blindly.

Why: YOLO knows fixed classes; users ask for "the red ball". A VLM can answer that, but it is
slow (seconds), sometimes wrong, sometimes talks prose instead of JSON, and sometimes sees
things that are not there. So:

* A request returns a :class:`PendingAnswer` that a leaf polls each tick; it can be cancelled
  and it times out. Nothing here blocks a tick.
* The question is asked the way the backend's model family was trained to answer it
  (``perception.vlm.families``, ``perception.vlm.prompts``), and the model's text is *input
  data*: ``perception.vlm.parse_locate`` and ``perception.vlm.parse_verify`` read the
  family's native answer, check it against a schema and turn anything else into a rejection
  with a reason, counted, never a crash and never a move.

Backends produce the model's raw text: the OpenAI-compatible HTTP client
(``perception.vlm.openai_backend``) and the simulated VLM (``sim.sim_vlm``). A backend names its
``box_format`` (the convention the ``canonical`` family is asked for, :data:`BOX_FORMATS`)
and may name a ``family`` (default ``canonical``), so the same parser runs in every test.

The client is :class:`Vlm`; the names around it live in their own modules of this package:
the backend protocols (``perception.vlm.backend``), pending answers
(``perception.vlm.pending``), answers and rejections (``perception.vlm.answers``), box
conventions (``perception.vlm.boxes``), control questions (``perception.vlm.trust``) and the
open question every verify question goes with (``perception.vlm.evidence``).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from perception.params import require_positive_finite
from perception.types import Box
from perception.vlm.answers import VerifyAnswer, describe_rejection, locate_rejection, verify_rejection
from perception.vlm.backend import VlmBackend
from perception.vlm.boxes import ValidationLimits
from perception.vlm.evidence import EvidencedAnswer
from perception.vlm.families import BOX_FORMATS, check_family
from perception.vlm.health import FAIL_AFTER, FailureCounter, VlmHealth
from perception.vlm.parse_describe import parse_describe
from perception.vlm.parse_locate import parse_locate
from perception.vlm.parse_verify import parse_verify
from perception.vlm.pending import ControlledAnswer, PendingAnswer, VlmStats
from perception.vlm.prompts import describe_prompt, locate_prompt, verify_prompt
from perception.vlm.trust import TrustPolicy, TrustRecord, control_description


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
            distrusted (``perception.vlm.trust``); the record is :attr:`trust`.
        monitor: optional latency recorder (``perception.latency``): time to answer (robot
            clock) per question, and an HTTP backend's wall round trips.
        max_consecutive_errors: failed requests in a row after which :attr:`health` says the
            run cannot go on (``perception.vlm.health``).

    :attr:`observer` (None unless a recorder sets it) is called as ``observer(event, info)``
    with ``event`` ``"request"`` or ``"answer"`` and a dict (``id``, ``kind``, ``description``,
    ``stamp``; a request's ``prompt``, ``region`` and ``sent_size``; an answer's ``answer``
    object). It watches and decides nothing.

    Raises:
        ValueError: a non-positive timeout, an unknown box format or family.
    """

    def __init__(self, backend: VlmBackend, clock, timeout_s: float = 20.0,
                 limits: ValidationLimits = ValidationLimits(), verify_padding: float = 0.15,
                 trust: TrustPolicy = TrustPolicy(), monitor=None, max_consecutive_errors: int = FAIL_AFTER) -> None:
        require_positive_finite("timeout_s", timeout_s, "VLM")
        if backend.box_format not in BOX_FORMATS:
            raise ValueError(f"unknown box format {backend.box_format!r} (known: {', '.join(BOX_FORMATS)})")
        self.family = check_family(getattr(backend, "family", "canonical") or "canonical")
        self.backend = backend
        self.clock = clock
        self.timeout_s = timeout_s
        self.limits = limits
        self.verify_padding = verify_padding
        self.stats = VlmStats(failures=FailureCounter(fail_after=max_consecutive_errors))
        self.trust = TrustRecord(policy=trust)
        self.monitor = monitor
        self.observer = None
        self._requests = 0
        if monitor is not None and hasattr(backend, "monitor"):
            backend.monitor = monitor  # an HTTP backend times its round trips

    @property
    def health(self) -> VlmHealth:
        """Failed requests this mission, how many in a row now, the first message, whether the run cannot go on."""
        return self.stats.failures.health

    def locate(self, image: np.ndarray, description: str) -> PendingAnswer:
        """Asks where ``description`` is in ``image``; the answer's box is in ``image``'s pixels."""
        self.stats.calls += 1
        box_format, family, limits = self.backend.box_format, self.family, self.limits
        prompt = locate_prompt(description, family, box_format)
        # The size as sent matters beyond scaling: Qwen2.5-VL answers in pixels of its own resize of it.
        request, (w, h), scale = self.backend.submit("locate", prompt, image, None)
        return PendingAnswer(request,
                             lambda text: parse_locate(text, box_format, w, h, limits, scale, family=family,
                                                       description=description),
                             locate_rejection, self.stats, self.clock() + self.timeout_s, self.clock,
                             self.monitor, self._observe("locate", description, prompt, None, (w, h)))

    def verify(self, image: np.ndarray, box: Box, description: str) -> "EvidencedAnswer | ControlledAnswer":
        """Asks whether the (padded) crop of ``box`` in ``image`` is ``description``.

        Every verify question goes with the open question on the same crop
        (``perception.vlm.evidence``): a "yes" counts only when what the model names there
        agrees with ``description``. Some also carry a control question (see
        ``perception.vlm.trust``); once the VLM is distrusted, its "yes" answers are rejections.
        """
        height, width = image.shape[:2]
        region = box.padded(self.verify_padding).clipped(width, height)
        main = EvidencedAnswer(self._ask_verify(image, region, description, screen=True),
                               self._ask_describe(image, region, description), description, self.stats)
        if not self.trust.wants_control():
            return main
        control_text = control_description(description, self.trust.controls)
        self.trust.controls += 1
        control = self._ask_verify(image, region, control_text, screen=False)
        return ControlledAnswer(main, control, control_text, self.trust, self.stats)

    def describe(self, image: np.ndarray, box: Box) -> PendingAnswer:
        """Asks the open question about the (padded) crop of ``box``: what is it, what colour?

        Its answer is a :class:`perception.vlm.answers.DescribeAnswer`; :meth:`verify` asks
        it beside every verify question.
        """
        height, width = image.shape[:2]
        return self._ask_describe(image, box.padded(self.verify_padding).clipped(width, height), "")

    def _ask_describe(self, image: np.ndarray, region: Box, description: str) -> PendingAnswer:
        """The open question on ``region``; ``description`` is only what it is asked for (for the record)."""
        self.stats.calls += 1
        self.stats.open_questions += 1
        prompt = describe_prompt(self.family)
        request, sent_size, _ = self.backend.submit("describe", prompt, image, region)
        return PendingAnswer(request, parse_describe, describe_rejection, self.stats, self.clock() + self.timeout_s,
                             self.clock, self.monitor, self._observe("describe", description, prompt, region,
                                                                     sent_size))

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
