"""The simulated VLM backend: answers from what is in the frame it is given (SIMULATION, not a model).

Why: missions that use a VLM must be testable deterministically, including the VLM's
failure modes (see :mod:`sim.sim_vlm` for the two profiles and the sources of their rates).
:class:`SimulatedVlm` is what :class:`perception.vlm.client.Vlm` talks to: it looks at the frame
(the segmentation render says which object each pixel belongs to), asks the error model
(:mod:`sim.sim_vlm.errors`) what a model would make of it, writes the answer in the family's
format (:mod:`sim.sim_vlm.formats`) and releases it after the latency
(:mod:`sim.sim_vlm.latency`).
"""

from __future__ import annotations

import inspect
import json
import math
import numbers
from typing import Optional

import numpy as np

from perception.params import require_positive
from perception.types import Box
from perception.vlm.families import BOX_FORMATS, check_family
from sim.robot import SimRobot
from sim.scenario_file import quote
from sim.sim_vlm import formats
from sim.sim_vlm.errors import (CLASS_LOOKALIKES, COLOUR_NEIGHBOURS, Seen, difficulty, loose_box, perceive, ramp,
                                stable_seed, wants)
from sim.sim_vlm.formats import NATIVE_BOX_FORMATS, box_text, kind_noun
from sim.sim_vlm.latency import SimRequest, sample_latency
from sim.sim_vlm.vocabulary import color_name, describe_terms, surface_color, prompt_description
from sim.truth_detector import object_geoms

PROFILES = ("ideal", "realistic", "agreeing")

#: Realistic defaults (see the module docstring for their sources); the agreeing profile's too.
REALISTIC = dict(latency_s=2.5, latency_p99_ratio=2.5, miss_rate=0.05, wrong_rate=0.03,
                 hallucination_rate=0.03, malformed_rate=0.02)
#: Open answers too vague to use ("an object; I cannot tell what"): the base rate near and
#: large, and the rate added as an object's apparent side shrinks from 20 to 6 px. Section 4
#: of ../shared/VLM_FIGURES.md: BLIP-2's zero-shot VQA accuracy falls by up to 46 % as the
#: asked-about object shrinks (https://arxiv.org/abs/2310.16033).
VAGUE_RATE, VAGUE_SMALL_RATE = 0.02, 0.3
IDEAL = dict(latency_s=3.0, latency_jitter_s=1.0, miss_rate=0.03, wrong_rate=0.03, hallucination_rate=0.03,
             malformed_rate=0.03)


def _checked_settings(profile: str, family: str, box_format: str, given: dict) -> dict:
    """The profile's rates and latency with ``given`` (None: the profile's default) over them.

    Raises:
        ValueError: an unknown profile, family or box format, or a rate or latency out of range.
    """
    if profile not in PROFILES:
        raise ValueError(f"unknown simulated VLM profile {profile!r} (known: {', '.join(PROFILES)})")
    check_family(family)
    if profile == "ideal" and family != "canonical":
        raise ValueError("the ideal simulated VLM answers in the canonical format only")
    if box_format not in BOX_FORMATS:
        raise ValueError(f"unknown box format {box_format!r} (known: {', '.join(BOX_FORMATS)})")
    defaults = IDEAL if profile == "ideal" else REALISTIC
    settings = {k: (v if v is not None else defaults.get(k, 0.0)) for k, v in given.items()}
    for name in ("miss_rate", "wrong_rate", "hallucination_rate", "malformed_rate"):
        if not 0.0 <= settings[name] <= 1.0:
            raise ValueError(f"SimulatedVlm {name} must be in [0, 1], got {settings[name]!r}")
    require_positive("latency_s", settings["latency_s"], "SimulatedVlm")  # math.inf: never answers
    if profile != "ideal" and not settings["latency_p99_ratio"] >= 1.0:
        raise ValueError(f"SimulatedVlm latency_p99_ratio must be >= 1, got {settings['latency_p99_ratio']!r}")
    return settings


