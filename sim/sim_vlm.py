"""The simulated VLM: answers from what is in the frame it is given (SIMULATION, not a model).

Why: missions that use a VLM must be testable deterministically, including the VLM's
failure modes, and those failure modes must be the ones a real model has, or the mission
logic is tuned against an oracle. Two profiles:

* ``profile="ideal"`` (the original simulated VLM, kept so old figures can be reproduced):
  exact boxes, errors drawn independently for every request from one seeded stream (so
  asking twice looks like two independent opinions), always the prompted canonical JSON,
  latency uniform 3 s +- 1 s.
* ``profile="realistic"`` (the default of the CLI, the benchmarks and the scenario tests),
  a 7B-class open VLM at temperature 0 behind a server:

  - **Deterministic for what it sees.** The random draws behind an answer come from a hash
    of (the VLM's seed, the question, and what is seen: each visible object's identity and a
    coarse viewpoint bucket: distance bin of 25 %, azimuth of the camera around the object
    in 20 degree bins, where in the image it is (sixths of the width), its visible pixel
    count in octaves, and for verify how the crop frames it). The same object seen from
    about the same place gets the same (possibly wrong) answer, every time; a different
    viewpoint (or a differently framed crop) is a fresh draw. Re-asking on the same frame
    buys nothing, as with a real model.
  - **Errors follow what is seen.** Colours are confused with their neighbours (red<->orange,
    orange<->yellow, blue<->purple, ...) and classes with look-alikes (a far, small ball for
    a cup), more often with distance and small apparent size; small objects are missed;
    boxes are loose or offset, and sometimes cover two touching objects; a few boxes are
    hallucinated on bare floor or wall; verify says "yes" to look-alikes (yes-bias).
  - **Latency is heavy-tailed:** lognormal, median 2.5 s, P99 / median 2.5, in SIM seconds,
    from a seeded per-request stream (a server's load varies even when its answers do not).
  - **It answers in its family's native format** (``family=``, see
    ``perception.vlm_families``): canonical JSON, Qwen2.5-VL ``bbox_2d`` in pixels of the
    smart_resize'd image, Qwen2-VL ``bbox_2d`` on 0-1000 or ``<|box_start|>(x1,y1),(x2,y2)
    <|box_end|>`` tokens, Qwen3-VL ``bbox_2d`` on 0-1000 (sometimes after a ``<think>``
    block), Gemini ``box_2d`` ``[ymin, xmin, ymax, xmax]`` on 0-1000 (a list, or one object),
    PaliGemma ``<locYYYY><locXXXX><locYYYY><locXXXX> label`` on a 1024 grid (nothing at all
    when nothing is found; a bare "yes"/"no" to verify); every matching object in one answer; prose or a code fence around the JSON now and then. Verify answers
    come in the shapes real models use, at the rates of :data:`VERIFY_SHAPES`.

Rates (orders of magnitude, not targets; ``/work/shared/VLM_FIGURES.md``):

* base miss ``miss_rate=0.05`` and base colour confusion ``wrong_rate=0.03`` near and large:
  section 1, Qwen2.5-VL-7B, RefCOCO val/testA Acc@0.5 90.0/92.5 (about 8-10 % wrong or no
  box), https://arxiv.org/abs/2502.13923.
* confusion growing to about 25 % far and small, look-alike distractors: section 1,
  Qwen2.5-VL-3B, Ref-Adv-s 23.8 % (https://ref-adv.github.io) and RefCOCO+ testB 74-77 %
  (attribute words, https://arxiv.org/abs/2502.13923).
* misses of small objects up to about 50 %: section 4, Grounding DINO-T COCO AP small /
  large 23.2 / 58.8, AR small 40.0 (https://github.com/IDEA-Research/GroundingDINO/issues/96);
  "small" is under 0.5 % of the image area (https://arxiv.org/abs/2502.17422).
* verify yes-bias to look-alikes 4-20 % and misses of present objects about 5-10 %: section 2,
  LLaVA-1.5-7B POPE derived "yes" to an absent object 11.5 / 18.3 / 31.1 % (random / popular /
  adversarial) and 9.3 % miss on present objects
  (https://github.com/opendatalab/HA-DPO/blob/main/ha_dpo/models/llava-v1_5/README.md),
  scaled down for a newer model on a clear crop.
* hallucinated boxes ``hallucination_rate=0.03``: section 1, GroundingME, rejection of an
  absent target "most models 0" (https://arxiv.org/abs/2512.17495): a model asked for a thing
  that is absent tends to box something.
* latency: section 5, Qwen2.5-VL-7B BF16 vLLM 640x480 end-to-end A6000 3.2 s / A100 1.7 s
  (https://huggingface.co/RedHatAI/Qwen2.5-VL-7B-Instruct-FP8-Dynamic) -> median 2.5 s; tail
  P99 / median about 1.7 at concurrency 1 and about 4 at concurrency 8 -> 2.5.

Both profiles only know what the frame shows (the segmentation render says which object
each pixel belongs to; colours are *measured* from that object's rendered pixels) and
understand descriptions made of a colour word and a noun through small synonym tables.
"""


