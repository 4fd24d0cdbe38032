"""VLM model families: how each family is asked to locate, and in which image size it answers.

Why: open VLMs answer grounding questions in their own trained format whatever the prompt
asks for (Qwen2.5-VL a fenced JSON list of ``bbox_2d`` in pixels of its *resized* image,
Qwen2/3-VL the same key on a 0-1000 grid or ``<|box_start|>`` tokens, Gemini/Gemma
``box_2d`` as ``[y_min, x_min, y_max, x_max]`` on 0-1000, PaliGemma ``<locNNNN>`` tokens).
A robot client that only understands the format it asked for never locates anything with a
real server. So the family is a setting (auto-selected from the model name, like the box
presets), the locate question is asked the way the family was trained to answer it, and the
parser (``perception.vlm_parse``) reads that family's native answer.

Every locate prompt here starts ``"<Verb> <description> in the image"`` (Verb: Find, Locate
or Detect), except PaliGemma's, which is its task prefix ``"detect <description>"``; every
verify prompt contains ``"in this image <description>?"``. The simulated VLM reads the
description back the way a model would, from the words.

Sources (``../shared/VLM_FIGURES.md`` section 6): Qwen2.5-VL tech report (arXiv 2502.13923),
qwen-vl-utils ``smart_resize``, Qwen3-VL grounding cookbook, Vertex AI bounding-box docs,
the PaliGemma blog.
"""

from __future__ import annotations

import math

#: Families whose native answers the parser understands; ``canonical`` is the JSON shape we prompt for.
FAMILIES = ("canonical", "qwen2.5-vl", "qwen2-vl", "qwen3-vl", "gemini", "paligemma")

#: Model-name fragments -> family; first match wins (see :func:`family_for_model`).
MODEL_FAMILY_PRESETS: tuple[tuple[str, str], ...] = (
    ("paligemma", "paligemma"),
    ("gemma", "gemini"),
    ("gemini", "gemini"),
    ("qwen2.5-vl", "qwen2.5-vl"),
    ("qwen2_5_vl", "qwen2.5-vl"),
    ("qwen2.5vl", "qwen2.5-vl"),
    ("qwen3-vl", "qwen3-vl"),
    ("qwen3_vl", "qwen3-vl"),
    ("qwen2-vl", "qwen2-vl"),
    ("qwen2_vl", "qwen2-vl"),
    ("qwen-vl", "qwen2-vl"),
)

#: Box conventions the ``canonical`` family can be asked for (``xyxy_pixels``: pixels of the image sent).
BOX_FORMATS = {
    "xyxy_norm": "x1, y1, x2, y2 as fractions of the image width and height, each between 0 and 1",
    "xyxy_1000": "x1, y1, x2, y2 on a 0-1000 grid over the image width and height",
    "yxyx_1000": "y_min, x_min, y_max, x_max on a 0-1000 grid over the image height and width",
    "xyxy_pixels": "x1, y1, x2, y2 in pixels of the image",
}

#: Model-name fragments -> box convention; first match wins (see :func:`box_format_for_model`).
MODEL_BOX_PRESETS: tuple[tuple[str, str], ...] = (
    ("paligemma", "yxyx_1000"),
    ("gemma", "yxyx_1000"),
    ("qwen2.5-vl", "xyxy_pixels"),
    ("qwen2_5_vl", "xyxy_pixels"),
    ("qwen3-vl", "xyxy_1000"),
    ("qwen-vl", "xyxy_1000"),
    ("qwen2-vl", "xyxy_1000"),
    ("gpt-4", "xyxy_norm"),
    ("gpt-5", "xyxy_norm"),
    ("llava", "xyxy_norm"),
)

#: Qwen2/2.5-VL: a side is a multiple of patch 14 x merge 2.
QWEN_VL_FACTOR = 28
#: qwen-vl-utils and the checkpoints' preprocessor_config.json (4 and 16384 visual tokens).
QWEN_VL_MIN_PIXELS = 4 * 28 * 28
QWEN_VL_MAX_PIXELS = 16384 * 28 * 28
QWEN_VL_MAX_RATIO = 200.0


def family_for_model(model: str, default: str = "canonical") -> str:
    """The answer family of a served model, from its name (the documented preset table)."""
    name = model.lower()
    for fragment, family in MODEL_FAMILY_PRESETS:
        if fragment in name:
            return family
    return default


def box_format_for_model(model: str, default: str = "xyxy_norm") -> str:
    """The box convention a model family answers in, from its name (a documented preset table)."""
    name = model.lower()
    for fragment, box_format in MODEL_BOX_PRESETS:
        if fragment in name:
            return box_format
    return default


def check_family(family: str) -> str:
    """Returns ``family`` if known; raises ``ValueError`` naming the known ones otherwise."""
    if family not in FAMILIES:
        raise ValueError(f"unknown VLM family {family!r} (known: {', '.join(FAMILIES)})")
    return family


def _round_by(value: float, factor: int) -> int:
    return int(round(value / factor)) * factor


def _floor_by(value: float, factor: int) -> int:
    return int(math.floor(value / factor)) * factor


def _ceil_by(value: float, factor: int) -> int:
    return int(math.ceil(value / factor)) * factor


def smart_resize(height: int, width: int, factor: int = QWEN_VL_FACTOR, min_pixels: int = QWEN_VL_MIN_PIXELS,
                 max_pixels: int = QWEN_VL_MAX_PIXELS) -> tuple[int, int]:
    """The ``(height, width)`` Qwen2/2.5-VL's processor resizes an image to before the model sees it.

    Sides are rounded to multiples of ``factor`` and the area is kept within
    ``[min_pixels, max_pixels]`` (the rule of qwen-vl-utils ``smart_resize``). Qwen2.5-VL's
    absolute pixel boxes are in this size, not in the size of the image that was sent.

    Raises:
        ValueError: non-positive sides or an aspect ratio above 200.
    """
    if height <= 0 or width <= 0:
        raise ValueError(f"image sides must be > 0, got {height}x{width}")
    if max(height, width) / min(height, width) > QWEN_VL_MAX_RATIO:
        raise ValueError(f"aspect ratio above {QWEN_VL_MAX_RATIO:.0f}: {height}x{width}")
    h_bar = max(factor, _round_by(height, factor))
    w_bar = max(factor, _round_by(width, factor))
    if h_bar * w_bar > max_pixels:
        beta = math.sqrt((height * width) / max_pixels)
        h_bar = max(factor, _floor_by(height / beta, factor))
        w_bar = max(factor, _floor_by(width / beta, factor))
    elif h_bar * w_bar < min_pixels:
        beta = math.sqrt(min_pixels / (height * width))
        h_bar = _ceil_by(height * beta, factor)
        w_bar = _ceil_by(width * beta, factor)
    return h_bar, w_bar


def locate_prompt(description: str, family: str, box_format: str = "xyxy_norm") -> str:
    """The locate question for ``family``, asked the way that family was trained to answer.

    Args:
        description: what to find ("red ball").
        family: one of :data:`FAMILIES`.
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
