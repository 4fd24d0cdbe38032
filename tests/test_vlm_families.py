"""Each VLM family's native answer, read back into pixels of the image as sent."""

from __future__ import annotations

import json

import pytest

from perception.types import Box
from perception.vlm.boxes import pixels_to_box_values, pixels_to_qwen_resized, qwen_resized_to_pixels
from perception.vlm.families import FAMILIES, family_for_model, smart_resize
from perception.vlm.parse_locate import label_score, parse_locate, says_not_there
from perception.vlm.prompts import locate_prompt, verify_prompt

W, H = 320, 240
TRUTH = Box(80, 120, 160, 180)  # the red ball, in pixels of the sent image
OTHER = Box(200, 40, 260, 100)  # a blue cup


def native(family: str, box: Box, width: int = W, height: int = H) -> list[int]:
    """What ``family`` writes for a box in pixels of the sent image."""
    if family == "qwen2.5-vl":
        return [int(round(v)) for v in pixels_to_qwen_resized(box, width, height)]
    if family in ("qwen2-vl", "qwen3-vl"):
        return [int(round(v)) for v in pixels_to_box_values(box, "xyxy_1000", width, height)]
    return [int(round(v)) for v in pixels_to_box_values(box, "yxyx_1000", width, height)]


def key(family: str) -> str:
    return "box_2d" if family == "gemini" else "bbox_2d"


def assert_box(answer, box: Box, tol: float = 1.0) -> None:
    assert answer.ok and answer.found, answer.rejected
    got = (answer.box.x1, answer.box.y1, answer.box.x2, answer.box.y2)
    assert got == pytest.approx((box.x1, box.y1, box.x2, box.y2), abs=tol)


def loc(box: Box, width: int = W, height: int = H) -> str:
    values = [box.y1 / height, box.x1 / width, box.y2 / height, box.x2 / width]
    return "".join(f"<loc{int(round(v * 1024)):04d}>" for v in values)


JSON_FAMILIES = ["qwen2.5-vl", "qwen2-vl", "qwen3-vl", "gemini"]


@pytest.mark.parametrize("family", JSON_FAMILIES)
@pytest.mark.parametrize("shape", ["single", "list", "fenced", "prose", "think", "several"])
def test_native_json_answers(family, shape):
    k = key(family)
    red = {k: native(family, TRUTH), "label": "red ball"}
    cup = {k: native(family, OTHER), "label": "blue cup"}
    text = {
        "single": json.dumps(red),
        "list": json.dumps([red]),
        "fenced": "```json\n" + json.dumps([red], indent=2) + "\n```",
        "prose": "Sure! Here is the box {as asked}:\n" + json.dumps(red) + "\nLet me know if you need more.",
        "think": "<think>The user wants the red ball. Maybe [1, 2]? " + json.dumps(cup) + "</think>\n"
                 + json.dumps([red]),
        "several": "```json\n" + json.dumps([cup, red]) + "\n```",
    }[shape]
    assert_box(parse_locate(text, "xyxy_norm", W, H, family=family, description="the red ball"), TRUTH)


def test_qwen25_boxes_are_in_the_resized_image():
    resized_h, resized_w = smart_resize(H, W)
    assert (resized_h, resized_w) == (252, 308)  # multiples of 28, not the sent 240 x 320
    text = json.dumps([{"bbox_2d": [154, 63, 308, 126], "label": "red ball"}])
    answer = parse_locate(text, "xyxy_pixels", W, H, family="qwen2.5-vl", description="red ball")
    assert_box(answer, Box(160, 60, 320, 120), tol=1e-6)
    # Read as pixels of the sent image, the same numbers would be 12 px short of the edge.
    assert parse_locate(text, "xyxy_pixels", W, H, family="canonical").box.x2 == pytest.approx(308)


@pytest.mark.parametrize("width, height", [(320, 240), (512, 384), (500, 375), (333, 101), (640, 480), (97, 61)])
def test_qwen25_mapping_at_the_right_and_bottom_edges(width, height):
    box = Box(width * 0.6, height * 0.55, width, height)  # touches the right and bottom edges
    values = [int(round(v)) for v in pixels_to_qwen_resized(box, width, height)]  # the model writes integers
    resized_h, resized_w = smart_resize(height, width)
    assert values[2] == resized_w and values[3] == resized_h
    answer = parse_locate(json.dumps([{"bbox_2d": values, "label": "red ball"}]), "xyxy_pixels", width, height,
                          family="qwen2.5-vl")
    assert answer.ok and answer.found
    assert abs(answer.box.x2 - width) <= 1 and abs(answer.box.y2 - height) <= 1
    assert abs(answer.box.x1 - box.x1) <= 1 and abs(answer.box.y1 - box.y1) <= 1


