"""What the simulated VLM understands and measures (SIMULATION, not a model).

Why: the simulated model answers descriptions made of a colour word and a noun through
small synonym tables, names the colour it *measures* from an object's rendered pixels, and
reads the description back out of a prompt's words, as a real model would.
"""

from __future__ import annotations

import colorsys
import re
from typing import Optional

import numpy as np

#: Colour words the simulated VLM understands, mapped to the basic colour it measures.
COLOR_WORDS = {
    "red": "red", "crimson": "red", "scarlet": "red", "maroon": "red",
    "orange": "orange", "amber": "orange",
    "yellow": "yellow", "golden": "yellow", "gold": "yellow",
    "green": "green", "lime": "green", "emerald": "green", "olive": "green",
    "blue": "blue", "navy": "blue", "azure": "blue", "cyan": "blue", "teal": "blue",
    "purple": "purple", "violet": "purple", "magenta": "purple", "pink": "purple",
    "white": "white", "black": "black", "grey": "grey", "gray": "grey", "silver": "grey",
    "brown": "brown", "tan": "brown",
}

#: Nouns the simulated VLM understands, mapped to the simulator's object classes.
NOUN_WORDS = {
    "ball": "sports ball", "sphere": "sports ball", "football": "sports ball", "soccer": "sports ball",
    "orb": "sports ball", "globe": "sports ball",
    "bottle": "bottle", "flask": "bottle",
    "cup": "cup", "mug": "cup",
    "suitcase": "suitcase", "luggage": "suitcase", "case": "suitcase", "bag": "suitcase",
    # Kinds no detector knows: only a VLM can name them.
    "extinguisher": "fire extinguisher", "cone": "traffic cone", "pylon": "traffic cone",
}


def describe_terms(description: str) -> tuple[Optional[str], Optional[str], bool]:
    """``(colour, class, understood)`` of a description; ``understood`` is False when it names
    no known noun (the simulated VLM then matches nothing)."""
    words = re.findall(r"[a-z]+", description.lower())
    colour = next((COLOR_WORDS[w] for w in words if w in COLOR_WORDS), None)
    cls = next((NOUN_WORDS[w] for w in words if w in NOUN_WORDS), None)
    return colour, cls, cls is not None


def surface_color(pixels: np.ndarray) -> np.ndarray:
    """The colour an observer would name for an object's pixels: the mean of its brightest
    third (the lit side shows the surface colour; the shaded side only darkens it)."""
    pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 3)
    value = pixels.max(axis=1)
    cut = np.quantile(value, 2.0 / 3.0)
    return pixels[value >= cut].mean(axis=0)


def color_name(rgb: np.ndarray) -> str:
    """The basic colour name of an RGB (0-255), by hue, saturation and value."""
    r, g, b = (float(c) / 255.0 for c in rgb)
    h, s, v = colorsys.rgb_to_hsv(r, g, b)
    hue = h * 360.0
    if v < 0.18:
        return "black"
    if s < 0.22:
        return "white" if v > 0.6 else "grey"
    if hue < 15 or hue >= 340:
        return "red" if v > 0.35 or s > 0.6 else "brown"
    if hue < 40:
        return "orange" if v > 0.55 else "brown"
    if hue < 70:
        return "yellow"
    if hue < 165:
        return "green"
    if hue < 255:
        return "blue"
    return "purple"


_LOCATE_DESCRIPTION = re.compile(r"^\s*(?:find|locate|detect)\s+(.*?)(?:\s+in the image\b|\s*$)", re.I | re.S)
_VERIFY_DESCRIPTION = re.compile(r"in this image\s+(.*?)\?", re.I | re.S)


def prompt_description(kind: str, prompt: str) -> str:
    """What a prompt asks about, read back from its words as a model would: every family's
    locate prompt starts "<Find|Locate|Detect> <description> in the image" (PaliGemma's is
    "detect <description>"); verify prompts hold "in this image <description>?"."""
    match = (_LOCATE_DESCRIPTION if kind == "locate" else _VERIFY_DESCRIPTION).search(prompt)
    return match.group(1).strip() if match else ""
