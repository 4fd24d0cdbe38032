"""How the VLM has fared this mission: failed requests counted, a streak said once, a dead server named.

Why: a VLM server that fails every request (an HTTP error, a reply that is no chat
completion, a refused or cut connection, no answer in time) used to leave the run silent:
each failure became one more rejected answer, like a malformed one, and the mission searched
its whole budget without ever saying the server was down. A failure is not an answer: the
server said nothing about the picture. Every request of the client ends in
:class:`perception.vlm.pending.PendingAnswer`, the one place that can tell the two apart, and
it reports each end here:

* a failure (:class:`perception.vlm.backend.VlmUnavailable` from the backend, or the robot-clock
  deadline passed) is counted, and the first message is kept (one line, at most
  :data:`MAX_MESSAGE_CHARS` characters: an error body can be anything);
* an answer from the model, however malformed or negative, ends the streak;
* a request cancelled by its leaf is neither.

:data:`WARN_AFTER` failures in a row are logged once (``logging``, logger ``perception.vlm``;
the command line shows it as a ``treehound: warning:`` line), not once per request; at
:data:`FAIL_AFTER` in a row :attr:`VlmHealth.failed` is set, and the driver ends the run as
an *error*, as it does for a detector that raises on 5 frames in a row: a robot whose VLM is
down cannot verify anything, so it says why at once instead of searching out its budget.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Optional

from perception.params import require_count

#: Failures in a row that are said once, as a warning.
WARN_AFTER = 3
#: Failures in a row after which the run cannot go on (as a detector's 5 frames in a row).
FAIL_AFTER = 5
#: Characters of a failure's message kept at most.
MAX_MESSAGE_CHARS = 200

log = logging.getLogger("perception.vlm")


def one_line(message: str, limit: int = MAX_MESSAGE_CHARS) -> str:
    """``message`` as one printable line of at most ``limit`` characters (``...`` where cut)."""
    text = " ".join("".join(c if c.isprintable() else " " for c in str(message)).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


@dataclass(frozen=True)
class VlmHealth:
    """How the VLM has fared this mission: what a driver needs to end a run it cannot go on with.

    Attributes:
        errors: requests that failed (no answer from the model).
        consecutive: of those, how many in a row up to now.
        first_error: the first failure's message, one line (None: none yet).
        failed: the VLM failed on too many requests in a row: the run cannot go on.
        streaks: how many times failures reached :data:`WARN_AFTER` in a row (each said once).
    """

    errors: int = 0
    consecutive: int = 0
    first_error: Optional[str] = None
    failed: bool = False
    streaks: int = 0


class FailureCounter:
    """Counts the client's failed requests and says each streak once (see the module docstring).

    Args:
        warn_after: failures in a row that are logged as one warning (>= 1).
        fail_after: failures in a row after which :attr:`health` says the run cannot go on (>= 1).
    """

    def __init__(self, warn_after: int = WARN_AFTER, fail_after: int = FAIL_AFTER) -> None:
        self.warn_after = require_count("warn_after", warn_after, 1, "VLM")
        self.fail_after = require_count("fail_after", fail_after, 1, "VLM")
        self.errors = 0
        self.consecutive = 0
        self.first_error: Optional[str] = None
        self.streaks = 0

    def failed(self, message: str) -> None:
        """One request ended without an answer from the model, for ``message``."""
        message = one_line(message)
        self.errors += 1
        self.consecutive += 1
        if self.first_error is None:
            self.first_error = message
        if self.consecutive == self.warn_after:
            self.streaks += 1
            log.warning("the VLM failed on %d requests in a row (latest: %s)", self.consecutive, message)

    def answered(self) -> None:
        """One request got an answer from the model (accepted or not): the streak is over."""
        self.consecutive = 0

    @property
    def health(self) -> VlmHealth:
        """The counts now, as a frozen :class:`VlmHealth`."""
        return VlmHealth(self.errors, self.consecutive, self.first_error, self.consecutive >= self.fail_after,
                         self.streaks)

    def __repr__(self) -> str:
        return (f"FailureCounter(errors={self.errors}, consecutive={self.consecutive}, "
                f"first_error={self.first_error!r})")
