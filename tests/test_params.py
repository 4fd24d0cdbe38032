"""The shared parameter checks: one wording, NaN and bools refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from perception.params import (require_count, require_finite, require_fraction, require_non_negative, require_positive,
                               require_positive_finite)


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


def test_fraction_takes_the_closed_unit_interval():
    assert require_fraction("min_score", 0) == 0.0 and require_fraction("min_score", 1) == 1.0
    for bad in (-0.01, 1.01, math.nan):
        with pytest.raises(ValueError, match=r"^SelectTarget min_score must be in \[0, 1\], got "):
            require_fraction("min_score", bad, owner="SelectTarget")


def test_count_takes_integers_only_and_says_the_minimum():
    assert require_count("min_hits", 2) == 2 and require_count("retries", 0, 0) == 0
    assert isinstance(require_count("votes", np.int64(3)), int)
    for bad in (0, 2.0, True, "2", None):
        with pytest.raises(ValueError, match=r"^HaveTarget min_hits must be an integer >= 1, got "):
            require_count("min_hits", bad, 1, owner="HaveTarget")


def test_leaves_and_clients_use_the_shared_wording():
    from behaviours.have_target import HaveTarget
    from behaviours.verify import VerifyTarget
    from perception.chat.settings import check_chat_server

    with pytest.raises(ValueError, match="HaveTarget min_hits must be an integer >= 1, got 0"):
        HaveTarget(min_hits=0)
    with pytest.raises(ValueError, match="VerifyTarget votes_to_reject must be an integer >= 1, got 0"):
        VerifyTarget(object(), object(), "red ball", votes_to_reject=0)
    with pytest.raises(ValueError, match="max_tokens must be an integer >= 1, got 0"):
        check_chat_server("VLM", "http://localhost:1", "m", 5.0, 1, 0)
