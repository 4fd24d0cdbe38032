"""The shared parameter checks: one wording, NaN and bools refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from perception.params import require_finite, require_non_negative, require_positive, require_positive_finite


def test_positive_accepts_numbers_and_returns_floats():
    assert require_positive("rate_hz", 5) == 5.0
    assert isinstance(require_positive("rate_hz", np.float32(0.5)), float)
    assert require_positive("limit", math.inf) == math.inf


@pytest.mark.parametrize("value", [0, -1, math.nan, -math.inf])
def test_positive_refuses_with_owner_name_and_value(value):
    with pytest.raises(ValueError, match=r"^Detect rate_hz must be > 0, got "):
        require_positive("rate_hz", value, owner="Detect")


@pytest.mark.parametrize("value", [True, "1", None, [1]])
def test_non_numbers_are_refused(value):
    with pytest.raises(ValueError, match="must be a number"):
        require_positive("rate_hz", value)


def test_non_negative_allows_zero_but_not_nan():
    assert require_non_negative("priority", 0) == 0.0
    with pytest.raises(ValueError, match="priority must be >= 0"):
        require_non_negative("priority", -0.1)
    with pytest.raises(ValueError, match=">= 0"):
        require_non_negative("priority", math.nan)


def test_finite_checks():
    assert require_finite("x", -3) == -3.0
    with pytest.raises(ValueError, match="x must be finite"):
        require_finite("x", math.inf)
    assert require_positive_finite("timeout_s", 2) == 2.0
    with pytest.raises(ValueError, match="finite and > 0"):
        require_positive_finite("timeout_s", math.inf)
    with pytest.raises(ValueError, match="finite and > 0"):
        require_positive_finite("timeout_s", 0)
