"""Reading a VLM's answer: one import for the answer types, the box conventions and both parsers.

Why: the model's text is *input data* (see :mod:`perception.vlm_parse_locate` for each
family's native locate format and :func:`perception.vlm_parse_verify.parse_verify` for the
verify variants). The concepts live in their own modules; this one keeps the names callers
already import:

* :mod:`perception.vlm_answers`: :class:`LocateAnswer`, :class:`VerifyAnswer`, rejections.
* :mod:`perception.vlm_boxes`: box conventions to pixels and back, :func:`validate_box`.
* :mod:`perception.vlm_parse_locate`: :func:`parse_locate`, label ranking, "not there" prose.
* :mod:`perception.vlm_parse_verify`: :func:`parse_verify`, :func:`extract_json_object`.
"""

from __future__ import annotations

from perception.vlm_answers import LocateAnswer, VerifyAnswer, locate_rejection, verify_rejection
from perception.vlm_boxes import (ValidationLimits, box_to_pixels, finite_numbers, pixels_to_box_values,
                                  pixels_to_qwen_resized, qwen_resized_to_pixels, validate_box)
from perception.vlm_families import BOX_FORMATS, FAMILIES, MODEL_BOX_PRESETS, box_format_for_model, smart_resize
from perception.vlm_parse_locate import (BOX_KEYS, FAMILY_JSON_CONVENTION, LABEL_KEYS, label_score, label_words,
                                         parse_locate, says_not_there)
from perception.vlm_parse_verify import (CONFIDENCE_WORDS, DEFAULT_CONFIDENCE, VERDICT_KEYS, extract_json_object,
                                         parse_verify)

__all__ = [
    "BOX_FORMATS", "BOX_KEYS", "CONFIDENCE_WORDS", "DEFAULT_CONFIDENCE", "FAMILIES", "FAMILY_JSON_CONVENTION",
    "LABEL_KEYS", "LocateAnswer", "MODEL_BOX_PRESETS", "VERDICT_KEYS", "ValidationLimits", "VerifyAnswer",
    "box_format_for_model", "box_to_pixels", "extract_json_object", "finite_numbers", "label_score", "label_words",
    "locate_rejection", "parse_locate", "parse_verify", "pixels_to_box_values", "pixels_to_qwen_resized",
    "qwen_resized_to_pixels", "says_not_there", "smart_resize", "validate_box", "verify_rejection",
]
