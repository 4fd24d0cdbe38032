"""Reading a VLM's answer: each family's native box format, verify variants, validation.

Why: the model's text is *input data*. Real VLMs answer grounding questions in the format
they were trained on, whatever the prompt asked (``perception.vlm_families``), they drift
between formats, they wrap answers in fences, prose and ``<think>`` blocks, and they
sometimes break. Everything here turns a reply into a :class:`LocateAnswer` or a
:class:`VerifyAnswer`; anything unusable becomes a rejection with a reason, counted by the
client, never an exception and never a move.

Locate, per family (``family`` argument), in pixels of the image *as sent*:

* ``canonical``: ``{"found": true, "box": [a, b, c, d]}`` in the configured box convention
  (:data:`BOX_FORMATS`); ``{"found": false}`` is a not-found.
* ``qwen2.5-vl``: ``[{"bbox_2d": [x1, y1, x2, y2], "label": ...}]`` (often fenced) or one
  such object, in absolute pixels of the *processor-resized* image
  (:func:`perception.vlm_families.smart_resize`, factor 28), mapped back by
  ``x * sent_w / resized_w``, ``y * sent_h / resized_h``.
* ``qwen2-vl`` / ``qwen3-vl``: the same ``bbox_2d`` JSON on a 0-1000 grid.
* ``gemini`` (Gemini, Gemma): ``{"box_2d": [ymin, xmin, ymax, xmax], "label": ...}`` on
  0-1000, alone or as a list.
* ``paligemma``: JSON drift is read as ``gemini`` (y first, 0-1000).

Models drift, so every family reads every family's JSON keys (``box``, ``bbox_2d``,
``box_2d``, ``bbox``) and the canonical shape, but the coordinate convention (grid and axis
order) always comes from the family: a key only says where the four numbers are. Token
formats carry their own convention and are read in every family: Qwen2-VL's
``<|object_ref_start|>label<|object_ref_end|><|box_start|>(x1,y1),(x2,y2)<|box_end|>``
(0-1000; for the Qwen2/3 families also with the special tokens stripped by the server,
``label(x1,y1),(x2,y2)``) and PaliGemma's ``<loc0123><loc0456><loc0789><loc1000> label``
(y_min, x_min, y_max, x_max over 1024), several separated by ``;``.

Not found: an empty list ``[]``, ``{"found": false}`` (box absent or null), a box key with
null or ``[]``, or prose that plainly says so ("no red ball", "not visible", "cannot see",
"there is none"). Other prose without a box is rejected.

Several boxes (a list, several JSON values, several token groups) are candidates. They are
ranked by how well their label matches the description (shared words after lower-casing,
dropping a few filler words and plural endings; ties keep the model's order), and the
best-ranked candidate that passes :func:`validate_box` wins. A candidate with an unrelated
label or none is still taken when nothing better is valid: models name the asked object in
their own words ("sphere" for "ball"), and the mission grounds every box in depth and
verifies it before it is trusted. Box-bearing candidates take precedence over not-found
shapes, because prompts contain ``[]`` and ``{"found": false, ...}`` examples that weak
models echo before answering.

Verify: see :func:`parse_verify` for each accepted variant.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Iterable, Optional, Union

from perception.types import Box
from perception.vlm_extract import ExtractLimits, Extraction, extract, no_json_reason
from perception.vlm_families import (BOX_FORMATS, FAMILIES, MODEL_BOX_PRESETS,  # noqa: F401  (re-exported)
                                      box_format_for_model, smart_resize)

#: Family -> how its JSON boxes are read (``canonical`` uses the configured box format).
FAMILY_JSON_CONVENTION = {
    "qwen2.5-vl": "qwen_resized_pixels",
    "qwen2-vl": "xyxy_1000",
    "qwen3-vl": "xyxy_1000",
    "gemini": "yxyx_1000",
    "paligemma": "yxyx_1000",
}

#: Keys under which models put a box (canonical, Qwen, Gemini, generic).
BOX_KEYS = ("box", "bbox_2d", "box_2d", "bbox")
#: Keys under which models name what a box holds.
LABEL_KEYS = ("label", "name", "object", "description")


# --------------------------------------------------------------------------- answers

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


@dataclass(frozen=True)
class LocateAnswer:
    """The VLM's answer to "find <description>".

    Args:
        found: the model says the object is in the image (and the box passed validation).
        box: the box in pixels of the frame the request was made on, when found.
        rejected: why the answer was rejected ("" when it was accepted).
        text: the model's raw words.
        label: what the model called the chosen box ("" when it gave no label).
    """

    found: bool
    box: Optional[Box]
    rejected: str = ""
    text: str = ""
    label: str = ""

    @property
    def ok(self) -> bool:
        return not self.rejected


@dataclass(frozen=True)
class VerifyAnswer:
    """The VLM's answer to "is this <description>?".

    Args:
        match: yes or no.
        confidence: the model's stated confidence in its answer, [0, 1] (a documented
            default when it stated none, see :func:`parse_verify`).
        reason: the model's words about why.
        rejected: why the answer was rejected ("" when it was accepted).
        text: the raw text.
    """

    match: bool
    confidence: float
    reason: str = ""
    rejected: str = ""
    text: str = ""

    @property
    def ok(self) -> bool:
        return not self.rejected


def locate_rejection(reason: str, text: str) -> LocateAnswer:
    return LocateAnswer(found=False, box=None, rejected=reason, text=text)


def verify_rejection(reason: str, text: str) -> VerifyAnswer:
    return VerifyAnswer(match=False, confidence=0.0, rejected=reason, text=text)


# --------------------------------------------------------------------------- boxes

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


def _convert(values: list[float], convention: str, width: int, height: int) -> Box:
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


# --------------------------------------------------------------------------- labels

_FILLER = frozenset({"the", "a", "an", "of", "in", "on", "at", "this", "that", "image", "picture", "photo", "one"})
_WORD = re.compile(r"[a-z0-9]+")


def _singular(word: str) -> str:
    if len(word) > 4 and word.endswith("ies"):
        return word[:-3] + "y"
    if len(word) > 4 and word.endswith(("ses", "xes", "zes", "ches", "shes")):
        return word[:-2]
    if len(word) > 3 and word.endswith("s") and not word.endswith("ss"):
        return word[:-1]
    return word


def label_words(text: str) -> set[str]:
    """The content words of a label or description: lower case, no filler, singular."""
    return {_singular(w) for w in _WORD.findall(text.lower()[:500])} - _FILLER


def label_score(label: str, description: str) -> int:
    """How many content words a box's label shares with the description (0: unrelated or no label)."""
    return len(label_words(label) & label_words(description))


