"""From a user's words to the detector's fixed classes.

Why: the sequential and parallel patterns need a YOLO class to look for ("the red ball" ->
``sports ball``) while the VLM judges the rest of the description. The rule is small and
documented, so a user can predict it:

    A query maps to the first detector class (in the detector's own order) whose name, or
    one of its synonyms below, appears in the query as whole words. No match means the
    query is outside the detector's vocabulary: missions then fall back to VLM locate.
"""

from __future__ import annotations

import re
from typing import Optional, Sequence

#: Synonyms per COCO class name (classes not listed match by their own name only).
SYNONYMS: dict[str, tuple[str, ...]] = {
    "sports ball": ("ball", "football", "soccer ball", "basketball", "tennis ball", "volleyball", "baseball"),
    "bottle": ("bottle", "water bottle", "flask"),
    "cup": ("cup", "mug", "beaker"),
    "suitcase": ("suitcase", "luggage", "trolley case"),
    "person": ("person", "man", "woman", "child", "kid", "people", "human", "boy", "girl"),
    "chair": ("chair", "seat", "stool"),
    "backpack": ("backpack", "rucksack"),
    "dog": ("dog", "puppy"),
    "cat": ("cat", "kitten"),
}


def _words(text: str) -> str:
    return " " + " ".join(re.findall(r"[a-z0-9]+", text.lower())) + " "


def detector_class_for(query: str, class_names: Sequence[str]) -> Optional[str]:
    """The detector class a query refers to, or ``None`` when it names none (see the module rule).

    Args:
        query: the user's description ("the red ball").
        class_names: the detector's classes, in its order.

    Returns:
        One of ``class_names``, or ``None``.
    """
    words = _words(query)
    for cls in class_names:
        for name in (cls,) + SYNONYMS.get(cls, ()):
            if _words(name) in words:
                return cls
    return None
