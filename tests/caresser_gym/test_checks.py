"""Tests of caresser_gym._checks: every way a scalar argument is refused, with its message."""

from __future__ import annotations

import numpy as np
import pytest

from caresser_gym._checks import check_int, check_number


def test_check_int_returns_plain_ints_within_the_bounds():
    assert check_int("n", np.int64(3)) == 3 and type(check_int("n", np.int64(3))) is int
    assert check_int("k", 0, minimum=0) == 0
    assert check_int("m", 5, maximum=5) == 5


@pytest.mark.parametrize(
    ("value", "kwargs", "message"),
    [
        (0, {}, r"n must be a positive int, got 0"),
        (True, {}, r"n must be a positive int, got True"),
        (2.0, {}, r"n must be a positive int, got 2\.0"),
        ("3", {}, r"n must be a positive int, got '3'"),
        (-1, {"minimum": 0}, r"n must be an int >= 0, got -1"),
        (7, {"maximum": 6}, r"n must be an int in 1\.\.6, got 7"),
    ],
)
def test_check_int_names_the_argument_the_expectation_and_the_value(value, kwargs, message):
    with pytest.raises(ValueError, match=message):
        check_int("n", value, **kwargs)


def test_check_number_returns_floats_within_the_interval():
    assert check_number("x", 1) == 1.0 and type(check_number("x", np.float32(0.5))) is float
    assert check_number("x", 0, low=0) == 0.0
    assert check_number("x", 1, low=0, high=1) == 1.0


@pytest.mark.parametrize(
    ("value", "kwargs", "message"),
    [
        (float("nan"), {}, r"x must be a finite number, got nan"),
        (float("inf"), {"low": 0}, r"x must be >= 0, got inf"),
        (False, {}, r"x must be a finite number, got False"),
        ("1", {}, r"x must be a finite number, got '1'"),
        (0, {"low": 0, "low_open": True}, r"x must be > 0, got 0"),
        (1, {"low": 0, "high": 1, "high_open": True}, r"x must be in \[0, 1\), got 1"),
        (0, {"low": 0, "high": 1, "low_open": True}, r"x must be in \(0, 1\], got 0"),
        (2, {"high": 1}, r"x must be <= 1, got 2"),
        (-1, {"low": 0, "unit": "seconds"}, r"x must be >= 0 seconds, got -1"),
        (float("nan"), {"unit": "attempts"}, r"x must be a finite number of attempts, got nan"),
    ],
)
def test_check_number_names_the_argument_the_interval_and_the_value(value, kwargs, message):
    with pytest.raises(ValueError, match=message):
        check_number("x", value, **kwargs)