def test_qwen25_mapping_round_trips():
    box = Box(10, 20, 110, 90)
    back = qwen_resized_to_pixels(pixels_to_qwen_resized(box, W, H), W, H)
    assert (back.x1, back.y1, back.x2, back.y2) == pytest.approx((10, 20, 110, 90))


def test_qwen25_scale_maps_to_the_original_frame():
    text = json.dumps({"bbox_2d": native("qwen2.5-vl", TRUTH), "label": "red ball"})
    answer = parse_locate(text, "xyxy_pixels", W, H, scale=2.0, family="qwen2.5-vl")
    assert_box(answer, Box(160, 240, 320, 360), tol=2.0)


@pytest.mark.parametrize("family", ["qwen2-vl", "qwen3-vl", "qwen2.5-vl", "canonical"])
def test_qwen2_box_tokens(family):
    text = ("<|object_ref_start|>blue cup<|object_ref_end|><|box_start|>(625,167),(812,417)<|box_end|> and "
            "<|object_ref_start|>red ball<|object_ref_end|><|box_start|>(250, 500), (500, 750)<|box_end|>")
    answer = parse_locate(text, "xyxy_norm", W, H, family=family, description="red ball")
    assert_box(answer, TRUTH)
    assert answer.label == "red ball"


def test_qwen2_box_tokens_stripped_by_the_server():
    # vLLM skips special tokens by default: what is left is the label and the corner pairs.
    text = "blue cup(625,167),(812,417)\nred ball(250,500),(500,750)"
    assert_box(parse_locate(text, "xyxy_norm", W, H, family="qwen2-vl", description="red ball"), TRUTH)
    # Outside the Qwen2/3 families bare pairs are not a box format.
    assert not parse_locate(text, "xyxy_norm", W, H, family="gemini", description="red ball").ok


@pytest.mark.parametrize("text", [
    f"{loc(TRUTH)} red ball",
    f"{loc(OTHER)} blue cup ; {loc(TRUTH)} red ball",
    f"{loc(TRUTH)} red ball ; {loc(OTHER)} blue cup",
    f"<think>detecting</think>{loc(OTHER)} cup;{loc(TRUTH)} red balls",
])
def test_paligemma_loc_tokens(text):
    assert_box(parse_locate(text, "yxyx_1000", W, H, family="paligemma", description="red ball"), TRUTH, tol=0.5)


def test_paligemma_loc_values_are_over_1024():
    text = "<loc0000><loc0000><loc1023><loc0512> ball"
    answer = parse_locate(text, "yxyx_1000", 1024, 1024, family="paligemma")
    assert (answer.box.x1, answer.box.y1, answer.box.x2, answer.box.y2) == pytest.approx((0, 0, 512, 1023))


def test_gemini_is_y_first():
    text = json.dumps([{"box_2d": [500, 250, 750, 500], "label": "red ball"}])
    assert_box(parse_locate(text, "xyxy_norm", W, H, family="gemini"), TRUTH, tol=1e-6)


def test_the_family_fixes_the_convention_whatever_the_key():
    # Gemini drifting to Qwen's key still writes y first on 0-1000; a canonical answer from Qwen2-VL is 0-1000.
    gemini = json.dumps({"bbox_2d": [500, 250, 750, 500], "label": "red ball"})
    assert_box(parse_locate(gemini, "xyxy_norm", W, H, family="gemini"), TRUTH, tol=1e-6)
    qwen = json.dumps({"found": True, "box": [250, 500, 500, 750]})
    assert_box(parse_locate(qwen, "xyxy_norm", W, H, family="qwen2-vl"), TRUTH, tol=1e-6)
    wrapped = json.dumps({"objects": [{"box_2d": [500, 250, 750, 500], "label": "red ball"}]})
    assert_box(parse_locate(wrapped, "xyxy_norm", W, H, family="gemini"), TRUTH, tol=1e-6)


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("text", [
    "[]", "```json\n[]\n```", '{"found": false}', '{"found": false, "box": null}', '{"bbox_2d": null}',
    "There is no red ball in this image.", "The red ball is not visible.", "I cannot see a red ball.",
    "I can't see any ball here.", "There is none.", "<think>look</think>No red balls anywhere.",
])
def test_not_found_in_every_family(family, text):
    answer = parse_locate(text, "xyxy_norm", W, H, family=family, description="red ball")
    assert answer.ok and not answer.found and answer.box is None


