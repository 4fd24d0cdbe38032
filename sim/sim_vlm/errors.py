"""How the simulated VLM gets things wrong: confusions that follow what is seen (SIMULATION).

Why: mission logic tuned against an oracle fails on a real model. A realistic model confuses
colours with their hue neighbours and classes with look-alikes, more often far and small,
and draws loose or offset boxes, now and then around two touching objects. Every draw comes
from a hash of the seed, the question and the coarse viewpoint, so the same view gets the
same (possibly wrong) answer. Rates and their sources: :mod:`sim.sim_vlm`.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np

from perception.types import Box
from sim.sim_vlm.vocabulary import describe_terms

#: Colours a model confuses with each other (hue neighbours, and the greys).
COLOUR_NEIGHBOURS = {
    "red": ("orange", "purple"), "orange": ("red", "yellow"), "yellow": ("orange", "green"),
    "green": ("yellow", "blue"), "blue": ("purple", "green"), "purple": ("blue", "red"),
    "white": ("grey",), "grey": ("white", "black"), "black": ("grey",), "brown": ("orange", "red"),
}

#: Classes a model takes for each other when the object is far and small.
CLASS_LOOKALIKES = {
    "sports ball": ("cup",), "cup": ("sports ball", "bottle"), "bottle": ("cup",), "suitcase": ("cup",),
    "fire extinguisher": ("bottle",), "traffic cone": ("bottle",),
}


def stable_seed(*parts) -> int:
    """A 64-bit seed from a tuple of plain values, the same in every process (unlike ``hash``)."""
    digest = hashlib.blake2b(repr(parts).encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little")


def ramp(value: float, start: float, end: float) -> float:
    """0 at ``start``, 1 at ``end``, linear between (either order)."""
    if start == end:
        return float(value >= end)
    return float(min(1.0, max(0.0, (value - start) / (end - start))))


def difficulty(distance_m: float, side_px: float) -> float:
    """How hard an object is to judge, 0 (near, large) to 1 (far, small): grows with distance
    beyond 1.5 m and as its apparent side shrinks below 24 px."""
    return 0.5 * ramp(distance_m, 1.5, 7.0) + 0.5 * ramp(side_px, 24.0, 6.0)


class Seen:
    """One visible object in a frame (or crop), as the simulated VLM sees it.

    ``bucket`` is its coarse viewpoint (range bin, angle round it, place in the image, visible
    size): what the answer's draws are hashed from; ``distance_m`` is the exact range.
    """

    def __init__(self, name: str, cls: str, pixels: int, box: Box, colour: str, bucket: tuple,
                 distance_m: float) -> None:
        self.name, self.cls, self.pixels, self.box, self.colour = name, cls, pixels, box, colour
        self.bucket, self.distance_m = bucket, distance_m

    @property
    def side(self) -> float:
        return math.sqrt(self.pixels)


def perceive(seed: int, wrong_rate: float, thing: Seen, question: tuple) -> tuple[str, str, np.random.Generator]:
    """``(perceived colour, perceived class, the object's own generator)`` for one object
    seen from its viewpoint bucket: the same bucket and question give the same result."""
    rng = np.random.default_rng(stable_seed(seed, question, thing.name, thing.bucket))
    hard = difficulty(thing.distance_m, thing.side)
    colour, cls = thing.colour, thing.cls
    u_colour, u_pick, u_class, u_class_pick = rng.random(4)
    neighbours = COLOUR_NEIGHBOURS.get(colour, ())
    if neighbours and u_colour < wrong_rate + 0.25 * hard:
        colour = neighbours[int(u_pick * len(neighbours)) % len(neighbours)]
    lookalikes = CLASS_LOOKALIKES.get(cls, ())
    if lookalikes and u_class < 0.15 * ramp(thing.side, 16.0, 5.0):
        cls = lookalikes[int(u_class_pick * len(lookalikes)) % len(lookalikes)]
    return colour, cls, rng


def wants(description: str, colour: str, cls: str) -> bool:
    want_colour, want_class, understood = describe_terms(description)
    return understood and cls == want_class and (want_colour is None or want_colour == colour)


def loose_box(thing: Seen, others: list[Seen], rng: np.random.Generator, width: int, height: int) -> Box:
    """The box a model draws: a little loose, a little off centre, now and then around two
    touching objects."""
    box = thing.box
    if rng.random() < 0.3:
        for other in others:
            if other is not thing and touching(box, other.box):
                box = Box(min(box.x1, other.box.x1), min(box.y1, other.box.y1),
                          max(box.x2, other.box.x2), max(box.y2, other.box.y2))
                break
    scale = 1.0 + min(0.35, abs(float(rng.normal(0.0, 0.12))))
    cx, cy = box.center
    cx += float(rng.normal(0.0, 0.06)) * box.width
    cy += float(rng.normal(0.0, 0.06)) * box.height
    return Box.from_center(cx, cy, box.width * scale, box.height * scale).clipped(width, height)


def touching(a: Box, b: Box, gap_px: float = 3.0) -> bool:
    return a.x1 - gap_px <= b.x2 and b.x1 - gap_px <= a.x2 and a.y1 - gap_px <= b.y2 and b.y1 - gap_px <= a.y2
