"""Answers in flight: what a leaf polls each tick until the VLM's reply is parsed, or times out.

Why: a VLM takes seconds and a tick must not wait. A pending answer is polled, cancelled
from ``terminate()``, and times out on the robot's clock; a controlled answer pairs a
verify question with a control question on the same crop (``perception.vlm.trust``). Every
request ends here, so this is where one that got no answer is told from one that did, and
counted (``perception.vlm.health``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from perception.vlm.answers import verify_rejection
from perception.vlm.backend import RawRequest, VlmUnavailable
from perception.vlm.health import FailureCounter
from perception.vlm.trust import TrustRecord


@dataclass
class VlmStats:
    """Counters a mission reports.

    ``failures`` counts the requests that got no answer (unavailable or timed out) and how
    many in a row (``perception.vlm.health``). ``open_questions`` counts the open questions
    asked beside verify questions (``perception.vlm.evidence``); ``open_disagreed`` the "yes"
    answers they turned into "no", ``open_unsure`` those they left unusable.
    ``self_contradicted`` counts the verify answers whose own reason contradicted their verdict
    (``perception.vlm.reasons``), left unusable.
    """

    calls: int = 0
    rejections: int = 0
    unavailable: int = 0
    timeouts: int = 0
    cancelled: int = 0
    open_questions: int = 0
    open_disagreed: int = 0
    open_unsure: int = 0
    self_contradicted: int = 0
    reasons: list[str] = field(default_factory=list)
    failures: FailureCounter = field(default_factory=FailureCounter)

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
                self._stats.failures.failed(answer.rejected)
            else:  # the model answered, however badly: not a failure of the server
                self._stats.failures.answered()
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
            self._stats.failures.failed(f"{self._answer.rejected} "
                                        f"({self.deadline - self._submitted_at:.0f} s of robot time)")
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


class PairedAnswer:
    """Two concurrent requests about one crop whose answers make one: the base of the pairs below.

    ``poll()`` is ``None`` until both answers are in (they run concurrently, so the pair costs
    no latency beyond the slower of the two); then :meth:`combine` makes the one answer, once.
    ``cancel()`` drops both.

    Args:
        main: the verify question, whose deadline the pair keeps.
        other: the request asked beside it.
    """

    def __init__(self, main: PendingAnswer, other: PendingAnswer) -> None:
        self._main = main
        self._other = other
        self.deadline = main.deadline
        self._answer = None
        self.cancelled = False

    def combine(self, main, other):
        """The answer the pair stands for, from both answers (called once)."""
        raise NotImplementedError

    def poll(self):
        """The combined answer once both are ready, ``None`` while waiting."""
        if self._answer is not None or self.cancelled:
            return self._answer
        main, other = self._main.poll(), self._other.poll()
        if main is None or other is None:
            return None
        self._answer = self.combine(main, other)
        return self._answer

    def cancel(self) -> None:
        """Drops both requests."""
        self._main.cancel()
        self._other.cancel()
        self.cancelled = True


class ControlledAnswer(PairedAnswer):
    """A verify answer paired with a control question about the same crop (``perception.vlm.trust``).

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
        super().__init__(main, control)
        self._control_text = control_text
        self._trust = trust
        self._stats = stats

    def combine(self, main, control):
        """The real answer (a rejection when the control caught the model)."""
        caught = (not control.rejected) and self._trust.control_answered(control.match, self._control_text)
        if caught and main.match and not main.rejected:
            main = verify_rejection(f"untrusted: the VLM also said yes to the control question "
                                    f"{self._control_text!r}", main.text)
            self._stats.reject(main.rejected)
        return main
