"""Box conventions of VLM answers and the sanity check every box passes before it is used.

Why: models write boxes on grids (0-1, 0-1000, 0-1024), in either axis order, or in pixels
of their own resize of the image (Qwen2.5-VL). Converting to pixels of the frame and
checking the result (inside the image, sane size and aspect) are pure arithmetic, shared
by the parser and by the simulated VLM that writes such boxes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional

from perception.types import Box
from perception.vlm.families import BOX_FORMATS, smart_resize


@dataclass(frozen=True)
class ValidationLimits:
    """What a sane box looks like.

    Args:
        min_side_px: a box side shorter than this is not an object.
        max_area_fraction: a box covering more of the image than this is not a localisation.
        max_aspect: width/height (or height/width) above this is not an object of interest.
        edge_tolerance: how far (as a fraction of the image) a box may stick out before it is
            rejected rather than clipped (models round coordinates).
    """

    min_side_px: float = 3.0
    max_area_fraction: float = 0.9
    max_aspect: float = 8.0
    edge_tolerance: float = 0.02


def finite_numbers(values: Any, count: int) -> Optional[list[float]]:
    """``values`` as ``count`` finite floats, or ``None`` (booleans are not numbers)."""
    if not isinstance(values, (list, tuple)) or len(values) != count:
        return None
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return None
        try:
            f = float(v)
        except OverflowError:  # a 300-digit integer
            return None
        if not math.isfinite(f):
            return None
        out.append(f)
    return out


def box_to_pixels(values: list[float], box_format: str, width: int, height: int) -> Box:
    """Converts a box in ``box_format`` over a ``width`` x ``height`` image into pixels (unchecked)."""
    a, b, c, d = values
    if box_format == "xyxy_norm":
        return Box(a * width, b * height, c * width, d * height)
    if box_format == "xyxy_1000":
        return Box(a * width / 1000.0, b * height / 1000.0, c * width / 1000.0, d * height / 1000.0)
    if box_format == "yxyx_1000":
        return Box(b * width / 1000.0, a * height / 1000.0, d * width / 1000.0, c * height / 1000.0)
    if box_format == "xyxy_pixels":
        return Box(a, b, c, d)
    raise ValueError(f"unknown box format {box_format!r} (known: {', '.join(BOX_FORMATS)})")


def pixels_to_box_values(box: Box, box_format: str, width: int, height: int) -> list[float]:
    """The inverse of :func:`box_to_pixels` (what a model would write for a pixel box)."""
    if box_format == "xyxy_norm":
        return [box.x1 / width, box.y1 / height, box.x2 / width, box.y2 / height]
    if box_format == "xyxy_1000":
        return [1000.0 * box.x1 / width, 1000.0 * box.y1 / height, 1000.0 * box.x2 / width, 1000.0 * box.y2 / height]
    if box_format == "yxyx_1000":
        return [1000.0 * box.y1 / height, 1000.0 * box.x1 / width, 1000.0 * box.y2 / height, 1000.0 * box.x2 / width]
    if box_format == "xyxy_pixels":
        return [box.x1, box.y1, box.x2, box.y2]
    raise ValueError(f"unknown box format {box_format!r} (known: {', '.join(BOX_FORMATS)})")


def qwen_resized_to_pixels(values: list[float], width: int, height: int) -> Box:
    """A Qwen2.5-VL box (absolute pixels of the smart_resize'd image) in pixels of the sent image.

    Raises:
        ValueError: a size smart_resize refuses (zero side, aspect above 200).
    """
    resized_h, resized_w = smart_resize(height, width)
    sx, sy = width / resized_w, height / resized_h
    x1, y1, x2, y2 = values
    return Box(x1 * sx, y1 * sy, x2 * sx, y2 * sy)


def pixels_to_qwen_resized(box: Box, width: int, height: int) -> list[float]:
    """The inverse of :func:`qwen_resized_to_pixels` (what Qwen2.5-VL writes for a sent-image box)."""
    resized_h, resized_w = smart_resize(height, width)
    sx, sy = resized_w / width, resized_h / height
    return [box.x1 * sx, box.y1 * sy, box.x2 * sx, box.y2 * sy]


def convert_to_pixels(values: list[float], convention: str, width: int, height: int) -> Box:
    if convention == "qwen_resized_pixels":
        return qwen_resized_to_pixels(values, width, height)
    if convention == "yxyx_1024":
        y1, x1, y2, x2 = values
        return Box(x1 / 1024.0 * width, y1 / 1024.0 * height, x2 / 1024.0 * width, y2 / 1024.0 * height)
    return box_to_pixels(values, convention, width, height)


def validate_box(box: Box, width: int, height: int, limits: ValidationLimits = ValidationLimits()
                 ) -> tuple[Optional[Box], str]:
    """Checks a pixel box against the image and the limits; returns ``(clipped box, "")`` or ``(None, reason)``."""
    if box.x2 <= box.x1 or box.y2 <= box.y1:
        return None, f"degenerate box ({box.x1:.0f}, {box.y1:.0f}, {box.x2:.0f}, {box.y2:.0f}): corners out of order"
    tol_x, tol_y = limits.edge_tolerance * width, limits.edge_tolerance * height
    if box.x1 < -tol_x or box.y1 < -tol_y or box.x2 > width + tol_x or box.y2 > height + tol_y:
        return None, (f"box ({box.x1:.0f}, {box.y1:.0f}, {box.x2:.0f}, {box.y2:.0f}) outside the "
                      f"{width}x{height} image")
    box = box.clipped(width, height)
    if box.width < limits.min_side_px or box.height < limits.min_side_px:
        return None, f"box too small ({box.width:.1f} x {box.height:.1f} px)"
    if box.area > limits.max_area_fraction * width * height:
        return None, f"box covers {100 * box.area / (width * height):.0f}% of the image"
    aspect = max(box.width / box.height, box.height / box.width)
    if aspect > limits.max_aspect:
        return None, f"implausible aspect ratio {aspect:.1f}"
    return box, ""