# --------------------------------------------------------------------------- reading locate answers

@dataclass(frozen=True)
class _Candidate:
    values: list[float]
    convention: str
    label: str


@dataclass(frozen=True)
class _NotFound:
    pass


@dataclass(frozen=True)
class _Refusal:
    reason: str


_Item = Union[_Candidate, _NotFound, _Refusal]


def _label_of(obj: dict) -> str:
    for key in LABEL_KEYS:
        value = obj.get(key)
        if isinstance(value, str):
            return value[:200]
    return ""


def _read_dict(obj: dict, convention: str, depth: int) -> Iterable[_Item]:
    box_key = next((k for k in BOX_KEYS if k in obj), None)
    if "found" in obj:
        found = obj["found"]
        if not isinstance(found, bool):
            yield _Refusal("field 'found' missing or not true/false")
            return
        raw = obj.get(box_key) if box_key else None
        if not found:
            if raw not in (None, [], ""):
                yield _Refusal("inconsistent: found is false but a box was given")
            else:
                yield _NotFound()
            return
        if raw is None:
            yield _Refusal("inconsistent: found is true but no box was given")
            return
        values = finite_numbers(raw, 4)
        if values is None:
            yield _Refusal(f"field '{box_key}' is not a list of four finite numbers")
            return
        yield _Candidate(values, convention, _label_of(obj))
        return
    if box_key is not None:
        raw = obj[box_key]
        if raw is None or raw == []:
            yield _NotFound()
            return
        values = finite_numbers(raw, 4)
        if values is None:
            yield _Refusal(f"field '{box_key}' is not a list of four finite numbers")
            return
        yield _Candidate(values, convention, _label_of(obj))
        return
    if depth < 2:  # wrappers such as {"objects": [...]} or {"detections": [...]}
        for value in obj.values():
            if isinstance(value, list) and value:
                yield from _read_list(value, convention, depth + 1)


