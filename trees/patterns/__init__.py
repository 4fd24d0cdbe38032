"""The hybrid YOLO + VLM mission patterns: one module each, registered by name.

Why: the fast detector knows fixed classes, the slow VLM knows words. How to combine them is
the design choice of a mission, so each pattern is one small module sharing the Search,
Approach and Verify subtrees, registered by name (:mod:`trees.patterns.registry`), and
:mod:`trees.patterns.build` builds any of them the same way (perception beside the body,
inside the mission's budget):

* ``sequential`` (default): YOLO candidates, each judged by the VLM, verified close up.
* ``parallel``: YOLO and VLM locate side by side, merged by world position.
* ``adaptive``: VLM search -> YOLO approach -> VLM verify, the phase kept by a state machine.
* ``yolo_only`` (baseline): no semantics; it stops at the first ``base_class`` object.
* ``vlm_only`` (baseline): stop-and-look VLM locate, drive to the sighting, VLM verify.

When no ``base_class`` is given and the query names none of the detector's classes
(``perception.vocabulary``), every VLM pattern falls back to ``vlm_only``. A new pattern is
a module with a ``build(context) -> PatternTree`` registered with
:func:`~trees.patterns.registry.register`; its settings are
:class:`~trees.patterns.settings.PatternSettings`.
"""

from __future__ import annotations

from trees.patterns.registry import PatternSpec, get_pattern, pattern_names, register, resolve_pattern
from trees.patterns.settings import PatternSettings
from trees.patterns.context import PatternContext, PatternTree
from trees.patterns.build import build_pattern
from trees.patterns import sequential, parallel, adaptive, yolo_only, vlm_only  # noqa: E402,F401  (register, in order)
from trees.patterns.common import vlm_scan_rate

#: The built-in patterns' names (the registry may hold more: :func:`pattern_names`).
PATTERNS = pattern_names()

__all__ = ["PATTERNS", "PatternContext", "PatternSettings", "PatternSpec", "PatternTree", "build_pattern",
           "get_pattern", "pattern_names", "register", "resolve_pattern", "vlm_scan_rate"]
