"""Finding the JSON in a model's reply, with hard bounds: the reply is untrusted input.

Why: a VLM's reply is text from a network peer. Real replies wrap the answer in code
fences, prose, echoed format examples and ``<think>`` reasoning; broken ones are
truncated, nested a thousand levels deep or a megabyte long. The extractor must find the
answer in the first kind and reject the second kind *quickly and with a reason*, never with
an exception (``json`` raises ``RecursionError`` on deep nesting and ``ValueError`` on a
5000-digit integer) and never in time that grows with the square of the reply.

How: reasoning blocks are cut out in one pass; a bracket pass (string-aware, linear)
measures the nesting depth (a reply nested far past the limit is refused unread) and
whether the reply ends inside an open value; then every
``{`` or ``[`` outside an already decoded value is tried with the C JSON decoder, in order,
and each balanced value it decodes is a *candidate* (objects and lists, fenced or bare).
An echoed example such as ``{"found": true, "box": [a, b, c, d]}`` is not JSON and is
skipped; prose braces before the answer only cost a failed attempt. The schema decides
later which candidate is the answer (``perception.vlm.parse_locate``,
``perception.vlm.parse_verify``).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class ExtractLimits:
    """Hard bounds on what the extractor reads.

    Args:
        max_chars: a longer reply is rejected unread (answers are tens of characters; a
            list of a few boxes is hundreds).
        max_depth: deeper bracket nesting is rejected (answers nest 3 levels).
        max_candidates: decoded JSON values kept, in order of appearance.
        max_attempts: ``{``/``[`` positions tried with the decoder (bounds the work on
            replies full of brackets).
    """

    max_chars: int = 64 * 1024
    max_depth: int = 20
    max_candidates: int = 32
    max_attempts: int = 256


@dataclass(frozen=True)
class Extraction:
    """What the extractor found.

    Args:
        text: the reply without its reasoning blocks (what token and prose readers read).
        values: the decoded JSON candidates, in order of appearance.
        problem: why nothing (more) could be read: ``""``, or a reason such as
            ``"answer too long ..."``, ``"JSON nested deeper than 20 levels"``.
        truncated: the reply ends inside an open JSON value.
        malformed: some ``{``/``[`` began something that is not valid JSON.
    """

    text: str
    values: list[Any] = field(default_factory=list)
    problem: str = ""
    truncated: bool = False
    malformed: bool = False


_THINK_OPEN, _THINK_CLOSE = "<think>", "</think>"
_SPECIAL = re.compile(r'[\[\]{}"\\]')
_OPENER = re.compile(r"[\[{]")
_PAIRS = {"]": "[", "}": "{"}
#: Bracket nesting this many times ``max_depth`` is refused before any decoding.
HARD_DEPTH_FACTOR = 10


def strip_think(text: str) -> tuple[str, bool]:
    """Removes ``<think>...</think>`` blocks.

    A reply whose template opened the block in the prompt starts mid-thought and only
    closes it: everything up to that first ``</think>`` is dropped too. A block that never
    closes (the token budget ran out while reasoning) drops the rest of the reply: draft
    JSON inside a thought is not an answer.

    Returns:
        ``(text without reasoning, True if a block never closed)``. Linear in the length.
    """
    lower = text.lower()
    first_open, first_close = lower.find(_THINK_OPEN), lower.find(_THINK_CLOSE)
    pos = 0
    if first_close >= 0 and (first_open < 0 or first_close < first_open):
        pos = first_close + len(_THINK_CLOSE)
    parts = []
    while True:
        start = lower.find(_THINK_OPEN, pos)
        if start < 0:
            parts.append(text[pos:])
            return "".join(parts), False
        parts.append(text[pos:start])
        end = lower.find(_THINK_CLOSE, start + len(_THINK_OPEN))
        if end < 0:
            return "".join(parts), True
        pos = end + len(_THINK_CLOSE)


def bracket_structure(text: str, max_depth: int) -> tuple[int, bool]:
    """``(deepest nesting seen, ends inside an open bracket)``, stopping once past ``max_depth``.

    This bounds the decoder: it never meets a value deeper than ``max_depth``, so neither
    Python's recursion limit nor the C stack is ever approached.

    Quotes only open strings inside brackets (prose apostrophes and quotes outside JSON are
    prose), backslashes escape inside strings, and a closing bracket that does not match
    resets the stack (it was prose). Visits only bracket, quote and backslash characters.
    """
    stack: list[str] = []
    in_string = False
    skip_to = -1
    deepest = 0
    for m in _SPECIAL.finditer(text):
        i = m.start()
        if i < skip_to:
            continue
        c = m.group()
        if in_string:
            if c == "\\":
                skip_to = i + 2
            elif c == '"':
                in_string = False
            continue
        if c in "[{":
            stack.append(c)
            if len(stack) > deepest:
                deepest = len(stack)
                if deepest > max_depth:
                    return deepest, True
        elif c in "]}":
            if stack and stack[-1] == _PAIRS[c]:
                stack.pop()
            else:
                stack.clear()
        elif c == '"' and stack:
            in_string = True
    return deepest, bool(stack)


def value_depth(value: Any, limit: int) -> int:
    """Nesting depth of a decoded value (iterative; stops counting past ``limit``)."""
    deepest = 0
    todo = [(value, 1)]
    while todo:
        item, depth = todo.pop()
        if isinstance(item, (list, dict)):
            if depth > deepest:
                deepest = depth
                if deepest > limit:
                    return deepest
            children = item.values() if isinstance(item, dict) else item
            todo.extend((child, depth + 1) for child in children)
    return deepest


def extract(text: Any, limits: ExtractLimits = ExtractLimits()) -> Extraction:
    """Every balanced JSON value in a reply, within the hard bounds. Never raises.

    Args:
        text: the model's reply (anything that is not a string is an empty answer).
        limits: the bounds.

    Returns:
        An :class:`Extraction`; ``problem`` is set when the reply was rejected unread or
        reading stopped early.
    """
    if not isinstance(text, str):
        return Extraction(text="", problem="empty answer")
    if len(text) > limits.max_chars:
        return Extraction(text="", problem=f"answer too long ({len(text)} characters > {limits.max_chars})")
    text, unclosed_think = strip_think(text)
    if unclosed_think and not text.strip():
        return Extraction(text="", problem="reasoning never finished (unclosed <think> block, no answer)")
    too_deep = f"JSON nested deeper than {limits.max_depth} levels"
    # Prose can leave a few brackets open, so only a structure far past the limit is refused
    # unread; within that, each decoded value is measured on its own.
    deepest, open_at_end = bracket_structure(text, HARD_DEPTH_FACTOR * limits.max_depth)
    if deepest > HARD_DEPTH_FACTOR * limits.max_depth:
        return Extraction(text=text, problem=too_deep, truncated=open_at_end)
    decoder = json.JSONDecoder()
    values: list[Any] = []
    problem, malformed, deep = "", False, False
    pos, attempts = 0, 0
    while True:
        m = _OPENER.search(text, pos)
        if m is None:
            break
        start = m.start()
        attempts += 1
        if attempts > limits.max_attempts:
            problem = f"more than {limits.max_attempts} JSON-like fragments in the answer"
            break
        try:
            value, end = decoder.raw_decode(text, start)
        except RecursionError:
            deep = True
            break
        except ValueError:  # JSONDecodeError, and int() refusing thousands of digits
            malformed = True
            pos = start + 1
            continue
        pos = end
        if value_depth(value, limits.max_depth) > limits.max_depth:
            deep = True
            continue
        values.append(value)
        if len(values) >= limits.max_candidates:
            if _OPENER.search(text, end) is not None:
                problem = f"more than {limits.max_candidates} JSON values in the answer"
            break
    if deep:
        problem = too_deep
    return Extraction(text=text, values=values, problem=problem, truncated=open_at_end, malformed=malformed)


def no_json_reason(extraction: Extraction) -> str:
    """Why an extraction gave no usable JSON, in words (for a rejection)."""
    if extraction.problem:
        return extraction.problem
    if not extraction.text.strip():
        return "empty answer"
    if extraction.truncated:
        return "malformed JSON (truncated: the answer ends inside an open JSON value)"
    if extraction.malformed:
        return "malformed JSON (invalid: not parseable)"
    return "no JSON object in the answer (prose)"
