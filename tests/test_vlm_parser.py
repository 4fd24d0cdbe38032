"""The VLM answer parser and validator: every bad answer is a rejection with a reason."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.types import Box
from perception.vlm import (BOX_FORMATS, box_format_for_model, box_to_pixels, extract_json_object, parse_locate,
                            parse_verify, pixels_to_box_values)

W, H = 320, 240


@pytest.mark.parametrize("box_format, values", [
    ("xyxy_norm", [0.25, 0.5, 0.5, 0.75]),
    ("xyxy_1000", [250, 500, 500, 750]),
    ("yxyx_1000", [500, 250, 750, 500]),
    ("xyxy_pixels", [80, 120, 160, 180]),
])
def test_each_box_convention(box_format, values):
    answer = parse_locate(f'{{"found": true, "box": {values}}}', box_format, W, H)
    assert answer.ok and answer.found
    assert (answer.box.x1, answer.box.y1, answer.box.x2, answer.box.y2) == pytest.approx((80, 120, 160, 180))


def test_roundtrip_of_conventions():
    box = Box(10, 20, 110, 90)
    for fmt in BOX_FORMATS:
        back = box_to_pixels(pixels_to_box_values(box, fmt, W, H), fmt, W, H)
        assert (back.x1, back.y1, back.x2, back.y2) == pytest.approx((10, 20, 110, 90))


def test_model_presets():
    assert box_format_for_model("google/gemma-3-27b-it") == "yxyx_1000"
    assert box_format_for_model("Qwen/Qwen2.5-VL-7B-Instruct") == "xyxy_pixels"
    assert box_format_for_model("gpt-4o") == "xyxy_norm"
    assert box_format_for_model("something-new") == "xyxy_norm"


def test_code_fence_and_not_found():
    assert parse_locate('```json\n{"found": false, "box": null}\n```', "xyxy_norm", W, H) .found is False
    answer = parse_locate('Sure! {"found": true, "box": [0.1, 0.1, 0.3, 0.4]} hope that helps', "xyxy_norm", W, H)
    assert answer.ok and answer.found


@pytest.mark.parametrize("text, reason", [
    ("I see a red ball on the left.", "prose"),
    ('{"found": true, "box": [0.1, 0.2', "truncated"),
    ("", "empty"),
    ('{"found": "yes", "box": [0.1, 0.1, 0.2, 0.2]}', "'found'"),
    ('{"found": true, "box": null}', "no box"),
    ('{"found": false, "box": [0.1, 0.1, 0.2, 0.2]}', "inconsistent"),
    ('{"found": true, "box": [0.1, 0.1, 0.2]}', "four finite numbers"),
    ('{"found": true, "box": [0.1, "a", 0.2, 0.3]}', "four finite numbers"),
    ('{"found": true, "box": [1.2, 0.2, 1.5, 0.5]}', "outside"),
    ('{"found": true, "box": [0.5, 0.5, 0.2, 0.2]}', "degenerate"),
    ('{"found": true, "box": [0.5, 0.5, 0.501, 0.502]}', "too small"),
    ('{"found": true, "box": [0.0, 0.0, 1.0, 1.0]}', "covers"),
    ('{"found": true, "box": [0.0, 0.4, 0.9, 0.42]}', "aspect"),
    ('[1, 2, 3]', "prose"),
])
def test_bad_locate_answers_are_rejected(text, reason):
    answer = parse_locate(text, "xyxy_norm", W, H)
    assert not answer.ok and not answer.found and answer.box is None
    assert reason in answer.rejected


def test_verify_answers():
    good = parse_verify('{"match": true, "confidence": 0.9, "reason": "a red ball"}')
    assert good.ok and good.match and good.confidence == 0.9 and good.reason == "a red ball"
    for text, reason in [('{"match": "maybe", "confidence": 0.5}', "'match'"),
                         ('{"match": true}', "'confidence'"),
                         ('{"match": true, "confidence": 2.5}', "outside [0, 1]"),
                         ("Yes, it is.", "prose"),
                         ('{"match": true, "confid', "truncated")]:
        answer = parse_verify(text)
        assert not answer.ok and not answer.match and reason in answer.rejected


def test_scale_maps_back_to_the_original_frame():
    answer = parse_locate('{"found": true, "box": [40, 60, 80, 90]}', "xyxy_pixels", 160, 120, scale=2.0)
    assert (answer.box.x1, answer.box.y1, answer.box.x2, answer.box.y2) == (80, 120, 160, 180)


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=200))
def test_any_text_never_crashes(text):
    answer = parse_locate(text, "xyxy_norm", W, H)
    assert answer.ok or answer.rejected
    if answer.found:
        assert 0 <= answer.box.x1 < answer.box.x2 <= W and 0 <= answer.box.y1 < answer.box.y2 <= H
    parse_verify(text)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=4, max_size=4))
def test_any_numbers_give_a_valid_box_or_a_rejection(values):
    import json

    text = json.dumps({"found": True, "box": values}).replace("NaN", "NaN")
    answer = parse_locate(text, "xyxy_norm", W, H)
    if answer.found:
        assert all(math.isfinite(v) for v in (answer.box.x1, answer.box.y1, answer.box.x2, answer.box.y2))
        assert 0 <= answer.box.x1 < answer.box.x2 <= W


def test_extract_json_object_reasons():
    assert extract_json_object("no braces here")[1].startswith("no JSON")
    assert extract_json_object("{broken")[1].startswith("malformed")