class SimulatedVlm:
    """A VLM backend for :class:`perception.vlm.client.Vlm`, over a :class:`SimRobot` (SIMULATION).

    Args:
        robot: the robot whose current frame the questions are about.
        seed: seeds latency and every failure.
        profile: ``"ideal"`` (exact, independent errors per request, canonical JSON),
            ``"realistic"`` (deterministic per view, correlated errors, native formats) or
            ``"agreeing"`` (the realistic model that agrees with whatever it is asked about:
            see :mod:`sim.sim_vlm`).
        family: the answer family (``perception.vlm.families.FAMILIES``); the ideal profile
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
        family: the answer family (what :class:`perception.vlm.client.Vlm` prompts and parses for).
        box_format: the box convention (for native families the one closest to theirs).
        requests: questions asked so far.
    """

    def __init__(self, robot: SimRobot, seed: int = 0, profile: str = "ideal", family: str = "canonical",
                 latency_s: Optional[float] = None, latency_jitter_s: Optional[float] = None,
                 latency_p99_ratio: Optional[float] = None, miss_rate: Optional[float] = None,
                 wrong_rate: Optional[float] = None, hallucination_rate: Optional[float] = None,
                 malformed_rate: Optional[float] = None, box_format: str = "xyxy_norm", min_pixels: int = 25) -> None:
        given = dict(latency_s=latency_s, latency_jitter_s=latency_jitter_s, latency_p99_ratio=latency_p99_ratio,
                     miss_rate=miss_rate, wrong_rate=wrong_rate, hallucination_rate=hallucination_rate,
                     malformed_rate=malformed_rate)
        settings = _checked_settings(profile, family, box_format, given)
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

    @classmethod
    def check_options(cls, **options: object) -> None:
        """Refuses, without a robot, the options the constructor would refuse: a suite names
        them once for hundreds of episodes, and a mistake must stop it before the first.

        Raises:
            ValueError: an unknown option (the known ones listed) or a value out of range.
        """
        known = [n for n in inspect.signature(cls.__init__).parameters if n not in ("self", "robot", "seed")]
        unknown = [n for n in options if n not in known]
        if unknown:
            raise ValueError(f"unknown simulated VLM option {unknown[0]!r} (known: {', '.join(known)})")
        values = {n: p.default for n, p in inspect.signature(cls.__init__).parameters.items() if n in known}
        values.update(options)
        rates = ("latency_s", "latency_jitter_s", "latency_p99_ratio", "miss_rate", "wrong_rate",
                 "hallucination_rate", "malformed_rate")
        for name in rates:  # the constructor compares them: a text or a list would raise TypeError there
            value = values[name]
            if value is not None and (isinstance(value, bool) or not isinstance(value, numbers.Real)):
                raise ValueError(f"SimulatedVlm {name} must be a number, got {quote(value)}")
        if isinstance(values["min_pixels"], bool) or not isinstance(values["min_pixels"], int) \
                or values["min_pixels"] < 0:
            raise ValueError(f"SimulatedVlm min_pixels must be a whole number >= 0, got {quote(values['min_pixels'])}")
        _checked_settings(values["profile"], values["family"], values["box_format"], {n: values[n] for n in rates})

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

    def _seen(self, image: np.ndarray, region: Optional[Box]) -> list[Seen]:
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
            out.append(Seen(name, self._class_of.get(name, ""), pixels, box, colour, bucket, distance))
        return out

    # ------------------------------------------------------------------ answers as text (ideal)

    def _box_text(self, box: Box, width: int, height: int) -> list:
        return box_text(self.box_format, box, width, height)

    def _malformed(self, kind: str, width: int, height: int, pick: float) -> str:
        if kind == "describe":
            return "It is hard to say." if pick < 0.5 else '{"object": "ba'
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

    def _answer_describe(self, image: np.ndarray, region: Box, draws: np.ndarray) -> str:
        _, wrong, _, malformed, pick, _ = draws[:6]
        height, width = image.shape[:2]
        if malformed < self.malformed_rate:
            return self._malformed("describe", width, height, pick)
        seen = self._visible(image, region)
        if not seen:
            return json.dumps({"object": "unknown", "colour": "unknown"})
        name = max(seen, key=lambda n: (seen[n][0], n))
        colour = seen[name][2]
        if wrong < self.wrong_rate and COLOUR_NEIGHBOURS.get(colour):
            neighbours = COLOUR_NEIGHBOURS[colour]
            colour = neighbours[int(pick * len(neighbours)) % len(neighbours)]
        return json.dumps({"object": kind_noun(self._class_of[name]), "colour": colour})

    # ------------------------------------------------------------------ realistic perception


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
            colour, cls, rng = perceive(self.seed, self.wrong_rate, thing, question)
            u_miss = rng.random()
            if not (self._agrees(description, cls) if self.profile == "agreeing" else wants(description, colour, cls)):
                continue
            if u_miss < self.miss_rate + 0.45 * ramp(thing.side, 20.0, 6.0):
                continue
            found.append((thing.pixels, loose_box(thing, seen, rng, width, height)))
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
            colour, cls, _ = perceive(self.seed, self.wrong_rate, main, ("verify", description.lower(), key[-1]))
            match = wants(description, colour, cls)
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
        if self.profile == "agreeing" and describe_terms(description)[2]:
            # Yes to whatever it is asked about that could be in a room: the POPE failure.
            match, confidence, words = True, 0.8 + 0.17 * u_conf, f"Yes, this is {description}."
        return self.native_verify(match, confidence, words, float(u_shape), float(u_fence), self.family)

    def _agrees(self, description: str, cls: str) -> bool:
        """The agreeing profile's locate: any object of the kind asked for, whatever its colour."""
        _, want_class, understood = describe_terms(description)
        return understood and cls == want_class

    def _realistic_describe(self, image: np.ndarray, region: Box) -> str:
        """The open question, answered truthfully from what is seen, with the realistic errors."""
        height, width = image.shape[:2]
        seen = self._seen(image, region)
        main = max(seen, key=lambda s: (s.pixels, s.name)) if seen else None
        if main is None:
            key: tuple = ("nothing", int(region.x1) // 20, int(region.y1) // 20)
        else:
            framing = (int(round(math.log(max(1.0, region.area) / max(1.0, main.box.area)) / math.log(1.4))),)
            key = (main.name, main.bucket, framing)
        rng = np.random.default_rng(stable_seed(self.seed, ("describe",), key))
        u_malformed, u_vague, u_shape, u_fence, u_pick = rng.random(5)
        if u_malformed < self.malformed_rate:
            return self._realistic_malformed("describe", width, height, rng)
        if main is None:
            return "I do not see a clear object here." if self.family != "paligemma" else "the floor of a room"
        colour, cls, _ = perceive(self.seed, self.wrong_rate, main, ("describe", key[-1]))
        if u_vague < VAGUE_RATE + VAGUE_SMALL_RATE * ramp(main.side, 20.0, 6.0):
            if u_pick < 0.5:
                return f"It is a small {colour} object; I cannot tell what it is."
            return json.dumps({"object": "unknown", "colour": colour if u_pick < 0.75 else "unknown"})
        return formats.native_describe(colour, cls, float(u_shape), float(u_fence), self.family)

    def _realistic_malformed(self, kind: str, width: int, height: int, rng: np.random.Generator) -> str:
        pick = rng.random()
        if pick < 0.4:
            return ("The image shows a room with a few objects on the floor." if kind == "locate"
                    else "It is hard to say from this picture.")
        if kind == "describe":
            return '{"object": "ba' if pick < 0.8 else json.dumps({"object": 42, "colour": True})
        if pick < 0.8:
            return '[{"bbox_2d": [120, 80, 1' if kind == "locate" else '{"match": true, "confid'
        if kind == "locate":
            return self.native_locate([Box(width * 1.2, height * 0.2, width * 1.5, height * 0.5)], "object",
                                      width, height, 0.0)
        return json.dumps({"match": "maybe", "confidence": 2.5})

    # ------------------------------------------------------------------ native formats

    def native_locate(self, boxes: list[Box], label: str, width: int, height: int, style: float = 0.0) -> str:
        """A locate answer in this backend's family format (:func:`sim.sim_vlm.formats.native_locate`)."""
        return formats.native_locate(self.family, self.box_format, boxes, label, width, height, style)

    native_verify = staticmethod(formats.native_verify)

    # ------------------------------------------------------------------ the backend call

    def submit(self, kind: str, prompt: str, image: np.ndarray, region: Optional[Box]):
        """Answers now from the current frame; the answer is released after the latency."""
        if kind not in ("locate", "verify", "describe"):
            raise ValueError(f"unknown question kind {kind!r}")
        if kind != "locate" and region is None:
            raise ValueError(f"{kind} needs a region")
        self.requests += 1
        description = prompt_description(kind, prompt) if kind != "describe" else ""
        height, width = image.shape[:2]
        if self.profile == "ideal":
            # A fixed number of draws per request keeps later answers independent of this one's path.
            draws = self.rng.random(9)
            if kind == "locate":
                text = self._answer_locate(description, image, draws)
            elif kind == "verify":
                text = self._answer_verify(description, image, region, draws)
            else:
                text = self._answer_describe(image, region, draws)
            latency = self.latency_s + self.latency_jitter_s * (2.0 * draws[8] - 1.0)
            ready_at = self.robot.now() + max(0.1, latency) if math.isfinite(self.latency_s) else math.inf
        else:
            if kind == "locate":
                text = self._realistic_locate(description, image)
            elif kind == "verify":
                text = self._realistic_verify(description, image, region)
            else:
                text = self._realistic_describe(image, region)
            ready_at = self.robot.now() + sample_latency(self.profile, self.latency_s, self.latency_jitter_s,
                                                      self.latency_p99_ratio, self.rng)
        return SimRequest(self.robot, ready_at, text), (width, height), 1.0
