"""The pattern registry: patterns by name.

Why: a pattern is a design choice (how the detector and the VLM share the work), and adding
one should mean writing one module and registering it, not editing an if-chain. Each pattern
module registers a :class:`PatternSpec` whose ``build`` turns a
``trees.patterns.context.PatternContext`` into a ``PatternTree``; ``trees.patterns.build``
makes any of them a mission the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Optional

from perception.vlm.client import Vlm


@dataclass(frozen=True)
class PatternSpec:
    """A registered pattern.

    Attributes:
        name: its name (``--pattern``, a suite's ``patterns:``).
        build: the factory, ``trees.patterns.context.PatternContext -> PatternTree`` (typed
            loosely here: the registry sits below the context, whose settings check their
            pattern's name against it).
        uses_vlm: it cannot run without a VLM.
        needs_class: it needs a detector class (``base_class``); a pattern that uses the VLM
            falls back to ``vlm_only`` when the query names none.
        verifies: its success is a VLM verification (memory-first needs that to remember).
        seen_range_setting: the setting that gives its seen map's range (``search: explore``):
            where its searching sensor notices the object.
    """

    name: str
    build: Callable[[Any], Any]
    uses_vlm: bool = True
    needs_class: bool = True
    verifies: bool = True
    seen_range_setting: str = "seen_range_m"


_REGISTRY: dict[str, PatternSpec] = {}

#: Where a VLM pattern goes when the query names no detector class.
FALLBACK = "vlm_only"


def register(spec: PatternSpec) -> PatternSpec:
    """Adds ``spec`` to the registry (a later registration under the same name replaces it)."""
    _REGISTRY[spec.name] = spec
    return spec


def pattern_names() -> tuple[str, ...]:
    """The registered patterns, in registration order."""
    import trees.patterns  # noqa: F401  (the built-in patterns register on import)

    return tuple(_REGISTRY)


def check_pattern_name(name: Any) -> str:
    """Returns ``name`` if it is a registered pattern.

    Raises:
        ValueError: ``"unknown pattern 'x' (known: sequential, ...)"``.
    """
    known = pattern_names()
    if not isinstance(name, str) or name not in known:
        raise ValueError(f"unknown pattern {name!r} (known: {', '.join(known)})")
    return name


def get_pattern(name: str) -> PatternSpec:
    """The registered pattern ``name``.

    Raises:
        ValueError: unknown name (see :func:`check_pattern_name`).
    """
    return _REGISTRY[check_pattern_name(name)]


def resolve_pattern(name: str, vlm: Optional[Vlm], base_class: Optional[str], query: Optional[str]) -> PatternSpec:
    """The pattern that will run: ``name``, or :data:`FALLBACK` when the query names no class.

    Raises:
        ValueError: unknown pattern, a pattern that needs a VLM without one, or one that
            needs a detector class and cannot fall back.
    """
    spec = get_pattern(name)
    if spec.uses_vlm and vlm is None:
        raise ValueError(f"the {spec.name} pattern needs a VLM (run with --vlm sim or --vlm openai)")
    if base_class is None and spec.needs_class:
        if not spec.uses_vlm:
            raise ValueError(f"{spec.name} needs a detector class; {query!r} names none")
        spec = get_pattern(FALLBACK)
    return spec
