"""What a VLM question comes back as: a locate, verify or open answer, or a rejection of one.

Why: leaves, the client and the parsers all hold these values; a rejection is an answer
with a reason (counted by the client), so a bad reply is never an exception.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from perception.types import Box
from perception.vlm.attributes import Attributes


@dataclass(frozen=True)
class LocateAnswer:
    """The VLM's answer to "find <description>".

    Args:
        found: the model says the object is in the image (and the box passed validation).
        box: the box in pixels of the frame the request was made on, when found.
        rejected: why the answer was rejected ("" when it was accepted).
        text: the model's raw words.
        label: what the model called the chosen box ("" when it gave no label).
    """

    found: bool
    box: Optional[Box]
    rejected: str = ""
    text: str = ""
    label: str = ""

    @property
    def ok(self) -> bool:
        return not self.rejected


@dataclass(frozen=True)
class VerifyAnswer:
    """The VLM's answer to "is this <description>?".

    Args:
        match: yes or no.
        confidence: the model's stated confidence in its answer, [0, 1] (a documented
            default when it stated none, see :func:`parse_verify`).
        reason: the model's words about why.
        rejected: why the answer was rejected ("" when it was accepted).
        text: the raw text.
        named: what the model named the object, in a few words, when asked what it is beside
            the question ("blue sports ball"; ``perception.vlm.evidence``), else "". It is the
            model's words for what it saw, whatever its verdict: what a memory keeps.
    """

    match: bool
    confidence: float
    reason: str = ""
    rejected: str = ""
    text: str = ""
    named: str = ""

    @property
    def ok(self) -> bool:
        return not self.rejected


@dataclass(frozen=True)
class DescribeAnswer:
    """The VLM's answer to the open question "what is this object?" (``perception.vlm.parse_describe``).

    Args:
        said: the colour and kind it named for the main object (empty when it named none).
        rejected: why the answer could not be read ("" when it was; a vague or hedged
            answer is read, and ``said`` shows it).
        text: the model's raw words.
    """

    said: Attributes = Attributes()
    rejected: str = ""
    text: str = ""

    @property
    def ok(self) -> bool:
        return not self.rejected


def locate_rejection(reason: str, text: str) -> LocateAnswer:
    return LocateAnswer(found=False, box=None, rejected=reason, text=text)


def verify_rejection(reason: str, text: str) -> VerifyAnswer:
    return VerifyAnswer(match=False, confidence=0.0, rejected=reason, text=text)


def describe_rejection(reason: str, text: str) -> DescribeAnswer:
    return DescribeAnswer(rejected=reason, text=text)