def _read_list(items: list, convention: str, depth: int) -> Iterable[_Item]:
    if not items:
        yield _NotFound()
        return
    for item in items:
        if isinstance(item, dict):
            yield from _read_dict(item, convention, depth)


def _read_json(value: Any, convention: str) -> list[_Item]:
    if isinstance(value, dict):
        return list(_read_dict(value, convention, 0))
    if isinstance(value, list):
        return list(_read_list(value, convention, 0))
    return []


_NUM = r"(-?\d{1,6}(?:\.\d{1,6})?)"
_QWEN_TOKENS = re.compile(
    r"(?:<\|object_ref_start\|>([^<]{0,200})<\|object_ref_end\|>\s{0,20})?<\|box_start\|>\s{0,20}"
    rf"\(\s{{0,5}}{_NUM}\s{{0,5}},\s{{0,5}}{_NUM}\s{{0,5}}\)\s{{0,5}},\s{{0,5}}\(\s{{0,5}}{_NUM}\s{{0,5}},"
    rf"\s{{0,5}}{_NUM}\s{{0,5}}\)\s{{0,20}}<\|box_end\|>")
_QWEN_BARE = re.compile(
    rf"\(\s{{0,5}}{_NUM}\s{{0,5}},\s{{0,5}}{_NUM}\s{{0,5}}\)\s{{0,5}},"
    rf"\s{{0,5}}\(\s{{0,5}}{_NUM}\s{{0,5}},\s{{0,5}}{_NUM}\s{{0,5}}\)")
_LABEL_BEFORE = re.compile(r"[^\n;()<>{}\[\]]{0,80}$")
_PALI_TOKENS = re.compile(r"<loc(\d{4})><loc(\d{4})><loc(\d{4})><loc(\d{4})>([^;<]{0,200})")


def _read_tokens(text: str, family: str) -> list[_Item]:
    items: list[_Item] = []
    for m in _QWEN_TOKENS.finditer(text):
        items.append(_Candidate([float(g) for g in m.groups()[1:]], "xyxy_1000", (m.group(1) or "").strip()))
    if not items and family in ("qwen2-vl", "qwen3-vl"):
        for m in _QWEN_BARE.finditer(text):
            before = _LABEL_BEFORE.search(text, max(0, m.start() - 80), m.start())
            label = before.group().strip(" :,-") if before else ""
            items.append(_Candidate([float(g) for g in m.groups()], "xyxy_1000", label))
    for m in _PALI_TOKENS.finditer(text):
        items.append(_Candidate([float(g) for g in m.groups()[:4]], "yxyx_1024", m.group(5).strip()))
    return items[:64]


_NEGATIONS = re.compile(
    r"\b(?:not (?:visible|present|found|shown|seen|there|in (?:the|this) (?:image|picture|photo|frame))"
    r"|can ?not see|can'?t see|could ?n[o']t (?:see|find|locate)|do(?:es)? ?n[o']t (?:see|appear|contain|show)"
    r"|unable to (?:see|find|locate)|there (?:is|are) none|none (?:is|are) (?:visible|present)"
    r"|nothing (?:like|matching|that)|no such)\b")


