"""Tests of caresser_gym.baselines.configs: every validation path of the RL configs."""

from __future__ import annotations

import pytest

from caresser_gym import baselines


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: baselines.PPOConfig(n_envs=0), r"n_envs must be a positive int, got 0"),
        (lambda: baselines.PPOConfig(learning_rate=0.0), r"learning_rate must be > 0, got 0.0"),
        (lambda: baselines.PPOConfig(gamma=1.5), r"gamma must be in \(0, 1\], got 1.5"),
        (lambda: baselines.PPOConfig(batch_size=2048), r"batch_size must be <= n_envs \* n_steps"),
        (lambda: baselines.PPOConfig(net_arch=[64]), r"net_arch must be a non-empty tuple"),
        (lambda: baselines.PPOConfig(ent_coef=-0.1), r"ent_coef must be >= 0, got -0.1"),
        (lambda: baselines.A2CConfig(n_steps=0), r"n_steps must be a positive int, got 0"),
        (lambda: baselines.A2CConfig(gae_lambda=2.0), r"gae_lambda must be in \[0, 1\], got 2.0"),
        (lambda: baselines.DQNConfig(learning_starts=-1), r"learning_starts must be an int >= 0"),
        (
            lambda: baselines.DQNConfig(exploration_final_eps=1.5),
            r"exploration_final_eps must be in \[0, 1\], got 1.5",
        ),
        (
            lambda: baselines.QLearningConfig(learning_rate_power=0.4),
            r"learning_rate_power must be in \(0.5, 1\], got 0.4",
        ),
        (
            lambda: baselines.QLearningConfig(epsilon_start=0.1, epsilon_end=0.2),
            r"epsilon_end must be <= epsilon_start = 0.1, got 0.2",
        ),
        (lambda: baselines.QLearningConfig(num_envs=True), r"num_envs must be a positive int"),
    ],
)
def test_bad_configs_raise_value_errors_naming_the_field_and_value(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_configs_are_frozen():
    config = baselines.PPOConfig()
    with pytest.raises(AttributeError):
        config.n_envs = 2


def test_sb3_kwargs_carry_every_hyperparameter_but_n_envs():
    kwargs = baselines.DQNConfig().kwargs()
    assert "n_envs" not in kwargs and "net_arch" not in kwargs
    assert kwargs["policy_kwargs"] == {"net_arch": [64, 64]}
    assert kwargs["gamma"] == 1.0 and kwargs["learning_starts"] == 1_000