@pytest.mark.parametrize("text, reason", [
    ("I see a red ball on the left.", "prose"),
    ("The ball is there.", "prose"),
    ('[{"bbox_2d": [10, 20, 30], "label": "red ball"}]', "four finite numbers"),
    ('[{"bbox_2d": [900, 20, 1400, 90], "label": "red ball"}]', "outside"),
])
def test_native_rejections(text, reason):
    answer = parse_locate(text, "xyxy_norm", W, H, family="qwen2-vl", description="red ball")
    assert not answer.ok and reason in answer.rejected


def test_the_best_valid_candidate_wins():
    bad_red = {"bbox_2d": [900, 20, 1400, 90], "label": "red ball"}  # outside the image
    red = {"bbox_2d": native("qwen2-vl", TRUTH), "label": "red ball"}
    cup = {"bbox_2d": native("qwen2-vl", OTHER), "label": "cup"}
    answer = parse_locate(json.dumps([cup, bad_red, red]), "xyxy_norm", W, H, family="qwen2-vl",
                          description="red ball")
    assert_box(answer, TRUTH)
    # Nothing better valid: the unrelated label is still taken (the mission grounds and verifies it).
    answer = parse_locate(json.dumps([bad_red, cup]), "xyxy_norm", W, H, family="qwen2-vl", description="red ball")
    assert_box(answer, OTHER) and answer.label == "cup"
    # Equal scores keep the model's order.
    first = {"bbox_2d": native("qwen2-vl", OTHER), "label": "ball"}
    answer = parse_locate(json.dumps([first, {"bbox_2d": native("qwen2-vl", TRUTH), "label": "ball"}]), "xyxy_norm",
                          W, H, family="qwen2-vl", description="red ball")
    assert_box(answer, OTHER)


def test_no_valid_candidate_gives_the_best_ranked_reason():
    text = json.dumps([{"bbox_2d": [900, 20, 1400, 90], "label": "red ball"},
                       {"bbox_2d": [500, 500, 100, 100], "label": "cup"}])
    answer = parse_locate(text, "xyxy_norm", W, H, family="qwen2-vl", description="red ball")
    assert not answer.ok and "none of 2 boxes" in answer.rejected and "outside" in answer.rejected


def test_an_echoed_empty_example_does_not_hide_the_box():
    text = 'Output [] if there is none. ' + json.dumps([{"box_2d": [500, 250, 750, 500], "label": "red ball"}])
    assert_box(parse_locate(text, "xyxy_norm", W, H, family="gemini"), TRUTH, tol=1e-6)


def test_label_matching():
    assert label_score("Red Balls", "the red ball") == 2
    assert label_score("boxes", "a box") == 1
    assert label_score("cup", "red ball") == 0
    assert label_score("", "red ball") == 0
    assert says_not_there("there is no red ball", "red ball")
    assert not says_not_there("the red ball is next to no other object", "cup")
    assert not says_not_there("I can see the red ball", "red ball")


def test_model_families():
    assert family_for_model("Qwen/Qwen2.5-VL-7B-Instruct") == "qwen2.5-vl"
    assert family_for_model("Qwen/Qwen2-VL-7B") == "qwen2-vl"
    assert family_for_model("Qwen/Qwen3-VL-8B-Instruct") == "qwen3-vl"
    assert family_for_model("google/gemma-3-12b-it") == "gemini"
    assert family_for_model("google/paligemma2-3b-mix-448") == "paligemma"
    assert family_for_model("gpt-4o") == "canonical"


@pytest.mark.parametrize("family", FAMILIES)
def test_prompt_contract(family):
    prompt = locate_prompt("red ball", family, "xyxy_norm")
    if family == "paligemma":
        assert prompt == "detect red ball"
    else:
        assert prompt.split(" red ball in the image")[0] in ("Find", "Locate", "Detect")
    assert "in this image red ball?" in verify_prompt("red ball", family)


def test_unknown_family_is_a_rejection_not_a_crash():
    answer = parse_locate("[]", "xyxy_norm", W, H, family="llava-next")
    assert not answer.ok and "unknown VLM family" in answer.rejected
