"""Reading a VLM's answer to "is this <description>?" (see :func:`parse_verify` for each variant).

Why: the model's text is *input data*. Verdicts come as JSON under several keys, as
booleans or yes/no words, with a confidence as a number, a percent or a word, or as plain
prose that starts with yes or no; anything else becomes a rejection with a reason, never an
exception and never a move.
"""

from __future__ import annotations

import math
import re
from typing import Any, Optional

from perception.vlm.answers import VerifyAnswer, verify_rejection
from perception.vlm.extract import ExtractLimits, extract, no_json_reason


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
