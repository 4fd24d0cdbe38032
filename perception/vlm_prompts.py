"""The client's two questions as text: locate a description, verify a crop.

Why: each model family is asked the way it was trained to answer
(``perception.vlm_families``); these are the names the client and the tests use.
"""

from __future__ import annotations

from perception import vlm_families


def locate_prompt(description: str, box_format: str) -> str:
    """The canonical locate question (JSON in ``box_format``); see ``vlm_families.locate_prompt`` per family."""
    return vlm_families.locate_prompt(description, "canonical", box_format)


def verify_prompt(description: str, family: str = "canonical") -> str:
    """The verify question on a crop (``vlm_families.verify_prompt``)."""
    return vlm_families.verify_prompt(description, family)
