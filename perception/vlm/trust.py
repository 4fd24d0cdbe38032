"""Control questions: catch a VLM that agrees to everything before it ends a mission.

Why: a verify answer is the last word before a mission declares success. A server that
answers "yes" to every question (a broken deployment, a prompt-injected proxy, a model with
a strong yes-bias) would make the robot stop at the first candidate it is shown: the blue
ball when asked for the red one. The cheapest defence is a question whose answer is known:
beside a verify question, ask about the *same crop* whether it is something it cannot be
("a giraffe"). It runs concurrently with the real question, so it costs one more request
but no more latency.

The policy (documented in the README):

* The first verify of a mission carries a control question, then every ``control_every``-th,
  and, once a model has said "yes" to a control, every verify until the end of the mission.
* A verify answered together with a "yes" to its control question is rejected (the answer
  cannot be trusted).
* After ``distrust_after`` "yes" answers to control questions the VLM is *distrusted* for
  the rest of the mission: every "yes" it gives to a verify question is rejected, so it can
  never confirm a target; the summary says so. Two, not one, so that a single odd answer of
  an otherwise sound model costs a retry rather than the mission.
* A control answer that is unusable (malformed, timed out) says nothing about trust.

Control descriptions are things a ground robot's crop of a household object cannot show,
and that share no word with the description asked about.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from perception.params import require_count

#: Things a crop of a household object cannot be (rotated through; words never shared with the query).
CONTROL_DESCRIPTIONS = (
    "a giraffe",
    "a sailing boat",
    "a birthday cake",
    "a fire engine",
    "a grand piano",
    "an elephant",
)


@dataclass(frozen=True)
class TrustPolicy:
    """How often verify questions carry a control question, and when a VLM is distrusted.

    Args:
        enabled: ask control questions at all.
        control_every: after the first verify, every n-th verify carries a control question.
        distrust_after: "yes" answers to control questions after which the VLM is distrusted.
    """

    enabled: bool = True
    control_every: int = 4
    distrust_after: int = 2

    def __post_init__(self) -> None:
        require_count("control_every", self.control_every, 1)
        require_count("distrust_after", self.distrust_after, 1)


def _words(text: str) -> set[str]:
    return set(re.findall(r"[a-z]+", text.lower())) - {"a", "an", "the"}


def control_description(description: str, index: int) -> str:
    """The ``index``-th control description that shares no word with ``description``."""
    usable = [c for c in CONTROL_DESCRIPTIONS if not (_words(c) & _words(description))]
    return usable[index % len(usable)]


@dataclass
class TrustRecord:
    """What the control questions found out during one mission.

    Attributes:
        verifies: verify questions asked so far.
        controls: control questions asked.
        control_yes: "yes" answers to control questions.
        distrusted: the VLM is no longer believed when it says "yes".
        notes: what happened, for the summary.
    """

    policy: TrustPolicy = field(default_factory=TrustPolicy)
    verifies: int = 0
    controls: int = 0
    control_yes: int = 0
    distrusted: bool = False
    notes: list[str] = field(default_factory=list)

    def wants_control(self) -> bool:
        """Whether the next verify should carry a control question (counts the verify)."""
        index = self.verifies
        self.verifies += 1
        if not self.policy.enabled:
            return False
        return index == 0 or self.control_yes > 0 or index % self.policy.control_every == 0

    def control_answered(self, match: bool, description: str) -> bool:
        """Folds in a usable control answer; returns True when it was a (wrong) "yes"."""
        if not match:
            return False
        self.control_yes += 1
        if len(self.notes) < 20:
            self.notes.append(f"said yes to the control question {description!r}")
        if self.control_yes >= self.policy.distrust_after and not self.distrusted:
            self.distrusted = True
            self.notes.append(f"distrusted after {self.control_yes} yes answers to control questions")
        return True
