"""The simulated VLM: answers from what is in the frame it is given (SIMULATION, not a model).

Why: missions that use a VLM must be testable deterministically, including the VLM's
failure modes. This backend behaves like a 7-30B VLM behind a server:

* It only knows what the frame shows: the segmentation render tells which object each pixel
  belongs to, and the colour it reports is *measured* from that object's rendered pixels
  (shading and lighting included), so an object out of view or hidden is not found.
* It understands descriptions made of a colour word and a noun ("the red ball", "a crimson
  sphere", "blue bottle") through small synonym tables; anything else matches nothing.
* Its answer becomes ready after a latency in SIM seconds (default 3 s +- 1 s; ``math.inf``
  never answers), and a seeded fraction of answers are misses, wrong answers, hallucinated
  boxes (where nothing is) or malformed text (prose, truncated JSON, a box outside the image).
* It answers in the same JSON text a real VLM is asked for, through the same parser.
"""

from __future__ import annotations

import colorsys
import json
import math
import re
from typing import Optional

import numpy as np

from perception.types import Box
from perception.vlm import pixels_to_box_values
from sim.robot import SimRobot
from sim.truth_detector import object_geoms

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


class _SimRequest:
    def __init__(self, robot: SimRobot, ready_at: float, text: str) -> None:
        self._robot = robot
        self.ready_at = ready_at
        self._text = text
        self.cancelled = False

    def done(self) -> bool:
        return not self.cancelled and self._robot.now() >= self.ready_at

    def text(self) -> str:
        return self._text

    def cancel(self) -> None:
        self.cancelled = True


