"""The client's questions as text, per model family: locate a description, verify a crop, describe a crop.

Why: open VLMs answer in the format they were trained on whatever the prompt asks
(``perception.vlm.families``), so each family is asked the way it was trained to answer.

Every locate prompt here starts ``"<Verb> <description> in the image"`` (Verb: Find, Locate
or Detect), except PaliGemma's, which is its task prefix ``"detect <description>"``; every
verify prompt contains ``"in this image <description>?"``. The simulated VLM reads the
description back the way a model would, from the words. The open question
(:func:`describe_prompt`) names no description at all: it is the evidence a model that
agrees with whatever it is asked cannot fake (``perception.vlm.evidence``).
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


#: The open question's JSON answer, as the prompt shows it: no colour or kind word in it.
DESCRIBE_TEMPLATE = '{"object": "what kind of thing it is, in a word or two", "colour": "its main colour, in one word"}'


def describe_prompt(family: str = "canonical") -> str:
    """The open question on a crop: what the main object is and its colour.

    It names no colour and no kind, so a model that agrees with whatever it is asked has
    nothing to agree with. PaliGemma, not a chat model, gets its captioning task prefix
    (a short caption names the object and its colour: "a blue ball on the floor").
    """
    check_family(family)
    if family == "paligemma":
        return "caption en"
    return (f"What is the main object in this image, and what colour is it? Reply with one JSON object and "
            f'nothing else: {DESCRIBE_TEMPLATE}. If you cannot tell, write "unknown".')
