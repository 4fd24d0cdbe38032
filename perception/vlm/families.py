"""VLM model families: which family a served model is, its box conventions, the image size it answers in.

Why: open VLMs answer grounding questions in their own trained format whatever the prompt
asks for (Qwen2.5-VL a fenced JSON list of ``bbox_2d`` in pixels of its *resized* image,
Qwen2/3-VL the same key on a 0-1000 grid or ``<|box_start|>`` tokens, Gemini/Gemma
``box_2d`` as ``[y_min, x_min, y_max, x_max]`` on 0-1000, PaliGemma ``<locNNNN>`` tokens).
A robot client that only understands the format it asked for never locates anything with a
real server. So the family is a setting (auto-selected from the model name, like the box
presets), the locate question is asked the way the family was trained to answer it
(``perception.vlm.prompts``), and the parser (``perception.vlm.parse_locate``) reads that
family's native answer.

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