def says_not_there(text: str, description: str) -> bool:
    """Whether prose plainly says the object is absent ("no red ball", "not visible", "cannot see")."""
    lower = text.lower()[:4000].replace("\u2019", "'")
    if _NEGATIONS.search(lower):
        return True
    wanted = label_words(description)
    for m in re.finditer(r"\bno\s+((?:[a-z]+\s+){0,3}[a-z]+)", lower):
        if label_words(m.group(1)) & wanted:
            return True
    return False


def _box_format_known(box_format: str) -> bool:
    return box_format in BOX_FORMATS


def parse_locate(text: str, box_format: str, width: int, height: int,
                 limits: ValidationLimits = ValidationLimits(), scale: float = 1.0,
                 family: str = "canonical", description: str = "",
                 extract_limits: ExtractLimits = ExtractLimits()) -> LocateAnswer:
    """Parses and validates a locate answer in ``family``'s native format. Never raises.

    Args:
        text: the model's reply.
        box_format: the convention the ``canonical`` family was asked to answer in
            (native families answer in their own, see the module docstring).
        width: width of the image *as sent* to the model.
        height: its height.
        limits: box sanity limits.
        scale: factor from the sent image to the original frame (pixels); 1 when not resized.
        family: the model family (``perception.vlm_families.FAMILIES``).
        description: what was asked for; ranks several labelled boxes.
        extract_limits: hard bounds on the reply.

    Returns:
        A :class:`LocateAnswer`; ``rejected`` says why when the answer is unusable.
    """
    try:
        return _parse_locate(text, box_format, width, height, limits, scale, family, description, extract_limits)
    except Exception as error:  # a parser bug must not crash a tick; the reason names it
        return locate_rejection(f"internal parser error ({type(error).__name__})", text if isinstance(text, str) else "")


def _parse_locate(text, box_format, width, height, limits, scale, family, description,
                  extract_limits) -> LocateAnswer:
    raw = text if isinstance(text, str) else ""
    if family not in FAMILIES:
        return locate_rejection(f"unknown VLM family {family!r}", raw)
    if family == "canonical":
        if not _box_format_known(box_format):
            return locate_rejection(f"unknown box format {box_format!r}", raw)
        convention = box_format
    else:
        convention = FAMILY_JSON_CONVENTION[family]
    extraction: Extraction = extract(text, extract_limits)
    if extraction.problem and not extraction.values:
        return locate_rejection(extraction.problem, raw)
    items: list[_Item] = []
    for value in extraction.values:
        items.extend(_read_json(value, convention))
    items.extend(_read_tokens(extraction.text, family))
    candidates = [i for i in items if isinstance(i, _Candidate)]
    if candidates:
        return _choose(candidates, width, height, limits, scale, description, raw)
    if any(isinstance(i, _NotFound) for i in items):
        return LocateAnswer(found=False, box=None, text=raw)
    refusals = [i for i in items if isinstance(i, _Refusal)]
    if refusals:
        return locate_rejection(refusals[0].reason, raw)
    if extraction.values and not extraction.truncated and not extraction.problem:
        return locate_rejection("JSON in the answer does not fit the locate answer schema", raw)
    clean = not (extraction.truncated or extraction.malformed or extraction.problem)
    if clean and says_not_there(extraction.text, description):
        return LocateAnswer(found=False, box=None, text=raw)
    reason = no_json_reason(extraction)
    if reason.startswith("no JSON"):
        reason = "prose without a box (no JSON answer)"
    return locate_rejection(reason, raw)


