"""Tests of caresser_gym.baselines.protocol: the expert, IRL from its demonstrations, and the
whole comparison at a tiny budget (the SB3 parts skip without stable-baselines3)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from caresser_gym import baselines
from caresser_gym.learning import evaluation

pytestmark = pytest.mark.usefixtures("float64")

# One SB3 budget: two checkpoints in one short run.
SMALL_STEPS = (1_000, 2_000)


@pytest.fixture(scope="module")
def setup(float64):
    return baselines.make_setup(baselines.ComparisonConfig())


def test_random_linear_reward_is_scaled_to_unit_maximum_and_zero_at_the_terminal(mdp):
    reward = baselines.random_linear_reward(mdp, 0)
    assert reward.shape == (mdp.n_states, mdp.n_actions)
    assert np.abs(reward).max() == pytest.approx(1.0)
    assert np.all(reward[mdp.layout.terminal] == 0.0)
    np.testing.assert_array_equal(reward, baselines.random_linear_reward(mdp, 0))
    assert not np.array_equal(reward, baselines.random_linear_reward(mdp, 1))


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (
            lambda: baselines.train("sac", 1_000, 0),
            r"method must be one of \['ppo', 'a2c', 'dqn', 'q_learning'\]",
        ),
        (
            lambda: baselines.train_sb3("ppo", 1_000, 0, baselines.A2CConfig()),
            r"must be a PPOConfig, got A2CConfig",
        ),
        (lambda: baselines.train_sb3("ppo", (), 0), r"env_steps must give at least one budget"),
        (lambda: baselines.train_sb3("ppo", (0,), 0), r"env_steps must be a positive int, got 0"),
        (lambda: baselines.train_sb3("ppo", 1_000, -3), r"seed must be an int >= 0, got -3"),
        (
            lambda: baselines.train_q_learning(1_000, 0, baselines.PPOConfig()),
            r"config must be a QLearningConfig",
        ),
    ],
)
def test_bad_training_arguments_raise_value_errors(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_expert_is_between_random_and_optimal(setup):
    assert setup.random_return < setup.expert_return < setup.optimal.value
    assert setup.expert_policy.shape == (setup.mdp.horizon, setup.mdp.n_states, setup.mdp.n_actions)
    np.testing.assert_allclose(setup.expert_policy.sum(axis=-1), 1.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_irl_from_300_demonstrations_reaches_95_percent_of_the_experts_return(setup, seed):
    demos = baselines.sample_expert_demonstrations(setup, 300, seed)
    policy, reward, _ = baselines.fit_irl(setup, demos)
    assert reward.shape == (setup.mdp.n_states, setup.mdp.n_actions)
    value = evaluation.policy_return(setup.mdp, policy, setup.reward)
    assert setup.expert_return > 0
    assert value >= 0.95 * setup.expert_return
    assert value <= setup.optimal.value + 1e-9


@pytest.mark.parametrize("reward_seed", [0, 1])
def test_irl_recovers_a_random_linear_reward_to_95_percent_of_the_expert(reward_seed):
    config = baselines.ComparisonConfig(ground_truth="random-linear", reward_seed=reward_seed)
    setup = baselines.make_setup(config)
    assert setup.env_kwargs["reward"] is setup.reward
    policy, _, _ = baselines.fit_irl(setup, baselines.sample_expert_demonstrations(setup, 300, 0))
    value = evaluation.policy_return(setup.mdp, policy, setup.reward)
    # Normalised by the random policy, since a random reward's returns can be of either sign.
    gained = (value - setup.random_return) / (setup.expert_return - setup.random_return)
    assert gained >= 0.95
    assert value <= setup.optimal.value + 1e-9


def test_expert_demonstrations_are_reproducible_under_a_seed(setup):
    first = baselines.sample_expert_demonstrations(setup, 20, 7)
    again = baselines.sample_expert_demonstrations(setup, 20, 7)
    other = baselines.sample_expert_demonstrations(setup, 20, 8)
    assert np.asarray(first.states).shape == (20, setup.mdp.horizon)
    for a, b in zip(first[:3], again[:3], strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first.actions, other.actions)


TINY = baselines.ComparisonConfig(seeds=(0, 1), n_demonstrations=(10, 30), env_steps=SMALL_STEPS)


@pytest.fixture(scope="module")
def tiny_results(float64):
    pytest.importorskip("stable_baselines3")
    return baselines.compare(TINY)


@pytest.mark.slow
def test_compare_returns_one_tidy_row_per_method_seed_and_budget(tiny_results):
    assert list(tiny_results.columns) == baselines.RESULT_COLUMNS
    counts = tiny_results.groupby("method").size().to_dict()
    assert counts == {
        "optimal": 2,
        "expert": 2,
        "random": 2,
        "mce_irl": 4,
        "ppo": 4,
        "a2c": 4,
        "dqn": 4,
        "q_learning": 4,
    }
    irl_rows = tiny_results[tiny_results["kind"] == "irl"]
    assert (irl_rows["env_steps"] == 0).all() and (irl_rows["demo_transitions"] > 0).all()
    rl_rows = tiny_results[tiny_results["kind"] == "rl"]
    assert (rl_rows["env_steps"] >= rl_rows["budget"]).all()
    assert (rl_rows["n_demonstrations"] == 0).all()
    assert set(rl_rows["budget"]) == set(SMALL_STEPS)


@pytest.mark.slow
def test_no_learner_beats_the_value_iteration_upper_bound(tiny_results):
    optimal = tiny_results.attrs["optimal_return"]
    assert (tiny_results["return"] <= optimal + 1e-9).all()
    assert (tiny_results["normalised_return"] <= 1 + 1e-9).all()
    reference = tiny_results.set_index("method").loc[["optimal", "random"]]
    np.testing.assert_allclose(reference["normalised_return"].to_numpy(), [1, 1, 0, 0], atol=1e-12)


@pytest.mark.slow
def test_compare_reproduces_its_results_under_fixed_seeds_and_shows_its_progress(
    tiny_results, capsys
):
    capsys.readouterr()
    again = baselines.compare(TINY, progress=True)
    bar = capsys.readouterr().err
    cells = len(TINY.seeds) * (1 + len(TINY.methods))
    assert "comparison" in bar and f"{cells}/{cells}" in bar, bar
    columns = [c for c in baselines.RESULT_COLUMNS if c != "wall_clock_s"]
    pd.testing.assert_frame_equal(tiny_results[columns], again[columns])
