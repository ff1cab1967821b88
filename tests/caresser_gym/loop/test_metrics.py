"""Tests of caresser_gym.loop.metrics against hand-computed values."""

import numpy as np
import pytest

from caresser_gym.loop.metrics import (
    action_match,
    action_match_matrix,
    compare_performance,
    level_distribution,
    model_distance,
    performance_sd,
    session_ratings,
)


def test_action_match_counts_equal_greedy_actions_over_sessions_and_states():
    # Two sessions x four states; the policies agree in 3 of 4 states, then in 1 of 4.
    x = np.array([[0, 1, 2, 3], [1, 1, 1, 1]])
    y = np.array([[0, 1, 2, 0], [1, 0, 0, 0]])
    assert action_match(x, y) == pytest.approx((3 + 1) / 8)


def test_action_match_takes_the_argmax_of_q_values_as_in_eq_2():
    q_x = np.array([[[1.0, 2.0], [3.0, 0.0], [0.0, 0.5]]])  # greedy 1, 0, 1
    q_y = np.array([[[0.0, 9.0], [0.0, 1.0], [2.0, 0.0]]])  # greedy 1, 1, 0
    assert action_match(q_x, q_y) == pytest.approx(1 / 3)
    assert action_match(q_x[0], q_y[0]) == pytest.approx(1 / 3)  # one session, (S, A)


def test_action_match_restricted_to_selected_states():
    x, y = np.array([0, 1, 2, 3]), np.array([0, 1, 0, 0])
    assert action_match(x, y, states=np.array([0, 1])) == 1.0
    assert action_match(x, y, states=np.array([False, False, True, True])) == 0.0


def test_action_match_of_a_policy_with_itself_is_one_and_the_matrix_is_symmetric():
    rng = np.random.default_rng(0)
    policies = [rng.integers(0, 7, size=(6, 61)) for _ in range(4)]
    matrix = action_match_matrix(policies)
    assert matrix.shape == (4, 4)
    np.testing.assert_array_equal(np.diag(matrix), 1.0)
    np.testing.assert_array_equal(matrix, matrix.T)
    assert matrix[0, 1] == action_match(policies[0], policies[1])


def test_action_match_rejects_mismatched_or_bad_policies():
    with pytest.raises(ValueError, match="same sessions and states"):
        action_match(np.zeros(4, dtype=int), np.zeros(5, dtype=int))
    with pytest.raises(ValueError, match="NaN"):
        action_match(np.full((3, 2), np.nan), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="selects no state"):
        action_match(np.zeros(3, dtype=int), np.zeros(3, dtype=int), states=np.zeros(3, dtype=bool))


def test_performance_sd_is_the_per_patient_sample_sd():
    scores = np.array([[10, 12, 14, 12, 10, 14], [9, 9, 9, 9, 9, 9]])
    # Patient 0: mean 12, squared deviations 4+0+4+0+4+4 = 16, / 5 -> sqrt(3.2).
    np.testing.assert_allclose(performance_sd(scores), [np.sqrt(16 / 5), 0.0])


def test_performance_sd_needs_two_sessions_and_finite_scores():
    with pytest.raises(ValueError, match=r">= 2 sessions"):
        performance_sd(np.array([[1.0], [2.0]]))
    with pytest.raises(ValueError, match="NaN"):
        performance_sd(np.array([[1.0, np.nan]]))


def test_level_distribution_shares_sum_to_one():
    shares = level_distribution(np.array([0, 0, 2, 6]), 7)
    np.testing.assert_allclose(shares, [0.5, 0, 0.25, 0, 0, 0, 0.25])
    with pytest.raises(ValueError, match=r"integers in 0\.\.6"):
        level_distribution(np.array([7]), 7)
    with pytest.raises(ValueError, match="at least one"):
        level_distribution(np.array([], dtype=int), 7)


def test_compare_performance_reports_means_sds_and_cohens_d():
    a, b = np.array([10.0, 12.0]), np.array([8.0, 10.0])
    result = compare_performance(a, b)
    assert (result.mean_a, result.mean_b, result.difference) == (11.0, 9.0, 2.0)
    assert result.sd_a == pytest.approx(np.sqrt(2))
    assert result.cohens_d == pytest.approx(2 / np.sqrt(2))
    assert compare_performance([5, 5], [5, 5]).cohens_d == 0.0


def test_session_ratings_average_over_patients():
    ratings = np.array([[3.0, 4.0], [4.0, 5.0]])
    np.testing.assert_allclose(session_ratings(ratings), [3.5, 4.5])
    with pytest.raises(ValueError, match=r"1\.\.5"):
        session_ratings(np.array([[0.0, 4.0]]))


def test_model_distance_is_the_mean_total_variation():
    a = np.zeros((2, 3, 4, 7))
    a[..., 0] = 1.0
    b = a.copy()
    b[0, 0, 0] = 0.0
    b[0, 0, 0, 6] = 1.0  # one of 24 rows fully different: TV 1
    assert model_distance(a, a) == 0.0
    assert model_distance(a, b) == pytest.approx(1 / 24)
    with pytest.raises(ValueError, match="shape"):
        model_distance(a, b[:1])
