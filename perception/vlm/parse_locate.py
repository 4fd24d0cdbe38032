"""Reading a VLM's answer to "find <description>": each family's native box format.

Why: the model's text is *input data*. Real VLMs answer grounding questions in the format
they were trained on, whatever the prompt asked (``perception.vlm.families``), they drift
between formats, they wrap answers in fences, prose and ``<think>`` blocks, and they
sometimes break. Everything here turns a reply into a :class:`LocateAnswer`; anything unusable becomes a rejection with a reason, counted by the
client, never an exception and never a move.

Locate, per family (``family`` argument), in pixels of the image *as sent*:

* ``canonical``: ``{"found": true, "box": [a, b, c, d]}`` in the configured box convention
  (:data:`BOX_FORMATS`); ``{"found": false}`` is a not-found.
* ``qwen2.5-vl``: ``[{"bbox_2d": [x1, y1, x2, y2], "label": ...}]`` (often fenced) or one
  such object, in absolute pixels of the *processor-resized* image
  (:func:`perception.vlm.families.smart_resize`, factor 28), mapped back by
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

Verify answers are read by :mod:`perception.vlm.parse_verify`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any, Iterable, Union

from perception.types import Box
from perception.vlm.answers import LocateAnswer, locate_rejection
from perception.vlm.boxes import ValidationLimits, convert_to_pixels, finite_numbers, validate_box
from perception.vlm.extract import ExtractLimits, Extraction, extract, no_json_reason
from perception.vlm.families import BOX_FORMATS, FAMILIES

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


def _box_item(raw: object, box_key: str, convention: str, obj: dict) -> _Item:
    """The candidate a box field holds, or why it is refused."""
    values = finite_numbers(raw, 4)
    if values is None:
        return _Refusal(f"field '{box_key}' is not a list of four finite numbers")
    return _Candidate(values, convention, _label_of(obj))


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
        yield _box_item(raw, box_key, convention, obj)
        return
    if box_key is not None:
        raw = obj[box_key]
        yield _NotFound() if raw is None or raw == [] else _box_item(raw, box_key, convention, obj)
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
        family: the model family (``perception.vlm.families.FAMILIES``).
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
            box = convert_to_pixels(candidate.values, candidate.convention, width, height)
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
