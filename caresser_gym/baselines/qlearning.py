"""Tabular Q-learning (:class:`caresser_gym.baselines.configs.QLearningConfig`) on a Gymnasium
vector env (Caresser's native one by default), in numpy: no extra needed; and :func:`train`,
which runs any RL baseline (SB3's through :mod:`caresser_gym.baselines.sb3`)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from caresser_gym.baselines.configs import (
    DEFAULT_CONFIGS,
    RL_METHODS,
    SB3_METHODS,
    Checkpoint,
    QLearningConfig,
    RLConfig,
    RLEnvironment,
    TrainingRun,
    check_budgets,
    check_seed,
    training_environment,
)
from caresser_gym.baselines.sb3 import train_sb3


def _epsilon(config: QLearningConfig, steps: int, budget: int) -> float:
    """The exploration rate after ``steps`` of a ``budget`` (linear decay, then constant)."""
    span = config.exploration_fraction * budget
    progress = 1.0 if span == 0 else min(1.0, steps / span)
    return config.epsilon_start + progress * (config.epsilon_end - config.epsilon_start)


def train_q_learning(
    env_steps: Sequence[int] | int,
    seed: int,
    config: QLearningConfig | None = None,
    *,
    env_kwargs: dict[str, Any] | None = None,
    env: RLEnvironment | None = None,
) -> TrainingRun:
    """Tabular Q-learning (:class:`QLearningConfig`) on a vector env.

    Args:
        env_steps: the budget of real transitions, or increasing checkpoints ending with it;
            a checkpoint is taken at the first vector step that reaches it (it may overshoot by
            fewer than ``num_envs`` steps; the checkpoint records the steps actually taken).
        seed: seeds the env (``seed``, sub-env i ``seed + i``) and the agent's generator.
        config: the settings (default :data:`DEFAULT_CONFIGS` ``["q_learning"]``).
        env_kwargs: ``Caresser-v0`` arguments (its native vector env).
        env: another environment (``env.make_vector``; then ``env_kwargs`` must be None).
            A step that ends an episode by ``terminated`` does not bootstrap; one that a time
            limit truncates does.

    Returns:
        A :class:`TrainingRun`; checkpoints hold the greedy policy, ``model`` the (S, A) Q-table.
    """
    config = DEFAULT_CONFIGS["q_learning"] if config is None else config
    if not isinstance(config, QLearningConfig):
        raise ValueError(f"config must be a QLearningConfig, got {type(config).__name__}")
    checkpoints = check_budgets(env_steps)
    seed = check_seed(seed)
    envs = training_environment(env, env_kwargs).make_vector(config.num_envs)
    n_states = int(envs.single_observation_space.n)
    n_actions = int(envs.single_action_space.n)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 1]))  # the agent's stream
    q = np.full((n_states, n_actions), float(config.initial_q))  # Q[s, a]
    visits = np.zeros(n_states * n_actions)  # n(s, a), flat
    state, _ = envs.reset(seed=seed)
    resetting = np.zeros(config.num_envs, dtype=bool)  # NEXT_STEP autoreset: action ignored
    budget, steps, pending, records = checkpoints[-1], 0, list(checkpoints), []
    start = evaluating = 0.0
    start = time.perf_counter()
    while pending:
        epsilon = _epsilon(config, steps, budget)
        explore = rng.random(config.num_envs) < epsilon
        actions = np.where(
            explore, rng.integers(0, n_actions, config.num_envs), q[state].argmax(axis=1)
        )
        next_state, reward, terminated, truncated, _ = envs.step(actions)
        real = ~resetting
        if real.any():
            s, a, r, s_next = state[real], actions[real], reward[real], next_state[real]
            bootstrap = np.where(terminated[real], 0.0, q[s_next].max(axis=1))
            td = r + config.gamma * bootstrap - q[s, a]
            flat = s * n_actions + a
            count = np.bincount(flat, minlength=n_states * n_actions)
            touched = np.flatnonzero(count)
            visits[touched] += count[touched]
            alpha = np.maximum(
                config.min_learning_rate, visits[touched] ** -config.learning_rate_power
            )
            total_td = np.bincount(flat, weights=td, minlength=n_states * n_actions)[touched]
            mean_td = total_td / count[touched]
            q.reshape(-1)[touched] += np.minimum(1.0, count[touched] * alpha) * mean_td
        steps += int(real.sum())
        resetting = terminated | truncated
        state = next_state
        while pending and steps >= pending[0]:
            began = time.perf_counter()
            greedy = np.eye(n_actions)[q.argmax(axis=1)]
            records.append(Checkpoint(pending[0], steps, began - start - evaluating, greedy))
            evaluating += time.perf_counter() - began
            pending.pop(0)
    envs.close()
    return TrainingRun("q_learning", seed, records, q)


def train(
    method: str,
    env_steps: Sequence[int] | int,
    seed: int,
    config: RLConfig | None = None,
    *,
    deterministic: bool = True,
    env_kwargs: dict[str, Any] | None = None,
    env: RLEnvironment | None = None,
    tensorboard_log: str | None = None,
    tb_log_name: str | None = None,
) -> TrainingRun:
    """Train any RL baseline of :data:`RL_METHODS` (dispatches to :func:`train_sb3` or
    :func:`train_q_learning`; TensorBoard logs are SB3's)."""
    if method == "q_learning":
        return train_q_learning(env_steps, seed, config, env_kwargs=env_kwargs, env=env)  # type: ignore[arg-type]
    if method not in SB3_METHODS:
        raise ValueError(f"method must be one of {list(RL_METHODS)}, got {method!r}")
    return train_sb3(
        method,
        env_steps,
        seed,
        config,  # type: ignore[arg-type]
        deterministic=deterministic,
        env_kwargs=env_kwargs,
        env=env,
        tensorboard_log=tensorboard_log,
        tb_log_name=tb_log_name,
    )
