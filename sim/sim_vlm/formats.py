"""Simulated answers written the way each model family writes them (SIMULATION).

Why: the simulated VLM must exercise the same parser as a real one, so its answers come in
each family's native format (``perception.vlm.families``): canonical JSON, Qwen's
``bbox_2d`` and box tokens, Gemini's ``box_2d``, PaliGemma's ``<loc>`` tokens, verify
answers in the shapes real models use, at the rates of :data:`VERIFY_SHAPES`, and answers
to the open question as JSON, a sentence, markdown lines or a caption, at the rates of
:data:`DESCRIBE_SHAPES`.
"""

from __future__ import annotations

import json

from perception.types import Box
from perception.vlm.boxes import pixels_to_box_values
from perception.vlm.families import smart_resize

#: The box convention closest to each family's native answer (``box_format`` attribute; the
#: family, not this, decides how an answer is parsed; PaliGemma's grid is really 0-1023).
NATIVE_BOX_FORMATS = {"qwen2.5-vl": "xyxy_pixels", "qwen2-vl": "xyxy_1000", "qwen3-vl": "xyxy_1000",
                      "gemini": "yxyx_1000", "paligemma": "yxyx_1000"}

#: The realistic verify answer shapes and how often each comes (documented rates; the first
#: is the JSON we prompt for, the others what real models also say).
VERIFY_SHAPES = (("json", 0.72), ("percent", 0.08), ("word", 0.05), ("answer", 0.08), ("text", 0.07))


def box_text(box_format: str, box: Box, width: int, height: int) -> list:
    """A box as a model writes it in ``box_format``: three decimals when normalised, else integers."""
    values = pixels_to_box_values(box, box_format, width, height)
    if box_format == "xyxy_norm":
        return [round(v, 3) for v in values]
    return [int(round(v)) for v in values]


def native_locate(family: str, box_format: str, boxes: list[Box], label: str, width: int, height: int,
                  style: float = 0.0) -> str:
    """A locate answer in ``family``'s format for ``boxes`` (pixels of a
    ``width`` x ``height`` image); ``style`` in [0, 1) picks the variant (fence, prose,
    token or JSON form, one object or a list)."""
    if family == "canonical":
        if not boxes:
            text = json.dumps({"found": False, "box": None})
        else:
            text = json.dumps({"found": True, "box": box_text(box_format, boxes[0], width, height)})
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


#: The realistic answer shapes to the open question and how often each comes (documented
#: rates; the first is the JSON we prompt for, the others what chat models also write).
DESCRIBE_SHAPES = (("json", 0.6), ("sentence", 0.15), ("markdown", 0.1), ("label", 0.08), ("caption", 0.07))


def kind_noun(cls: str) -> str:
    """The words a model uses for an object class ("sports ball" is "a ball")."""
    return "ball" if cls == "sports ball" else cls


def native_describe(colour: str, cls: str, shape: float, fence: float = 0.0, family: str = "canonical") -> str:
    """An answer to the open question naming ``colour`` and ``cls``, in one of the shapes of
    :data:`DESCRIBE_SHAPES` (``shape`` in [0, 1) picks it by those rates); PaliGemma writes
    a short caption."""
    noun = kind_noun(cls)
    if family == "paligemma":
        return f"a {colour} {noun} on the floor"
    cumulative, chosen = 0.0, DESCRIBE_SHAPES[-1][0]
    for name, rate in DESCRIBE_SHAPES:
        cumulative += rate
        if shape < cumulative:
            chosen = name
            break
    if chosen == "json":
        text = json.dumps({"object": noun, "color" if fence < 0.3 else "colour": colour})
        return f"```json\n{text}\n```" if fence > 0.8 else text
    if chosen == "sentence":
        return f"The main object is a {colour} {noun}."
    if chosen == "markdown":
        return f"**Object:** {noun}\n**Colour:** {colour}"
    if chosen == "label":
        return json.dumps({"label": f"{colour} {noun}"})
    return f"A {colour} {noun} on a grey floor."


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