class SimulatedVlm:
    """A VLM backend for :class:`perception.vlm.Vlm`, over a :class:`SimRobot` (SIMULATION).

    Args:
        robot: the robot whose current frame the questions are about.
        seed: seeds latency jitter and every failure.
        latency_s: mean answer latency in robot seconds (``math.inf``: never answers).
        latency_jitter_s: latency spread (uniform +-).
        miss_rate: locate says "not found" although the object is visible.
        wrong_rate: locate points at another object / verify gives the wrong verdict.
        hallucination_rate: locate returns a box where no object is.
        malformed_rate: the reply is prose, truncated JSON or a box outside the image.
        box_format: the convention it answers boxes in.
        min_pixels: visible pixels an object needs to be "seen".
    """

    def __init__(self, robot: SimRobot, seed: int = 0, latency_s: float = 3.0, latency_jitter_s: float = 1.0,
                 miss_rate: float = 0.03, wrong_rate: float = 0.03, hallucination_rate: float = 0.03,
                 malformed_rate: float = 0.03, box_format: str = "xyxy_norm", min_pixels: int = 25) -> None:
        for name, rate in (("miss_rate", miss_rate), ("wrong_rate", wrong_rate),
                           ("hallucination_rate", hallucination_rate), ("malformed_rate", malformed_rate)):
            if not 0.0 <= rate <= 1.0:
                raise ValueError(f"SimulatedVlm {name} must be in [0, 1], got {rate!r}")
        if not latency_s > 0 or math.isnan(latency_s):
            raise ValueError(f"SimulatedVlm latency_s must be > 0, got {latency_s!r}")
        self.robot = robot
        self.rng = np.random.default_rng(seed)
        self.latency_s = latency_s
        self.latency_jitter_s = latency_jitter_s
        self.miss_rate, self.wrong_rate = miss_rate, wrong_rate
        self.hallucination_rate, self.malformed_rate = hallucination_rate, malformed_rate
        self.box_format = box_format
        self.min_pixels = min_pixels
        self._geom_to_object = object_geoms(robot.geom_names)
        self._class_of = {o.name: o.cls for o in robot.scenario.objects}
        self.requests = 0

    # ------------------------------------------------------------------ what is in view

    def _visible(self, image: np.ndarray, region: Optional[Box]) -> dict[str, tuple[int, Box, str]]:
        """``{object: (pixels, box, measured colour)}`` of what the frame (or region) shows."""
        segmentation = self.robot.segmentation(self.robot.observe())
        if segmentation.shape != image.shape[:2]:
            raise ValueError("the simulated VLM answers about the robot's current frame only")
        if region is not None:
            x1, y1 = int(math.floor(region.x1)), int(math.floor(region.y1))
            x2, y2 = int(math.ceil(region.x2)), int(math.ceil(region.y2))
            window = np.full_like(segmentation, -1)
            window[y1:y2, x1:x2] = segmentation[y1:y2, x1:x2]
            segmentation = window
        seen = {}
        for name in sorted(set(self._geom_to_object.values())):
            ids = [g for g, n in self._geom_to_object.items() if n == name]
            mask = np.isin(segmentation, ids)
            count = int(mask.sum())
            if count < self.min_pixels:
                continue
            rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
            box = Box(float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1))
            seen[name] = (count, box, color_name(surface_color(image[mask])))
        return seen

    def _matches(self, description: str, name: str, colour: str) -> bool:
        want_colour, want_class, understood = describe_terms(description)
        if not understood or self._class_of.get(name) != want_class:
            return False
        return want_colour is None or want_colour == colour

    # ------------------------------------------------------------------ answers as text

    def _box_text(self, box: Box, width: int, height: int) -> list:
        values = pixels_to_box_values(box, self.box_format, width, height)
        if self.box_format == "xyxy_norm":
            return [round(v, 3) for v in values]
        return [int(round(v)) for v in values]

    def _malformed(self, kind: str, width: int, height: int, pick: float) -> str:
        if pick < 0.35:
            return ("I can see the object you mean near the middle of the picture." if kind == "locate"
                    else "Yes, that looks like it to me.")
        if pick < 0.7:
            return '{"found": true, "box": [0.41, 0.3' if kind == "locate" else '{"match": true, "confid'
        if kind == "locate":
            outside = Box(width * 1.2, height * 0.2, width * 1.5, height * 0.5)
            return json.dumps({"found": True, "box": self._box_text(outside, width, height)})
        return json.dumps({"match": "maybe", "confidence": 2.5})

    def _answer_locate(self, description: str, image: np.ndarray, draws: np.ndarray) -> str:
        height, width = image.shape[:2]
        miss, wrong, halluc, malformed, pick, conf = draws[:6]
        if malformed < self.malformed_rate:
            return self._malformed("locate", width, height, pick)
        if halluc < self.hallucination_rate:
            # A confident box over floor or wall where no object is.
            w, h = width * (0.08 + 0.1 * pick), height * (0.08 + 0.1 * conf)
            x, y = (width - w) * draws[6], height * 0.5 + (height * 0.5 - h) * draws[7]
            return json.dumps({"found": True, "box": self._box_text(Box(x, y, x + w, y + h), width, height)})
        seen = self._visible(image, None)
        matching = sorted((n for n, (_, _, c) in seen.items() if self._matches(description, n, c)),
                          key=lambda n: -seen[n][0])
        if wrong < self.wrong_rate:
            others = sorted(n for n in seen if n not in matching)
            if others:
                matching = [others[int(pick * len(others)) % len(others)]]
        if not matching or miss < self.miss_rate:
            return json.dumps({"found": False, "box": None})
        box = seen[matching[0]][1]
        return json.dumps({"found": True, "box": self._box_text(box, width, height)})

    def _answer_verify(self, description: str, image: np.ndarray, region: Box, draws: np.ndarray) -> str:
        _, wrong, _, malformed, pick, conf = draws[:6]
        height, width = image.shape[:2]
        if malformed < self.malformed_rate:
            return self._malformed("verify", width, height, pick)
        seen = self._visible(image, region)
        if not seen:
            match, words = False, "I do not see a clear object in this crop."
        else:
            name = max(seen, key=lambda n: (seen[n][0], n))
            _, _, colour = seen[name]
            noun = self._class_of[name]
            match = self._matches(description, name, colour)
            words = f"This is a {colour} {noun}."
        if wrong < self.wrong_rate:
            match = not match
        answer = {"match": match, "confidence": round(0.75 + 0.22 * conf, 2), "reason": words}
        text = json.dumps(answer)
        return f"```json\n{text}\n```" if pick > 0.8 else text

    def submit(self, kind: str, prompt: str, image: np.ndarray, region: Optional[Box]):
        """Answers now from the current frame; the answer is released after the latency."""
        self.requests += 1
        # A fixed number of draws per request keeps later answers independent of this one's path.
        draws = self.rng.random(9)
        if kind == "locate":
            match = re.search(r"Find (.*) in the image\.", prompt)
            description = match.group(1) if match else ""
            text = self._answer_locate(description, image, draws)
        elif kind == "verify":
            match = re.search(r"in this image (.*)\? Reply", prompt)
            description = match.group(1) if match else ""
            if region is None:
                raise ValueError("verify needs a region")
            text = self._answer_verify(description, image, region, draws)
        else:
            raise ValueError(f"unknown question kind {kind!r}")
        latency = self.latency_s + self.latency_jitter_s * (2.0 * draws[8] - 1.0)
        ready_at = self.robot.now() + max(0.1, latency) if math.isfinite(self.latency_s) else math.inf
        height, width = image.shape[:2]
        return _SimRequest(self.robot, ready_at, text), (width, height), 1.0
