"""What one VLM answer to "is this <description>?" counts as: yes, no, or unusable.

Why a type: a leaf that decides on the wording of a message ("fails if it starts with
'no '") breaks the day someone rephrases the message. The judgement of an answer is a small
pure rule, kept here beside the other perception types, and leaves decide on its enum.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Protocol


class Judgement(enum.Enum):
    """What a verify answer counts as."""

    YES = "yes"            #: a usable "it is the described object"
    NO = "no"              #: a usable "it is not"
    UNUSABLE = "unusable"  #: rejected by the parser or the trust checks, or a "yes" too unsure to count


class VerifyReply(Protocol):
    """The fields of a parsed verify answer the judgement reads (``perception.vlm.answers.VerifyAnswer``)."""

    match: bool
    confidence: float
    reason: str
    rejected: str


@dataclass(frozen=True)
class AnswerVerdict:
    """One verify answer, judged.

    Args:
        judgement: yes, no or unusable.
        confidence: the model's confidence in its answer.
        reason: the model's words (for YES and NO) or why the answer is unusable.
    """

    judgement: Judgement
    confidence: float
    reason: str

    @property
    def usable(self) -> bool:
        return self.judgement is not Judgement.UNUSABLE

    @property
    def match(self) -> bool:
        """True for YES (only meaningful when usable)."""
        return self.judgement is Judgement.YES


def judge_verify_answer(answer: VerifyReply, min_confidence: float) -> AnswerVerdict:
    """Judges a parsed verify answer.

    A rejected answer is unusable; so is a "yes" below ``min_confidence`` (an unsure yes must
    not count towards a confirmation). A "no" counts at any confidence: rejections need
    several distinct viewpoints anyway.

    Args:
        answer: the parsed answer.
        min_confidence: a "yes" below this is unusable.

    Returns:
        The verdict; ``reason`` says why when it is unusable.
    """
    if answer.rejected:
        return AnswerVerdict(Judgement.UNUSABLE, answer.confidence, answer.rejected)
    if answer.match and answer.confidence < min_confidence:
        return AnswerVerdict(Judgement.UNUSABLE, answer.confidence, f"low confidence {answer.confidence:.2f}")
    return AnswerVerdict(Judgement.YES if answer.match else Judgement.NO, answer.confidence, answer.reason)