def _choose(candidates: list[_Candidate], width: int, height: int, limits: ValidationLimits, scale: float,
            description: str, raw: str) -> LocateAnswer:
    ranked = sorted(range(len(candidates)), key=lambda i: (-label_score(candidates[i].label, description), i))
    first_reason = ""
    for i in ranked:
        candidate = candidates[i]
        try:
            box = _convert(candidate.values, candidate.convention, width, height)
        except ValueError as error:
            box, reason = None, f"cannot map the box back to the {width}x{height} image: {error}"
        else:
            box, reason = validate_box(box, width, height, limits)
        if box is None:
            first_reason = first_reason or reason
            continue
        if scale != 1.0:
            box = Box(box.x1 * scale, box.y1 * scale, box.x2 * scale, box.y2 * scale)
        return LocateAnswer(found=True, box=box, text=raw, label=candidate.label)
    if len(candidates) > 1:
        first_reason = f"none of {len(candidates)} boxes is valid; best-ranked: {first_reason}"
    return locate_rejection(first_reason, raw)


# --------------------------------------------------------------------------- verify answers

#: Keys that may carry the verdict, in the order they are read.
VERDICT_KEYS = ("match", "answer", "verdict", "is_match", "result")
#: Confidence words and the values they stand for.
CONFIDENCE_WORDS = {"very high": 0.95, "high": 0.9, "medium": 0.7, "moderate": 0.7, "low": 0.4, "very low": 0.2}
#: Confidence of a verdict given without one ("medium"); see :func:`parse_verify`.
DEFAULT_CONFIDENCE = 0.7
_YES = frozenset({"yes", "true", "y"})
_NO = frozenset({"no", "false", "n"})
_FIRST_WORD = re.compile(r"[\s*_#>`\"'(\[]*(yes|no)\b[\s.,:;!)\]*_-]*(.*)", re.I | re.S)


def _verdict(value: Any) -> Optional[bool]:
    if isinstance(value, bool):
        return value
    if isinstance(value, str):
        word = value.strip().strip(".!").strip().lower()
        if word in _YES:
            return True
        if word in _NO:
            return False
        m = _FIRST_WORD.match(value[:200])  # "Yes, it is the red ball."
        if m:
            return m.group(1).lower() == "yes"
    return None


def _confidence(value: Any) -> tuple[Optional[float], str]:
    """``(confidence in [0, 1], "")`` or ``(None, reason)``; ``None`` value -> the default."""
    if value is None:
        return DEFAULT_CONFIDENCE, ""
    if isinstance(value, bool):
        return None, "field 'confidence' is true/false, not a number"
    percent = False
    if isinstance(value, str):
        word = value.strip().lower()
        if word in CONFIDENCE_WORDS:
            return CONFIDENCE_WORDS[word], ""
        if word.endswith("%"):
            percent, word = True, word[:-1].strip()
        try:
            value = float(word)
        except ValueError:
            return None, f"field 'confidence' not understood: {value[:40]!r}"
    if not isinstance(value, (int, float)):
        return None, "field 'confidence' missing or not a number"
    try:
        c = float(value)
    except OverflowError:
        return None, "field 'confidence' is not a finite number"
    if not math.isfinite(c):
        return None, "field 'confidence' is not a finite number"
    if percent:
        if 0.0 <= c <= 100.0:
            return c / 100.0, ""
        return None, f"confidence {c:g}% outside [0, 100]"
    if 0.0 <= c <= 1.0:
        return c, ""
    if 10.0 < c <= 100.0:
        return c / 100.0, ""
    return None, f"confidence {c:g} outside [0, 1] (and not a percent above 10)"


def _verify_from_dict(obj: dict, raw: str) -> Optional[VerifyAnswer]:
    present = [k for k in VERDICT_KEYS if k in obj]
    if not present:
        return None
    verdicts = {k: _verdict(obj[k]) for k in present}
    readable = {k: v for k, v in verdicts.items() if v is not None}
    if not readable:
        key = present[0]
        shown = repr(obj[key])[:40]
        return verify_rejection(f"field '{key}' is not true/false or yes/no ({shown})", raw)
    if len(set(readable.values())) > 1:
        said = ", ".join(f"{k}={'yes' if v else 'no'}" for k, v in readable.items())
        return verify_rejection(f"contradictory fields ({said})", raw)
    match = next(iter(readable.values()))
    confidence, reason = _confidence(obj.get("confidence"))
    if confidence is None:
        return verify_rejection(reason, raw)
    words = obj.get("reason", obj.get("explanation", ""))
    if not isinstance(words, str):
        words = str(words)[:500]
    return VerifyAnswer(match=match, confidence=confidence, reason=words[:500], text=raw)