from __future__ import annotations

import colorsys
import hashlib
import json
import math
import re
from typing import Optional

import numpy as np

from perception.types import Box
from perception.vlm import BOX_FORMATS, pixels_to_box_values
from perception.vlm_families import check_family, smart_resize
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


PROFILES = ("ideal", "realistic")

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

#: The box convention closest to each family's native answer (``box_format`` attribute; the
#: family, not this, decides how an answer is parsed; PaliGemma's grid is really 0-1023).
NATIVE_BOX_FORMATS = {"qwen2.5-vl": "xyxy_pixels", "qwen2-vl": "xyxy_1000", "qwen3-vl": "xyxy_1000",
                      "gemini": "yxyx_1000", "paligemma": "yxyx_1000"}

#: The realistic verify answer shapes and how often each comes (documented rates; the first
#: is the JSON we prompt for, the others what real models also say).
VERIFY_SHAPES = (("json", 0.72), ("percent", 0.08), ("word", 0.05), ("answer", 0.08), ("text", 0.07))

#: Realistic defaults (see the module docstring for their sources).
REALISTIC = dict(latency_s=2.5, latency_p99_ratio=2.5, miss_rate=0.05, wrong_rate=0.03,
                 hallucination_rate=0.03, malformed_rate=0.02)
IDEAL = dict(latency_s=3.0, latency_jitter_s=1.0, miss_rate=0.03, wrong_rate=0.03, hallucination_rate=0.03,
             malformed_rate=0.03)

_LOCATE_DESCRIPTION = re.compile(r"^\s*(?:find|locate|detect)\s+(.*?)(?:\s+in the image\b|\s*$)", re.I | re.S)
_VERIFY_DESCRIPTION = re.compile(r"in this image\s+(.*?)\?", re.I | re.S)


def prompt_description(kind: str, prompt: str) -> str:
    """What a prompt asks about, read back from its words as a model would: every family's
    locate prompt starts "<Find|Locate|Detect> <description> in the image" (PaliGemma's is
    "detect <description>"); verify prompts hold "in this image <description>?"."""
    match = (_LOCATE_DESCRIPTION if kind == "locate" else _VERIFY_DESCRIPTION).search(prompt)
    return match.group(1).strip() if match else ""


