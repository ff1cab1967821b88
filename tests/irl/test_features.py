"""Tests for irl.features: normalisation of rewards and features to the state-action form."""

from __future__ import annotations

import numpy as np
import pytest

import irl

pytestmark = pytest.mark.usefixtures("float64")


def test_state_features_are_repeated_over_actions(make_random_mdp):
    mdp = make_random_mdp(40, horizon=3, absorbing=[2])
    features = np.random.default_rng(40).normal(size=(6, 4))
    phi = irl.state_action_features(mdp, features)
    assert phi.shape == (6, 3, 4)
    for a in range(3):
        np.testing.assert_array_equal(phi[[0, 1, 3, 4, 5], a], features[[0, 1, 3, 4, 5]])
    np.testing.assert_array_equal(phi[2], 0.0)  # absorbing: zero features


def test_transition_features_are_averaged_over_next_states(make_random_mdp):
    mdp = make_random_mdp(41, horizon=3, n_successors=2, absorbing=[0])
    features = np.random.default_rng(41).normal(size=(6, 3, 6, 2))
    transition = np.asarray(mdp.transition)
    want = np.zeros((6, 3, 2))
    for s in range(1, 6):
        for a in range(3):
            for s2 in range(6):
                want[s, a] += transition[s, a, s2] * features[s, a, s2]
    for layout in (mdp, mdp.to_sparse()):
        np.testing.assert_allclose(irl.state_action_features(layout, features), want, atol=1e-14)
        np.testing.assert_allclose(
            irl.state_action_reward(layout, features[..., 0]), want[..., 0], atol=1e-14
        )


def test_state_action_features_pass_through_except_absorbing_rows(make_random_mdp):
    mdp = make_random_mdp(42, horizon=3, absorbing=[5])
    features = np.random.default_rng(42).normal(size=(6, 3, 2))
    phi = irl.state_action_features(mdp, features)
    np.testing.assert_array_equal(phi[:5], features[:5])
    np.testing.assert_array_equal(phi[5], 0.0)


@pytest.mark.parametrize("shape", [(6,), (5, 3, 2), (6, 2, 2), (6, 3, 5, 2), (6, 3, 6, 2, 1)])
def test_features_of_the_wrong_shape_raise(make_random_mdp, shape):
    mdp = make_random_mdp(43, horizon=3)
    with pytest.raises(
        ValueError,
        match=r"features must have shape \(S, F\), \(S, A, F\) or "
        r"\(S, A, S, F\) with S=6, A=3; got",
    ):
        irl.state_action_features(mdp, np.zeros(shape))


def test_one_hot_features_and_the_linear_reward():
    phi = irl.one_hot_features(3, 2)
    assert phi.shape == (3, 2, 6)
    np.testing.assert_array_equal(phi[2, 1], np.eye(6)[5])
    theta = np.arange(6.0)
    np.testing.assert_array_equal(irl.linear_reward(phi, theta), theta.reshape(3, 2))
    np.testing.assert_array_equal(irl.one_hot_features(4), np.eye(4))
    with pytest.raises(ValueError, match=r"n_states must be >= 1, got 0"):
        irl.one_hot_features(0)