def parse_verify(text: str, extract_limits: ExtractLimits = ExtractLimits()) -> VerifyAnswer:
    """Parses and validates a verify answer. Never raises.

    Accepted, in this order:

    * The first JSON object (or object in a list) with a verdict key: ``match``, ``answer``,
      ``verdict``, ``is_match`` or ``result``. A verdict is a boolean, the string
      yes/no/true/false (any case, trailing ``.``/``!`` ignored) or a string whose first
      word is yes or no ("Yes, it is red"). Several verdict keys that
      disagree are contradictory and rejected; unreadable ones beside a readable one are
      ignored.
    * ``confidence``: a number in [0, 1]; a number in (10, 100] is a percent (``90`` ->
      0.9); a string ``"0.9"`` or ``"90%"``; the words very high/high/medium (or
      moderate)/low/very low = 0.95/0.9/0.7/0.4/0.2. A number in (1, 10] is rejected: it
      reads as well on a 0-10 scale as a tiny percent. Missing or null -> 0.7
      (:data:`DEFAULT_CONFIDENCE`).
    * Plain text whose first word is yes or no ("Yes.", "No, it is blue.") -> that
      verdict with the default confidence; the rest of the text is the reason.

    Why a stated-less verdict gets 0.7, above the verify leaf's default 0.6 threshold: most
    open VLMs answer the yes/no they are asked for but skip or invent the number, and a
    VLM's stated confidence is not calibrated anyway; a default below the threshold would
    make such a model unable to ever confirm. The verdict is still voted on and grounded
    before a mission trusts it, and a mission that wants a *stated* high confidence sets
    ``min_confidence`` above 0.7.

    Everything else is a rejection with a reason: no verdict ("maybe"), a confidence
    outside [0, 1] after the mapping, contradictory fields, truncated or deep JSON, prose.
    """
    try:
        return _parse_verify(text, extract_limits)
    except Exception as error:  # a parser bug must not crash a tick; the reason names it
        return verify_rejection(f"internal parser error ({type(error).__name__})", text if isinstance(text, str) else "")


def _parse_verify(text, extract_limits) -> VerifyAnswer:
    raw = text if isinstance(text, str) else ""
    extraction = extract(text, extract_limits)
    if extraction.problem and not extraction.values:
        return verify_rejection(extraction.problem, raw)
    saw_object = False
    for value in extraction.values:
        objects = [value] if isinstance(value, dict) else [v for v in value if isinstance(v, dict)][:8]
        for obj in objects:
            saw_object = True
            answer = _verify_from_dict(obj, raw)
            if answer is not None:
                return answer
    m = _FIRST_WORD.match(extraction.text[:2000])
    if m:
        rest = m.group(2).strip()
        return VerifyAnswer(match=m.group(1).lower() == "yes", confidence=DEFAULT_CONFIDENCE, reason=rest[:500],
                            text=raw)
    if saw_object and not extraction.truncated:
        return verify_rejection("field 'match' missing or not true/false", raw)
    return verify_rejection(no_json_reason(extraction), raw)


def extract_json_object(text: str) -> tuple[Optional[dict], str]:
    """The first JSON object in a model's reply (bare, fenced, after reasoning), within the hard bounds.

    Returns:
        ``(object, "")`` or ``(None, reason)``.
    """
    extraction = extract(text)
    for value in extraction.values:
        if isinstance(value, dict):
            return value, ""
    if extraction.values and not extraction.problem and not extraction.truncated:
        return None, "no JSON object in the answer (only lists or values)"
    return None, no_json_reason(extraction)
