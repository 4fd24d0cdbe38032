"""One line for a JSON Schema error: where in the document, and what is wrong there.

Why: scenario files and suite files are both checked with ``jsonschema``, and both the
``treehound run`` and ``treehound eval`` command lines print a bad file's error as one
line and exit 2. ``jsonschema``'s own messages span lines when a value is large and name
no field. This module says once how a :class:`jsonschema.ValidationError` becomes
``<field>: <what is wrong>``: which error of many is reported (``best_match``), how its
path is written (``objects[0].color``), how unknown fields are listed; each file format
says what its root is called and how it words the rest.
"""

from __future__ import annotations

from typing import Any, Callable, Iterable, Optional

import jsonschema


def field_path(parts: Iterable[Any], root: str) -> str:
    """A path into a document as a reader writes it: ``worlds[0].generate.seeds``.

    Args:
        parts: keys and list indices from the document's root (``error.absolute_path``).
        root: what to say when the path is empty (the document itself).

    Returns:
        The dotted path, or ``root``.
    """
    path = ""
    for part in parts:
        path += f"[{part}]" if isinstance(part, int) else (f".{part}" if path else str(part))
    return path or root


def default_body(error: jsonschema.ValidationError) -> str:
    """``jsonschema``'s own message for an error (``'name' is a required property``)."""
    return error.message


def one_line(error: jsonschema.ValidationError, where: Callable[[jsonschema.ValidationError], str],
             body: Callable[[jsonschema.ValidationError], str] = default_body,
             key_text: Callable[[Any], str] = str, shown: Optional[int] = None) -> str:
    """One readable line for a schema error: ``<where>: <what is wrong>``.

    Unknown fields (``additionalProperties: false``) are listed beside the allowed ones; an
    error whose sub-errors (``oneOf``, ``anyOf``) lie deeper in the document is reported by
    its deepest sub-error; any other error is worded by ``body``.

    Args:
        error: the error to report (as :func:`first_error` picks it).
        where: the field an error is about, as a reader writes it.
        body: the words for an error that is neither of the above.
        key_text: how an unknown field's key is written.
        shown: the most unknown fields listed (``...`` stands for the rest); None lists all.

    Returns:
        The line, without a newline when ``where``, ``body`` and ``key_text`` give none.
    """
    if error.validator == "additionalProperties":
        allowed = sorted(error.schema.get("properties", {}))
        extra = sorted(key_text(k) for k in error.instance if k not in allowed)
        listed = ", ".join(extra if shown is None else extra[:shown])
        if shown is not None and len(extra) > shown:
            listed += ", ..."
        return f"{where(error)}: unknown field(s) {listed} (allowed: {', '.join(allowed)})"
    if error.context:
        deepest = max(error.context, key=lambda e: len(e.absolute_path))
        if len(deepest.absolute_path) > len(error.absolute_path):
            return one_line(deepest, where, body, key_text, shown)
    return f"{where(error)}: {body(error)}"


def first_error(validator: jsonschema.protocols.Validator, instance: Any) -> Optional[jsonschema.ValidationError]:
    """The most relevant of an instance's schema errors (``jsonschema.exceptions.best_match``).

    Args:
        validator: the validator of the document's schema.
        instance: the parsed document.

    Returns:
        The error to report, or None when the document is valid.
    """
    return jsonschema.exceptions.best_match(validator.iter_errors(instance))
