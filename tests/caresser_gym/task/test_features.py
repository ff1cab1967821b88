"""Tests of the Sect. 5.3 reward features (caresser_gym.task.features)."""

import numpy as np
import pytest

from caresser_gym.task.features import (
    caresser_features,
    feature_names,
    level_feature_names,
    state_features,
)


def test_features_have_one_block_per_level(mdp):
    features = caresser_features(mdp)
    n_base = len(feature_names(4))
    assert n_base == 12
    assert features.shape == (61, 7, 7 * n_base)
    assert len(level_feature_names(7)) == 7 * n_base
    # Only the block of the action taken is non-zero.
    for a in range(7):
        outside = np.delete(features[:, a, :].reshape(61, 7, n_base), a, axis=1)
        assert np.all(outside == 0)


def test_state_features_by_hand(mdp):
    layout = mdp.layout
    base = state_features(mdp)
    names = feature_names(4)
    s = layout.encode(2, 3, 2)  # two tokens placed, third attempt, after a timeout
    row = dict(zip(names, base[s, 4], strict=True))
    assert row["goal_3"] == 1 and sum(row[f"goal_{d}"] for d in range(1, 6)) == 1
    assert row["attempt_3"] == 1 and sum(row[f"attempt_{k}"] for k in range(1, 5)) == 1
    assert (row["previous_wrong"], row["previous_timeout"]) == (0, 1)
    # Expected reaction-time value: fast 0, medium 1/2, slow and timeout 1.
    probs = mdp.outcome_probs[s, 4]
    expected = 0.5 * (probs[1] + probs[4]) + probs[2] + probs[5] + probs[6]
    assert row["reaction_time"] == pytest.approx(expected)


def test_features_are_normalised_and_zero_in_the_terminal_state(mdp):
    features = caresser_features(mdp)
    assert features.min() >= 0 and features.max() <= 1
    assert np.all(features[mdp.layout.terminal] == 0)
    assert np.all(np.isfinite(features))
