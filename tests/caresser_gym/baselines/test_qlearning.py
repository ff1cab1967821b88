"""Tests of caresser_gym.baselines.qlearning."""

from __future__ import annotations

import numpy as np
import pytest
from references import uniform_policy

from caresser_gym import baselines
from caresser_gym.learning import evaluation

pytestmark = pytest.mark.usefixtures("float64")


def test_q_learning_trains_and_evaluates_on_caresser(mdp):
    run = baselines.train_q_learning((1_000, 50_000), seed=0)
    assert run.model.shape == (mdp.n_states, mdp.n_actions)
    assert [point.budget for point in run.checkpoints] == [1_000, 50_000]
    for point, budget in zip(run.checkpoints, (1_000, 50_000), strict=True):
        assert budget <= point.env_steps < budget + baselines.QLearningConfig().num_envs
    best = evaluation.optimal_policy(mdp).value
    random_return = evaluation.policy_return(mdp, uniform_policy(mdp))
    final = evaluation.policy_return(mdp, run.checkpoints[-1].policy)
    assert final <= best + 1e-9
    assert (final - random_return) / (best - random_return) > 0.5  # well above random


def test_fixed_seeds_reproduce_q_learning_exactly():
    first = baselines.train_q_learning(3_000, seed=5)
    second = baselines.train_q_learning(3_000, seed=5)
    np.testing.assert_array_equal(first.model, second.model)
    assert first.checkpoints[-1].env_steps == second.checkpoints[-1].env_steps
    assert not np.array_equal(first.model, baselines.train_q_learning(3_000, seed=6).model)
