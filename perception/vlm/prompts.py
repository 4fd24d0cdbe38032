"""The client's two questions as text, per model family: locate a description, verify a crop.

Why: open VLMs answer in the format they were trained on whatever the prompt asks
(``perception.vlm.families``), so each family is asked the way it was trained to answer.

Every locate prompt here starts ``"<Verb> <description> in the image"`` (Verb: Find, Locate
or Detect), except PaliGemma's, which is its task prefix ``"detect <description>"``; every
verify prompt contains ``"in this image <description>?"``. The simulated VLM reads the
description back the way a model would, from the words.
"""

from __future__ import annotations

from perception.vlm.families import BOX_FORMATS, check_family


def locate_prompt(description: str, family: str, box_format: str = "xyxy_norm") -> str:
    """The locate question for ``family``, asked the way that family was trained to answer.

    Args:
        description: what to find ("red ball").
        family: one of :data:`perception.vlm.families.FAMILIES`.
        box_format: the box convention asked for by the ``canonical`` family
            (:data:`BOX_FORMATS`); native families answer in their own.
    """
    check_family(family)
    if family == "canonical":
        return (f"Find {description} in the image. Reply with one JSON object and nothing else: "
                f'{{"found": true, "box": [a, b, c, d]}} where the box is {BOX_FORMATS[box_format]}, '
                f'or {{"found": false, "box": null}} if it is not visible.')
    if family in ("qwen2.5-vl", "qwen2-vl", "qwen3-vl"):
        return (f"Locate {description} in the image and output its bbox coordinates in JSON format: "
                f'[{{"bbox_2d": [x1, y1, x2, y2], "label": "..."}}]. If it is not in the image, output [].')
    if family == "gemini":
        return (f"Detect {description} in the image. Output a JSON list where each entry has \"box_2d\" "
                f"[ymin, xmin, ymax, xmax] normalised to 0-1000 and \"label\". Output [] if there is none.")
    return f"detect {description}"


def verify_prompt(description: str, family: str = "canonical") -> str:
    """The verify question on a crop: the canonical verify JSON for chat models.

    PaliGemma is not a chat model: it answers short text to its ``answer en`` task prefix
    (the parser reads a leading yes/no), so it gets the bare question.
    """
    check_family(family)
    if family == "paligemma":
        return f"answer en Is the main object in this image {description}?"
    return (f"Is the main object in this image {description}? Reply with one JSON object and nothing else: "
            f'{{"match": true or false, "confidence": a number from 0 to 1, "reason": "a few words"}}.')
