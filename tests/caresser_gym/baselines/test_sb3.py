"""Tests of caresser_gym.baselines.sb3 (skipped without stable-baselines3; CI installs the rl
extra). Budgets are small: SB3 trains about 1.5k-8k steps/s here."""

from __future__ import annotations

import random
import sys

import numpy as np
import pytest

from caresser_gym import baselines
from caresser_gym.learning import evaluation

pytestmark = pytest.mark.usefixtures("float64")


# One SB3 budget for the trainer tests: two checkpoints in one short run.
SMALL_STEPS = (1_000, 2_000)


@pytest.mark.parametrize("method", baselines.SB3_METHODS)
def test_each_sb3_baseline_trains_and_evaluates_on_caresser(mdp, method):
    pytest.importorskip("stable_baselines3")
    run = baselines.train_sb3(method, SMALL_STEPS, seed=0)
    assert [point.budget for point in run.checkpoints] == list(SMALL_STEPS)
    assert [point.env_steps for point in run.checkpoints] == list(SMALL_STEPS)
    assert run.model.num_timesteps == SMALL_STEPS[-1]
    seconds = [point.seconds for point in run.checkpoints]
    assert 0 < seconds[0] <= seconds[1]
    best = evaluation.optimal_policy(mdp).value
    for point in run.checkpoints:
        assert point.policy.shape == (mdp.n_states, mdp.n_actions)
        np.testing.assert_allclose(point.policy.sum(axis=1), 1.0)
        assert -10 < evaluation.policy_return(mdp, point.policy) <= best + 1e-9


def test_sb3_policy_table_answers_like_predict_on_each_state(mdp):
    pytest.importorskip("stable_baselines3")
    run = baselines.train_sb3("ppo", 1_024, seed=1)
    table = baselines.sb3_policy_table(run.model, mdp.n_states)
    for state in (0, 5, 17, 40):
        action, _ = run.model.predict(state, deterministic=True)
        assert table[state].argmax() == int(action)
    stochastic = baselines.sb3_policy_table(run.model, mdp.n_states, deterministic=False)
    np.testing.assert_allclose(stochastic.sum(axis=1), 1.0)
    assert np.all(stochastic > 0)


def test_dqn_stochastic_table_is_epsilon_greedy(mdp):
    pytest.importorskip("stable_baselines3")
    run = baselines.train_sb3("dqn", 1_000, seed=0)
    table = baselines.sb3_policy_table(run.model, mdp.n_states, deterministic=False)
    epsilon = run.model.exploration_rate
    np.testing.assert_allclose(table.max(axis=1), 1 - epsilon + epsilon / mdp.n_actions)


@pytest.mark.parametrize("method", ["ppo", "dqn"])
def test_fixed_seeds_reproduce_sb3_results_exactly(method):
    pytest.importorskip("stable_baselines3")
    first = baselines.train_sb3(method, 1_500, seed=3, deterministic=False)
    second = baselines.train_sb3(method, 1_500, seed=3, deterministic=False)
    other = baselines.train_sb3(method, 1_500, seed=4, deterministic=False)
    np.testing.assert_array_equal(first.checkpoints[-1].policy, second.checkpoints[-1].policy)
    assert not np.array_equal(first.checkpoints[-1].policy, other.checkpoints[-1].policy)


def test_sb3_training_leaves_the_global_random_state_and_threads_untouched():
    pytest.importorskip("stable_baselines3")
    import torch

    random.seed(11)
    np.random.seed(11)  # noqa: NPY002 (the legacy global state is what SB3 overwrites)
    torch.manual_seed(11)
    threads = torch.get_num_threads()
    expected = (random.random(), np.random.random(), torch.rand(1).item())  # noqa: NPY002
    random.seed(11)
    np.random.seed(11)  # noqa: NPY002
    torch.manual_seed(11)
    baselines.train_sb3("a2c", 512, seed=0)
    assert (random.random(), np.random.random(), torch.rand(1).item()) == expected  # noqa: NPY002
    assert torch.get_num_threads() == threads


@pytest.mark.parametrize("method", ["ppo", "dqn"])
def test_sb3_training_leaves_nothing_in_the_temporary_directory(method, tmp_path, monkeypatch):
    pytest.importorskip("stable_baselines3")
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    baselines.train_sb3(method, 256, seed=0)
    assert list(tmp_path.iterdir()) == []


def test_missing_sb3_names_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    with pytest.raises(ImportError, match=r'pip install "caresser-gym\[rl\]"'):
        baselines.train_sb3("ppo", 1_000, seed=0)
