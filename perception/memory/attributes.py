"""Which remembered descriptions may answer a query at all: kind, colour and size must agree.

Why: sentence embeddings weigh an object's kind far above its attributes. With only "red
ball" remembered, all-MiniLM-L6-v2 gives "blue ball" 0.76, "purple ball" 0.73 and even
"green cup" 0.45, all above its 0.4 threshold, so a mission for the blue ball drove to the
red one first. Similarity alone cannot tell "a different colour" from "a different
wording"; the words can. So before similarity counts, the two descriptions are read by
``perception.vocabulary.described_attributes`` and must agree:

* **Kind**: when both heads name a kind, it is the same kind ("ball", "sphere", "football"
  and "sports ball" are one kind; "cup" and "mug" another).
* **Colour**: when both heads name colours, every colour the query names is one the record
  names ("crimson" is red; "red" recalls "red and white ball", "red and white ball" does
  not recall "red ball").
* **Size**: the same rule for small / medium / large.
* Colours and sizes named after the head ("the person in the *blue* shirt") are compared
  with the other description's words after its head, by the same rule.

An attribute only one of them names does not refuse: "ball" recalls "red ball", and "blue
ball" recalls a record that was stored as just "ball" (the memory does not know that
ball's colour; the mission goes there and its verify step looks). Then the embedder's
similarity ranks what is left, with either embedder (the sentence model or the lexical
fallback), since the rule reads words, not vectors.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from perception.vocabulary import DescribedAttributes, described_attributes


def _named_apart(query: frozenset[str], record: frozenset[str]) -> bool:
    """True when both name some and the query names one the record does not."""
    return bool(query) and bool(record) and not query <= record


def attribute_conflict(record: str, query: str) -> str:
    """Why a remembered description cannot answer a query, or ``""`` when their attributes agree.

    Args:
        record: the stored description ("red ball").
        query: the words asked for ("blue ball").

    Returns:
        ``""``, or e.g. ``"colour: blue asked, red remembered"``.
    """
    r: DescribedAttributes = described_attributes(record)
    q: DescribedAttributes = described_attributes(query)
    if r.kind is not None and q.kind is not None and r.kind != q.kind:
        return f"kind: {q.kind} asked, {r.kind} remembered"
    for what, asked, kept in (("colour", q.colours, r.colours), ("size", q.sizes, r.sizes),
                              ("colour", q.other_colours, r.other_colours), ("size", q.other_sizes, r.other_sizes)):
        if _named_apart(asked, kept):
            return f"{what}: {', '.join(sorted(asked))} asked, {', '.join(sorted(kept))} remembered"
    return ""


def agreeing(query: str, records: Sequence[str]) -> np.ndarray:
    """One bool per remembered description: True where its attributes agree with ``query``."""
    return np.fromiter((not attribute_conflict(text, query) for text in records), dtype=bool, count=len(records))
