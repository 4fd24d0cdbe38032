"""Reading a VLM's answer to the open question "what is this object?" (see :func:`parse_describe`).

Why: the answer is free text from a model, and models answer an open question every way
they can: the JSON asked for, JSON under other keys, a sentence, markdown ``**Colour:**``
lines, a caption (PaliGemma), a refusal. All of them name the same two things or fail to:
the main object's colour and kind. This module finds those two in any of those shapes
(``perception.vlm.attributes`` reads the words); an answer that cannot be read at all is a
rejection with a reason, never an exception.
"""

from __future__ import annotations

import re
from typing import Any, Optional

from perception.vlm.answers import DescribeAnswer, describe_rejection
from perception.vlm.attributes import COLOURS, Attributes, drop_negated, hedged, read_answer, tokens
from perception.vlm.extract import ExtractLimits, extract

#: Keys that may carry the kind (compared without case, spaces or punctuation).
KIND_KEYS = ("object", "kind", "type", "class", "category", "label", "name", "item", "thing", "objecttype",
             "objectname", "objectkind", "mainobject", "what")
#: Keys that may carry the colour.
COLOUR_KEYS = ("colour", "color", "maincolour", "maincolor", "colours", "colors", "dominantcolour",
               "dominantcolor", "primarycolour", "primarycolor", "objectcolour", "objectcolor")
#: Keys whose value is a sentence to read as free text.
TEXT_KEYS = ("description", "caption", "answer", "text", "response", "summary")
#: Field values that mean "not known": the field is missing, not a hedge about the rest.
MISSING = frozenset({"unknown", "unclear", "none", "n/a", "na", "null", "not sure", "uncertain", "?", "-", ""})

_FIELD_LINE = re.compile(r"^[\s*_#>`|\-•]*([A-Za-z][A-Za-z _]{0,24}?)[\s*_`]*[:=]\s*(.+?)\s*$")
_MARKUP = re.compile(r"[*_`#|]+")


def _norm_key(key: Any) -> str:
    return re.sub(r"[^a-z]", "", str(key).lower())[:40]


def _text(value: Any) -> Optional[str]:
    """A field's value as text: a string, or strings in a list; None for anything else."""
    if isinstance(value, str):
        return value[:300]
    if isinstance(value, list):
        parts = [v for v in value[:8] if isinstance(v, str)]
        return " and ".join(parts)[:300] if parts else None
    return None


def _missing(text: str) -> bool:
    return _MARKUP.sub("", text).strip().strip(".").strip().lower() in MISSING


def _first(fields: dict[str, Any], keys: tuple[str, ...]) -> Optional[str]:
    for key in keys:
        text = _text(fields.get(key))
        if text is not None:
            return text
    return None


def attributes_from_fields(obj: dict) -> Optional[Attributes]:
    """What a dict of named fields says (JSON keys or ``Key: value`` lines); None if it has none.

    The kind comes from the first kind field, the colours from the first colour field (or
    from the kind field, as in ``{"label": "blue ball"}``); a field saying "unknown" is a
    missing field. A dict with only a sentence field (``description``, ``caption``,
    ``answer``, ...) is read as free text.
    """
    fields = {_norm_key(k): v for k, v in list(obj.items())[:32]}
    kind_text, colour_text = _first(fields, KIND_KEYS), _first(fields, COLOUR_KEYS)
    if kind_text is None and colour_text is None:
        sentence = _first(fields, TEXT_KEYS)
        return read_answer(sentence) if sentence is not None else None
    said = read_answer(kind_text) if kind_text is not None and not _missing(kind_text) else Attributes()
    colours = said.colours
    words = set(said.words)
    if colour_text is not None and not _missing(colour_text):
        raw = tokens(colour_text)
        named = drop_negated(raw)
        colours = frozenset(COLOURS[w] for w in named if w in COLOURS)
        words |= {w for w in named if w}
        if not colours and hedged(raw):
            return Attributes(frozenset(), said.kind, "", True, frozenset(words))
    return Attributes(frozenset(colours), said.kind, "", said.hedged, frozenset(words))


def field_lines(text: str) -> dict[str, str]:
    """``Key: value`` lines of a reply (markdown emphasis, bullets and table bars ignored),
    for the keys this module knows."""
    known = set(KIND_KEYS) | set(COLOUR_KEYS) | set(TEXT_KEYS)
    out: dict[str, str] = {}
    for line in text.splitlines()[:40]:
        m = _FIELD_LINE.match(line)
        if m is None:
            continue
        key = _norm_key(m.group(1))
        if key in known and key not in out:
            out[key] = _MARKUP.sub("", m.group(2)).strip()
    return out


def parse_describe(text: Any, extract_limits: ExtractLimits = ExtractLimits()) -> DescribeAnswer:
    """Reads an answer to the open question. Never raises.

    Tried in this order, the first that names something wins:

    * JSON objects (bare, fenced, after reasoning, in a list): kind under ``object``,
      ``kind``, ``type``, ``label``, ``name``, ...; colour under ``colour``/``color``
      (a string or a list of strings); or a sentence under ``description``, ``caption``,
      ``answer``, ... An object that names nothing (an echoed template, a verify answer)
      is skipped.
    * ``Key: value`` lines, markdown or not (``**Colour:** blue``).
    * The whole reply as free text (a sentence, a caption), by
      :func:`perception.vlm.attributes.read_answer`.

    A reply that names nothing, or hedges ("I can't tell"), is *read* (``said`` empty or
    hedged): it is vague, which the evidence rule counts as unsure. Rejected: a reply past
    the hard bounds, empty, or truncated or malformed JSON with nothing else in it.
    """
    try:
        return _parse_describe(text, extract_limits)
    except Exception as error:  # a parser bug must not crash a tick; the reason names it
        return describe_rejection(f"internal parser error ({type(error).__name__})",
                                  text if isinstance(text, str) else "")


def _parse_describe(text: Any, extract_limits: ExtractLimits) -> DescribeAnswer:
    raw = text if isinstance(text, str) else ""
    extraction = extract(text, extract_limits)
    if extraction.problem and not extraction.values:
        return describe_rejection(extraction.problem, raw)
    for value in extraction.values:
        if isinstance(value, dict):
            objects = [value]
        elif isinstance(value, list):
            objects = [v for v in value if isinstance(v, dict)][:8]
        else:
            objects = []
        for obj in objects:
            said = attributes_from_fields(obj)
            if said is not None and not said.empty:
                return DescribeAnswer(said=said, text=raw)
    lines = field_lines(extraction.text)
    if lines:
        said = attributes_from_fields(lines)
        if said is not None and not said.empty:
            return DescribeAnswer(said=said, text=raw)
    if not extraction.text.strip():
        return describe_rejection("empty answer", raw)
    if not extraction.values and extraction.text.lstrip().startswith(("{", "[")) and \
            (extraction.truncated or extraction.malformed):
        return describe_rejection("malformed JSON (truncated or invalid) and nothing else in the answer", raw)
    return DescribeAnswer(said=read_answer(extraction.text), text=raw)
