"""Tests of caresser_gym.bn.cpd: CPD validation, normalising counts and smoothing."""

from __future__ import annotations

import numpy as np
import pytest

from caresser_gym.bn.cpd import SUM_TOLERANCE, check_cpd, normalise, smooth, uniform

PA_STATES = ("correct", "wrong", "timeout")
TAB = ("TAB", ("lev_0", "lev_1", "lev_2"))
ES = ("ES", ("beginning", "middle"))


def test_check_cpd_returns_a_read_only_float_copy():
    values = [[0.5, 0.2, 1.0], [0.25, 0.3, 0.0], [0.25, 0.5, 0.0]]
    checked = check_cpd(values, variable="PA", states=PA_STATES, parents=[TAB])
    assert checked.dtype == np.float64 and checked.shape == (3, 3)
    np.testing.assert_array_equal(checked, values)
    with pytest.raises(ValueError):
        checked[0, 0] = 0.0


def test_a_cpd_without_parents_is_a_vector():
    np.testing.assert_array_equal(
        check_cpd([0.2, 0.8], variable="X", states=("a", "b")), [0.2, 0.8]
    )
    with pytest.raises(ValueError, match=r"CPD P\(X\) does not sum to 1: the sum is 0\.75$"):
        check_cpd([0.25, 0.5], variable="X", states=("a", "b"))


def test_the_sum_error_names_the_worst_column_and_its_sum():
    values = np.empty((3, 3, 2))
    values[:] = np.array([0.5, 0.25, 0.25])[:, None, None]
    values[0, 1, 0] += 0.125  # column (lev_1, beginning) sums to 1.125
    values[0, 2, 1] -= 0.25  # column (lev_2, middle) sums to 0.75: the worst
    with pytest.raises(
        ValueError,
        match=r"CPD P\(PA \| TAB, ES\) does not sum to 1 in column TAB=lev_2, ES=middle: the sum is 0\.75$",
    ):
        check_cpd(values, variable="PA", states=PA_STATES, parents=[TAB, ES])


def test_column_sums_are_checked_to_a_tolerance_of_1e_6():
    ok = np.array([0.5, 0.5 + 0.5 * SUM_TOLERANCE])
    check_cpd(ok, variable="X", states=("a", "b"))
    with pytest.raises(ValueError, match="does not sum to 1"):
        check_cpd(np.array([0.5, 0.5 + 2 * SUM_TOLERANCE]), variable="X", states=("a", "b"))
    assert SUM_TOLERANCE == 1e-6


def test_a_negative_entry_is_named_with_its_value_and_position():
    values = np.array([[0.5, 1.2, 1.0], [0.25, -0.2, 0.0], [0.25, 0.0, 0.0]])
    with pytest.raises(
        ValueError,
        match=r"CPD P\(PA \| TAB\) has a negative probability -0\.2 at PA=wrong, TAB=lev_1",
    ):
        check_cpd(values, variable="PA", states=PA_STATES, parents=[TAB])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_entry_is_named_with_its_position(bad):
    values = np.full((3, 3), 1 / 3)
    values[2, 0] = bad
    with pytest.raises(
        ValueError, match=r"CPD P\(PA \| TAB\) has a non-finite entry at PA=timeout, TAB=lev_0"
    ):
        check_cpd(values, variable="PA", states=PA_STATES, parents=[TAB])


@pytest.mark.parametrize(
    ("values", "got"),
    [
        (np.full((3, 2), 1 / 3), r"\(3, 2\)"),
        (np.full((2, 3), 0.5), r"\(2, 3\)"),
        (np.full(3, 1 / 3), r"\(3,\)"),
        (np.full((3, 3, 1), 1 / 3), r"\(3, 3, 1\)"),
    ],
)
def test_a_wrong_shape_names_the_expected_and_the_actual_shape(values, got):
    with pytest.raises(
        ValueError, match=rf"CPD P\(PA \| TAB\) must have shape \(3, 3\), got {got}"
    ):
        check_cpd(values, variable="PA", states=PA_STATES, parents=[TAB])


def test_non_numeric_values_are_rejected():
    with pytest.raises(ValueError, match=r"CPD P\(X\) must be an array of numbers"):
        check_cpd(["a", "b"], variable="X", states=("a", "b"))
    with pytest.raises(ValueError, match=r"CPD P\(X\) must be an array of numbers"):
        check_cpd([[0.5], [0.25, 0.25]], variable="X", states=("a", "b"))


def test_normalise_divides_counts_per_column_and_falls_back_on_empty_columns():
    counts = np.array([[3.0, 0.0, 1.0], [1.0, 0.0, 1.0]])
    fallback = np.array([[0.1, 0.7, 0.5], [0.9, 0.3, 0.5]])
    # column 0: 3/4, 1/4; column 1 has no counts: the fallback's 0.7, 0.3; column 2: 1/2, 1/2
    np.testing.assert_array_equal(normalise(counts, fallback), [[0.75, 0.7, 0.5], [0.25, 0.3, 0.5]])


def test_uniform_columns_and_smoothing_by_hand():
    np.testing.assert_array_equal(uniform((4, 2)), np.full((4, 2), 0.25))
    # (1 - 0.2) * p + 0.2 / 2 : 0.8 * 1 + 0.1 = 0.9, 0.8 * 0 + 0.1 = 0.1
    np.testing.assert_allclose(
        smooth(np.array([[1.0, 0.5], [0.0, 0.5]]), 0.2), [[0.9, 0.5], [0.1, 0.5]]
    )
    np.testing.assert_array_equal(smooth(np.array([0.3, 0.7]), 0.0), [0.3, 0.7])


@pytest.mark.parametrize("floor", [-0.1, 1.0, 1.5, float("nan")])
def test_smooth_rejects_a_floor_outside_0_to_1(floor):
    with pytest.raises(ValueError, match=r"floor must be in \[0, 1\), got"):
        smooth(np.array([0.5, 0.5]), floor)