def stable_seed(*parts) -> int:
    """A 64-bit seed from a tuple of plain values, the same in every process (unlike ``hash``)."""
    digest = hashlib.blake2b(repr(parts).encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little")


def _ramp(value: float, start: float, end: float) -> float:
    """0 at ``start``, 1 at ``end``, linear between (either order)."""
    if start == end:
        return float(value >= end)
    return float(min(1.0, max(0.0, (value - start) / (end - start))))


def difficulty(distance_m: float, side_px: float) -> float:
    """How hard an object is to judge, 0 (near, large) to 1 (far, small): grows with distance
    beyond 1.5 m and as its apparent side shrinks below 24 px."""
    return 0.5 * _ramp(distance_m, 1.5, 7.0) + 0.5 * _ramp(side_px, 24.0, 6.0)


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


class _Seen:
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


class SimulatedVlm:
    """A VLM backend for :class:`perception.vlm.Vlm`, over a :class:`SimRobot` (SIMULATION).

    Args:
        robot: the robot whose current frame the questions are about.
        seed: seeds latency and every failure.
        profile: ``"ideal"`` (exact, independent errors per request, canonical JSON) or
            ``"realistic"`` (deterministic per view, correlated errors, native formats).
        family: the answer family (``perception.vlm_families.FAMILIES``); the ideal profile
            answers canonical JSON only.
        latency_s: answer latency in robot seconds: the mean (ideal) or the median (realistic);
            ``math.inf`` never answers.
        latency_jitter_s: ideal: the latency spread (uniform +-).
        latency_p99_ratio: realistic: P99 / median of the lognormal latency.
        miss_rate: ideal: locate says "not found" although the object is visible; realistic:
            the base miss of a near, large object (small ones are missed more).
        wrong_rate: ideal: locate points at another object / verify gives the wrong verdict;
            realistic: the base colour-confusion rate of a near, large object.
        hallucination_rate: locate returns a box where no object is.
        malformed_rate: the reply is prose, truncated JSON or a box outside the image.
        box_format: the canonical family's box convention (native families use their own).
        min_pixels: visible pixels an object needs to be "seen".

    Attributes:
        family: the answer family (what :class:`perception.vlm.Vlm` prompts and parses for).
        box_format: the box convention (for native families the one closest to theirs).
        requests: questions asked so far.
    """

    def __init__(self, robot: SimRobot, seed: int = 0, profile: str = "ideal", family: str = "canonical",
                 latency_s: Optional[float] = None, latency_jitter_s: Optional[float] = None,
                 latency_p99_ratio: Optional[float] = None, miss_rate: Optional[float] = None,
                 wrong_rate: Optional[float] = None, hallucination_rate: Optional[float] = None,
                 malformed_rate: Optional[float] = None, box_format: str = "xyxy_norm", min_pixels: int = 25) -> None:
        if profile not in PROFILES:
            raise ValueError(f"unknown simulated VLM profile {profile!r} (known: {', '.join(PROFILES)})")
        check_family(family)
        if profile == "ideal" and family != "canonical":
            raise ValueError("the ideal simulated VLM answers in the canonical format only")
        if box_format not in BOX_FORMATS:
            raise ValueError(f"unknown box format {box_format!r} (known: {', '.join(BOX_FORMATS)})")
        defaults = IDEAL if profile == "ideal" else REALISTIC
        given = dict(latency_s=latency_s, latency_jitter_s=latency_jitter_s, latency_p99_ratio=latency_p99_ratio,
                     miss_rate=miss_rate, wrong_rate=wrong_rate, hallucination_rate=hallucination_rate,
                     malformed_rate=malformed_rate)
        settings = {k: (v if v is not None else defaults.get(k, 0.0)) for k, v in given.items()}
        for name in ("miss_rate", "wrong_rate", "hallucination_rate", "malformed_rate"):
            if not 0.0 <= settings[name] <= 1.0:
                raise ValueError(f"SimulatedVlm {name} must be in [0, 1], got {settings[name]!r}")
        if not settings["latency_s"] > 0 or math.isnan(settings["latency_s"]):
            raise ValueError(f"SimulatedVlm latency_s must be > 0, got {settings['latency_s']!r}")
        if profile == "realistic" and not settings["latency_p99_ratio"] >= 1.0:
            raise ValueError(f"SimulatedVlm latency_p99_ratio must be >= 1, got {settings['latency_p99_ratio']!r}")
        self.robot = robot
        self.seed = int(seed)
        self.rng = np.random.default_rng(seed)
        self.profile = profile
        self.family = family
        self.latency_s = settings["latency_s"]
        self.latency_jitter_s = settings["latency_jitter_s"]
        self.latency_p99_ratio = settings["latency_p99_ratio"]
        self.miss_rate, self.wrong_rate = settings["miss_rate"], settings["wrong_rate"]
        self.hallucination_rate, self.malformed_rate = settings["hallucination_rate"], settings["malformed_rate"]
        self.box_format = box_format if family == "canonical" else NATIVE_BOX_FORMATS[family]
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

    def _seen(self, image: np.ndarray, region: Optional[Box]) -> list[_Seen]:
        """What the realistic model sees, each object with its viewpoint bucket."""
        width = image.shape[1]
        camera = self.robot.observe().camera_pose.position
        out = []
        for name, (pixels, box, colour) in self._visible(image, region).items():
            centre = self.robot.object_position(name)
            dx, dy = float(camera[0] - centre[0]), float(camera[1] - centre[1])
            distance = max(0.05, math.hypot(dx, dy))
            bucket = (int(math.floor(math.log(distance) / math.log(1.25))),
                    int(math.floor(math.degrees(math.atan2(dy, dx)) / 20.0)),
                    int(6.0 * 0.5 * (box.x1 + box.x2) / width),
                    int(math.floor(math.log2(pixels))))
            out.append(_Seen(name, self._class_of.get(name, ""), pixels, box, colour, bucket, distance))
        return out

    # ------------------------------------------------------------------ answers as text (ideal)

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

    # ------------------------------------------------------------------ realistic perception

    def _perceive(self, thing: _Seen, question: tuple) -> tuple[str, str, np.random.Generator]:
        """``(perceived colour, perceived class, the object's own generator)`` for one object
        seen from its viewpoint bucket: the same bucket and question give the same result."""
        rng = np.random.default_rng(stable_seed(self.seed, question, thing.name, thing.bucket))
        hard = difficulty(thing.distance_m, thing.side)
        colour, cls = thing.colour, thing.cls
        u_colour, u_pick, u_class, u_class_pick = rng.random(4)
        neighbours = COLOUR_NEIGHBOURS.get(colour, ())
        if neighbours and u_colour < self.wrong_rate + 0.25 * hard:
            colour = neighbours[int(u_pick * len(neighbours)) % len(neighbours)]
        lookalikes = CLASS_LOOKALIKES.get(cls, ())
        if lookalikes and u_class < 0.15 * _ramp(thing.side, 16.0, 5.0):
            cls = lookalikes[int(u_class_pick * len(lookalikes)) % len(lookalikes)]
        return colour, cls, rng

    @staticmethod
    def _wants(description: str, colour: str, cls: str) -> bool:
        want_colour, want_class, understood = describe_terms(description)
        return understood and cls == want_class and (want_colour is None or want_colour == colour)

    def _loose_box(self, thing: _Seen, others: list[_Seen], rng: np.random.Generator, width: int,
                   height: int) -> Box:
        """The box a model draws: a little loose, a little off centre, now and then around two
        touching objects."""
        box = thing.box
        if rng.random() < 0.3:
            for other in others:
                if other is not thing and _touching(box, other.box):
                    box = Box(min(box.x1, other.box.x1), min(box.y1, other.box.y1),
                              max(box.x2, other.box.x2), max(box.y2, other.box.y2))
                    break
        scale = 1.0 + min(0.35, abs(float(rng.normal(0.0, 0.12))))
        cx, cy = box.center
        cx += float(rng.normal(0.0, 0.06)) * box.width
        cy += float(rng.normal(0.0, 0.06)) * box.height
        return Box.from_center(cx, cy, box.width * scale, box.height * scale).clipped(width, height)

    def _realistic_locate(self, description: str, image: np.ndarray) -> str:
        height, width = image.shape[:2]
        question = ("locate", description.lower())
        seen = self._seen(image, None)
        frame = np.random.default_rng(stable_seed(self.seed, question, sorted((s.name, s.bucket) for s in seen)))
        u_malformed, u_halluc, u_style = frame.random(3)
        if u_malformed < self.malformed_rate:
            return self._realistic_malformed("locate", width, height, frame)
        found: list[tuple[int, Box]] = []
        for thing in seen:
            colour, cls, rng = self._perceive(thing, question)
            u_miss = rng.random()
            if not self._wants(description, colour, cls):
                continue
            if u_miss < self.miss_rate + 0.45 * _ramp(thing.side, 20.0, 6.0):
                continue
            found.append((thing.pixels, self._loose_box(thing, seen, rng, width, height)))
        found.sort(key=lambda f: -f[0])
        boxes = [b for _, b in found]
        if u_halluc < self.hallucination_rate:
            # A confident box over floor or wall where no object is.
            w, h = width * (0.06 + 0.1 * frame.random()), height * (0.06 + 0.1 * frame.random())
            x, y = (width - w) * frame.random(), height * 0.5 + (height * 0.5 - h) * frame.random()
            boxes.insert(0 if frame.random() < 0.5 else len(boxes), Box(x, y, x + w, y + h))
        return self.native_locate(boxes, description, width, height, float(u_style))

    def _realistic_verify(self, description: str, image: np.ndarray, region: Box) -> str:
        height, width = image.shape[:2]
        question = ("verify", description.lower())
        seen = self._seen(image, region)
        main = max(seen, key=lambda s: (s.pixels, s.name)) if seen else None
        if main is None:
            key = ("nothing", int(region.x1) // 20, int(region.y1) // 20)
        else:
            framing = (int(round(math.log(max(1.0, region.area) / max(1.0, main.box.area)) / math.log(1.4))),)
            key = (main.name, main.bucket, framing)
        rng = np.random.default_rng(stable_seed(self.seed, question, key))
        u_malformed, u_flip, u_conf, u_shape, u_fence = rng.random(5)
        if u_malformed < self.malformed_rate:
            return self._realistic_malformed("verify", width, height, rng)
        if main is None:
            match, words, confidence = False, "I do not see a clear object here.", 0.8 + 0.15 * u_conf
        else:
            colour, cls, _ = self._perceive(main, ("verify", description.lower(), key[-1]))
            match = self._wants(description, colour, cls)
            hard = difficulty(main.distance_m, main.side)
            want_colour, want_class, _ = describe_terms(description)
            lookalike = (cls == want_class and want_colour in COLOUR_NEIGHBOURS.get(colour, ())) or \
                (colour == want_colour and want_class in CLASS_LOOKALIKES.get(cls, ()))
            if match and u_flip < 0.04 + 0.1 * hard:
                match, confidence = False, 0.6 + 0.3 * u_conf          # a miss on a present object
            elif not match and lookalike and u_flip < 0.03 + 0.17 * hard:
                match, confidence = True, 0.55 + 0.35 * u_conf         # yes-bias to a look-alike
            else:
                confidence = 0.8 + 0.17 * u_conf
            words = f"It looks like a {colour} {cls}." if cls else "It is an object."
        return self.native_verify(match, confidence, words, float(u_shape), float(u_fence), self.family)

    def _realistic_malformed(self, kind: str, width: int, height: int, rng: np.random.Generator) -> str:
        pick = rng.random()
        if pick < 0.4:
            return ("The image shows a room with a few objects on the floor." if kind == "locate"
                    else "It is hard to say from this picture.")
        if pick < 0.8:
            return '[{"bbox_2d": [120, 80, 1' if kind == "locate" else '{"match": true, "confid'
        if kind == "locate":
            return self.native_locate([Box(width * 1.2, height * 0.2, width * 1.5, height * 0.5)], "object",
                                      width, height, 0.0)
        return json.dumps({"match": "maybe", "confidence": 2.5})

    # ------------------------------------------------------------------ native formats

    def native_locate(self, boxes: list[Box], label: str, width: int, height: int, style: float = 0.0) -> str:
        """A locate answer in this backend's family format for ``boxes`` (pixels of a
        ``width`` x ``height`` image); ``style`` in [0, 1) picks the variant (fence, prose,
        token or JSON form, one object or a list)."""
        family = self.family
        if family == "canonical":
            if not boxes:
                text = json.dumps({"found": False, "box": None})
            else:
                text = json.dumps({"found": True, "box": self._box_text(boxes[0], width, height)})
            if style > 0.9:
                return f"Sure! Here is the answer:\n```json\n{text}\n```"
            return f"```json\n{text}\n```" if style > 0.75 else text
        if family == "paligemma":
            return " ; ".join(paligemma_tokens(b, width, height) + f" {label}" for b in boxes)
        if family == "qwen2-vl" and style < 0.5:
            if not boxes:
                return f"There is no {label} in the image."
            return "".join(f"<|object_ref_start|>{label}<|object_ref_end|><|box_start|>"
                           f"({v[0]},{v[1]}),({v[2]},{v[3]})<|box_end|>"
                           for v in (grid_1000(b, width, height) for b in boxes))
        if family == "gemini":
            entries = [{"box_2d": _yxyx(grid_1000(b, width, height)), "label": label} for b in boxes]
            body = json.dumps(entries[0] if len(entries) == 1 and style < 0.3 else entries)
            return f"```json\n{body}\n```"
        if family == "qwen2.5-vl":
            h_bar, w_bar = smart_resize(height, width)
            sx, sy = w_bar / width, h_bar / height
            entries = [{"bbox_2d": [int(round(b.x1 * sx)), int(round(b.y1 * sy)), int(round(b.x2 * sx)),
                                    int(round(b.y2 * sy))], "label": label} for b in boxes]
        else:  # qwen2-vl's JSON form and qwen3-vl: relative 0-1000
            entries = [{"bbox_2d": grid_1000(b, width, height), "label": label} for b in boxes]
        body = f"```json\n{json.dumps(entries, indent=2)}\n```"
        if family == "qwen3-vl" and style > 0.8:
            return f"<think>\nThe user wants {label}. I look for it in the image.\n</think>\n\n{body}"
        return f"Here is what I found:\n{body}" if style > 0.9 else body

    @staticmethod
    def native_verify(match: bool, confidence: float, reason: str, shape: float, fence: float = 0.0,
                      family: str = "canonical") -> str:
        """A verify answer in one of the shapes real models give (:data:`VERIFY_SHAPES`);
        ``shape`` in [0, 1) picks it by those rates. PaliGemma, not a chat model, says "yes"
        or "no"."""
        if family == "paligemma":
            return "yes" if match else "no"
        cumulative, chosen = 0.0, VERIFY_SHAPES[-1][0]
        for name, rate in VERIFY_SHAPES:
            cumulative += rate
            if shape < cumulative:
                chosen = name
                break
        confidence = round(float(confidence), 2)
        if chosen == "json":
            text = json.dumps({"match": match, "confidence": confidence, "reason": reason})
            return f"```json\n{text}\n```" if fence > 0.8 else text
        if chosen == "percent":
            return json.dumps({"match": match, "confidence": int(round(100 * confidence)), "reason": reason})
        if chosen == "word":
            word = "high" if confidence >= 0.8 else "medium" if confidence >= 0.6 else "low"
            return json.dumps({"match": match, "confidence": word, "reason": reason})
        if chosen == "answer":
            return json.dumps({"answer": "yes" if match else "no"})
        return f"Yes. {reason}" if match else f"No. {reason}"

    # ------------------------------------------------------------------ the backend call

    def _latency(self) -> float:
        if not math.isfinite(self.latency_s):
            return math.inf
        if self.profile == "ideal":
            return max(0.1, self.latency_s + self.latency_jitter_s * (2.0 * float(self.rng.random()) - 1.0))
        sigma = math.log(self.latency_p99_ratio) / 2.3263
        return max(0.1, self.latency_s * math.exp(sigma * float(self.rng.standard_normal())))

    def submit(self, kind: str, prompt: str, image: np.ndarray, region: Optional[Box]):
        """Answers now from the current frame; the answer is released after the latency."""
        if kind not in ("locate", "verify"):
            raise ValueError(f"unknown question kind {kind!r}")
        if kind == "verify" and region is None:
            raise ValueError("verify needs a region")
        self.requests += 1
        description = prompt_description(kind, prompt)
        height, width = image.shape[:2]
        if self.profile == "ideal":
            # A fixed number of draws per request keeps later answers independent of this one's path.
            draws = self.rng.random(9)
            if kind == "locate":
                text = self._answer_locate(description, image, draws)
            else:
                text = self._answer_verify(description, image, region, draws)
            latency = self.latency_s + self.latency_jitter_s * (2.0 * draws[8] - 1.0)
            ready_at = self.robot.now() + max(0.1, latency) if math.isfinite(self.latency_s) else math.inf
        else:
            if kind == "locate":
                text = self._realistic_locate(description, image)
            else:
                text = self._realistic_verify(description, image, region)
            ready_at = self.robot.now() + self._latency()
        return _SimRequest(self.robot, ready_at, text), (width, height), 1.0


def _touching(a: Box, b: Box, gap_px: float = 3.0) -> bool:
    return a.x1 - gap_px <= b.x2 and b.x1 - gap_px <= a.x2 and a.y1 - gap_px <= b.y2 and b.y1 - gap_px <= a.y2


def grid_1000(box: Box, width: int, height: int) -> list[int]:
    """``[x1, y1, x2, y2]`` on a 0-1000 grid over the image (Qwen2/3-VL, Gemini before reordering)."""
    return [int(round(1000.0 * box.x1 / width)), int(round(1000.0 * box.y1 / height)),
            int(round(1000.0 * box.x2 / width)), int(round(1000.0 * box.y2 / height))]


def _yxyx(values: list[int]) -> list[int]:
    return [values[1], values[0], values[3], values[2]]


def paligemma_tokens(box: Box, width: int, height: int) -> str:
    """PaliGemma's four ``<locNNNN>`` tokens: y_min, x_min, y_max, x_max on a 1024 grid (0-1023)."""
    def loc(value: float, side: int) -> int:
        return max(0, min(1023, int(round(1024.0 * value / side))))
    return "".join(f"<loc{v:04d}>" for v in (loc(box.y1, height), loc(box.x1, width), loc(box.y2, height),
                                             loc(box.x2, width)))
