"""AP / precision / recall on hand-made cases."""

from __future__ import annotations

import pytest

from perception.metrics import average_precision, evaluate, mean_ap
from perception.types import Box, Detection

import numpy as np


def det(x: float, score: float, label: str = "cup") -> Detection:
    return Detection(Box(x, 0, x + 10, 10), label, score)


def test_perfect_detector():
    truths = [[("cup", Box(0, 0, 10, 10))], [("cup", Box(20, 0, 30, 10))]]
    m = evaluate([[det(0, 0.9)], [det(20, 0.8)]], truths)
    assert m["cup"].ap == pytest.approx(1.0)
    assert m["cup"].recall == 1.0 and m["cup"].precision == 1.0


def test_false_positive_ranked_first_lowers_ap():
    truths = [[("cup", Box(0, 0, 10, 10))]]
    m = evaluate([[det(50, 0.95), det(0, 0.5)]], truths)
    assert m["cup"].ap == pytest.approx(0.5)
    assert m["cup"].recall == 1.0 and m["cup"].precision == 0.5


def test_miss_and_wrong_label():
    truths = [[("cup", Box(0, 0, 10, 10)), ("bottle", Box(40, 0, 50, 10))]]
    m = evaluate([[det(0, 0.9, "bottle")]], truths)
    assert m["cup"].recall == 0.0 and m["bottle"].recall == 0.0
    assert mean_ap(m) == 0.0


def test_duplicate_counts_once():
    truths = [[("cup", Box(0, 0, 10, 10))]]
    m = evaluate([[det(0, 0.9), det(0.5, 0.8)]], truths)
    assert m["cup"].recall == 1.0 and m["cup"].precision == 0.5


def test_average_precision_envelope():
    assert average_precision(np.array([0.5, 1.0]), np.array([1.0, 0.5])) == pytest.approx(0.75)
