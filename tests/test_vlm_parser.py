"""The VLM answer parser and validator: every bad answer is a rejection with a reason, none raises."""

from __future__ import annotations

import math

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from perception.types import Box
from perception.vlm.answers import LocateAnswer, VerifyAnswer
from perception.vlm.boxes import box_to_pixels, pixels_to_box_values
from perception.vlm.extract import bracket_structure, extract, strip_think, value_depth
from perception.vlm.families import BOX_FORMATS, box_format_for_model
from perception.vlm.parse_locate import parse_locate
from perception.vlm.parse_verify import DEFAULT_CONFIDENCE, extract_json_object, parse_verify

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
    ('[1, 2, 3]', "does not fit"),
    ('{"label": "red ball"}', "does not fit"),
])
def test_bad_locate_answers_are_rejected(text, reason):
    answer = parse_locate(text, "xyxy_norm", W, H)
    assert not answer.ok and not answer.found and answer.box is None
    assert reason in answer.rejected


def test_verify_answers():
    good = parse_verify('{"match": true, "confidence": 0.9, "reason": "a red ball"}')
    assert good.ok and good.match and good.confidence == 0.9 and good.reason == "a red ball"
    for text, reason in [('{"match": "maybe", "confidence": 0.5}', "'match'"),
                         ('{"match": true, "confidence": 2.5}', "outside [0, 1]"),
                         ("I think so, it is round.", "prose"),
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
@example([math.nan, 0.1, 0.5, 0.5])
@example([0.1, 0.1, math.inf, 0.5])
@example([0.1, 0.2, 0.5, -math.inf])
def test_any_numbers_give_a_valid_box_or_a_rejection(values):
    import json

    # json.dumps writes NaN and Infinity bare (not JSON): a model can send them, the parser must cope.
    text = json.dumps({"found": True, "box": values})
    answer = parse_locate(text, "xyxy_norm", W, H)
    if answer.found:
        assert all(math.isfinite(v) for v in (answer.box.x1, answer.box.y1, answer.box.x2, answer.box.y2))
        assert 0 <= answer.box.x1 < answer.box.x2 <= W and 0 <= answer.box.y1 < answer.box.y2 <= H


def test_extract_json_object_reasons():
    assert extract_json_object("no braces here")[1].startswith("no JSON")
    assert extract_json_object("{broken")[1].startswith("malformed")


# --------------------------------------------------------------------------- verify variants

@pytest.mark.parametrize("text, match, confidence", [
    ('{"match": false, "confidence": 0.2, "reason": "blue"}', False, 0.2),
    ('{"answer": "yes", "confidence": 0.8}', True, 0.8),
    ('{"verdict": "No", "confidence": "low"}', False, 0.4),
    ('{"is_match": "TRUE", "confidence": "0.9"}', True, 0.9),
    ('{"result": "false", "confidence": "medium"}', False, 0.7),
    ('{"match": true, "confidence": "high"}', True, 0.9),
    ('{"match": true, "confidence": 90}', True, 0.9),
    ('{"match": true, "confidence": "85%"}', True, 0.85),
    ('{"match": true, "confidence": "5%"}', True, 0.05),
    ('{"match": true, "confidence": 1}', True, 1.0),
    ('{"match": true}', True, DEFAULT_CONFIDENCE),
    ('{"match": true, "confidence": null}', True, DEFAULT_CONFIDENCE),
    ('{"match": "Yes.", "answer": "maybe so"}', True, DEFAULT_CONFIDENCE),  # the unreadable one is ignored
    ('{"answer": "No, it is a blue cup", "confidence": 0.8}', False, 0.8),
    ('```json\n[{"match": true, "confidence": 0.95}]\n```', True, 0.95),
    ('<think>is it red? it might be {"match": false}</think>{"match": true, "confidence": 0.6}', True, 0.6),
    ("Yes.", True, DEFAULT_CONFIDENCE),
    ("yes", True, DEFAULT_CONFIDENCE),
    ("**No**, it is blue.", False, DEFAULT_CONFIDENCE),
    ("No, it is blue.", False, DEFAULT_CONFIDENCE),
])
def test_verify_variants(text, match, confidence):
    answer = parse_verify(text)
    assert answer.ok, answer.rejected
    assert answer.match is match and answer.confidence == pytest.approx(confidence)


def test_plain_text_verdict_keeps_the_words_as_reason():
    assert parse_verify("No, it is blue.").reason == "it is blue."


def test_default_confidence_clears_the_default_threshold():
    assert DEFAULT_CONFIDENCE > 0.6  # a bare "yes" can confirm under the verify leaf's default


@pytest.mark.parametrize("text, reason", [
    ('{"match": "maybe", "confidence": 0.9}', "'match'"),
    ('{"verdict": "perhaps"}', "'verdict'"),
    ('{"match": true, "answer": "no"}', "contradictory"),
    ('{"is_match": false, "result": "yes", "confidence": 0.9}', "contradictory"),
    ('{"match": true, "confidence": 2.5}', "outside [0, 1]"),
    ('{"match": true, "confidence": 7}', "outside [0, 1]"),
    ('{"match": true, "confidence": -0.1}', "outside [0, 1]"),
    ('{"match": true, "confidence": 101}', "outside [0, 1]"),
    ('{"match": true, "confidence": "150%"}', "outside [0, 100]"),
    ('{"match": true, "confidence": "quite sure"}', "'confidence'"),
    ('{"match": true, "confidence": true}', "'confidence'"),
    ('{"match": true, "confidence": NaN}', "finite"),
    ('{"confidence": 0.9, "reason": "red"}', "'match'"),
    ("Maybe, hard to say.", "prose"),
    ("", "empty"),
])
def test_bad_verify_answers_are_rejected(text, reason):
    answer = parse_verify(text)
    assert not answer.ok and not answer.match and reason in answer.rejected


# --------------------------------------------------------------------------- the extractor's bounds

def test_every_candidate_is_found_and_the_first_fitting_one_wins():
    text = ('Format: {"found": true, "box": [a, b, c, d]}. Note {this} and [that]. '
            '{"status": "ok"} Answer: {"found": true, "box": [0.25, 0.5, 0.5, 0.75]}')
    answer = parse_locate(text, "xyxy_norm", W, H)
    assert answer.ok and answer.found and answer.box.x1 == pytest.approx(80)


def test_braces_and_brackets_inside_strings():
    extraction = extract('{"label": "a } tricky ] \\" label {", "box_2d": [1, 2, 3, 4]} tail')
    assert extraction.values == [{"label": 'a } tricky ] " label {', "box_2d": [1, 2, 3, 4]}]
    assert not extraction.truncated


def test_think_blocks_are_removed():
    assert strip_think("<think>a {1}</think>b<THINK>c</THINK>d") == ("bd", False)
    assert strip_think("reasoning started in the template</think>answer") == ("answer", False)
    assert strip_think("answer first <think>then thinking") == ("answer first ", True)


def test_unfinished_thought_without_answer_is_a_rejection():
    answer = parse_locate('<think>The ball is at {"found": true, "box": [0.1, 0.1, 0.3, 0.3]}', "xyxy_norm", W, H)
    assert not answer.ok and "unclosed <think>" in answer.rejected


@pytest.mark.parametrize("text, reason", [
    ("[" * 1000 + "]" * 1000, "nested deeper than 20"),
    ('{"a": ' * 500 + "1" + "}" * 500, "nested deeper than 20"),
    ("[" * 30, "truncated"),
    ("[" * 300, "nested deeper than 20"),
    ("[" * 100000, "too long"),
    ('{"found": true, "box": ' + "[" * 25 + "]" * 25 + "}", "nested deeper than 20"),
    ("x" * (1024 * 1024), "too long"),
    ('{"found": true, "box": [0.1, 0.1, 0.3, 0.3], "pad": "' + "y" * 70000 + '"}', "too long"),
    ('{"found": true, "box": [0.1, 0.2, 0.3, 0.4]', "truncated"),
    ('```json\n[{"bbox_2d": [10, 20, 30', "truncated"),
    ('{"found": true, "label": "the red', "truncated"),
    ("{} " * 40, "more than 32 JSON values"),
    ("[x] " * 300, "more than 256"),
    ('{"found": true, "box": [1' + "0" * 5000 + ', 0, 1, 1]}', "malformed"),
])
def test_pathological_answers_are_rejected_with_a_reason(text, reason):
    for family in ("canonical", "qwen2.5-vl", "gemini", "paligemma"):
        answer = parse_locate(text, "xyxy_norm", W, H, family=family, description="red ball")
        assert not answer.ok and not answer.found and reason in answer.rejected, (family, answer.rejected)
    verify = parse_verify(text)
    assert not verify.ok


def test_a_few_unmatched_prose_brackets_do_not_hide_the_answer():
    text = "Thinking { about { it " * 12 + '{"found": true, "box": [0.25, 0.5, 0.5, 0.75]}'
    answer = parse_locate(text, "xyxy_norm", W, H)
    assert answer.ok and answer.found


def test_bracket_structure_is_linear_and_bounded():
    assert bracket_structure("[" * 100000, 20) == (21, True)
    assert bracket_structure('{"a": "[[[[[["}', 3) == (1, False)
    assert value_depth([[[[1]]]], 10) == 4


def test_extract_never_sees_non_text():
    assert extract(None).problem == "empty answer"
    assert parse_locate(None, "xyxy_norm", W, H).rejected == "empty answer"  # type: ignore[arg-type]
    assert parse_verify(b"yes").rejected == "empty answer"  # type: ignore[arg-type]


VALID_ANSWERS = [
    '{"found": true, "box": [0.25, 0.5, 0.5, 0.75]}',
    '{"found": false, "box": null}',
    '```json\n[{"bbox_2d": [77, 126, 154, 189], "label": "red ball"}]\n```',
    '[{"box_2d": [500, 250, 750, 500], "label": "red ball"}, {"box_2d": [100, 100, 200, 200], "label": "cup"}]',
    "<|object_ref_start|>red ball<|object_ref_end|><|box_start|>(250,500),(500,750)<|box_end|>",
    "<loc0512><loc0256><loc0768><loc0512> red ball ; <loc0000><loc0000><loc0100><loc0100> cup",
    '<think>where is it</think>{"match": true, "confidence": 0.9, "reason": "red"}',
    "Yes, it is the red ball.",
]


@st.composite
def mutated_answers(draw):
    text = draw(st.sampled_from(VALID_ANSWERS))
    for _ in range(draw(st.integers(0, 4))):
        i = draw(st.integers(0, len(text)))
        op = draw(st.sampled_from(["cut", "insert", "delete", "repeat", "wrap"]))
        if op == "cut":
            text = text[:i]
        elif op == "insert":
            text = text[:i] + draw(st.text(alphabet='{}[]",:0123456789.-eE <>|/nulltrefas\\', max_size=12)) + text[i:]
        elif op == "delete":
            text = text[:i] + text[i + draw(st.integers(1, 8)):]
        elif op == "repeat":
            text = text[:i] + text[i:i + 16] * draw(st.integers(2, 40)) + text[i:]
        else:
            text = draw(st.sampled_from(["```json\n%s\n```", "<think>%s</think>", "%s</think>", "[%s]", "{%s"])) % text
    return text


@settings(max_examples=400, deadline=None)
@given(mutated_answers(), st.sampled_from(["canonical", "qwen2.5-vl", "qwen2-vl", "qwen3-vl", "gemini", "paligemma"]))
def test_mutated_answers_never_raise(text, family):
    answer = parse_locate(text, "xyxy_norm", W, H, family=family, description="red ball")
    assert isinstance(answer, LocateAnswer) and "internal parser error" not in answer.rejected
    assert answer.ok or answer.rejected
    if answer.found:
        assert 0 <= answer.box.x1 < answer.box.x2 <= W and 0 <= answer.box.y1 < answer.box.y2 <= H
    verify = parse_verify(text)
    assert isinstance(verify, VerifyAnswer) and "internal parser error" not in verify.rejected
    assert verify.ok or verify.rejected
    if verify.ok:
        assert 0.0 <= verify.confidence <= 1.0


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=300), st.sampled_from(["canonical", "qwen2.5-vl", "qwen2-vl", "gemini", "paligemma"]))
def test_random_text_never_raises_in_any_family(text, family):
    answer = parse_locate(text, "xyxy_1000", W, H, family=family, description="red ball")
    assert "internal parser error" not in answer.rejected and (answer.ok or answer.rejected)
    assert "internal parser error" not in parse_verify(text).rejected
