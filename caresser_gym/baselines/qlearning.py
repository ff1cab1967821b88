"""Tabular Q-learning on the native vector env (:class:`caresser_gym.baselines.configs.
QLearningConfig`), in numpy: no extra needed."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from caresser_gym.baselines.configs import (
    DEFAULT_CONFIGS,
    Checkpoint,
    QLearningConfig,
    TrainingRun,
    check_budgets,
    check_seed,
)
from caresser_gym.envs.vector import CaresserVectorEnv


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
) -> TrainingRun:
    """Tabular Q-learning (:class:`QLearningConfig`) on the native vector env.

    Args:
        env_steps: the budget of real transitions, or increasing checkpoints ending with it;
            a checkpoint is taken at the first vector step that reaches it (it may overshoot by
            fewer than ``num_envs`` steps; the checkpoint records the steps actually taken).
        seed: seeds the env (``seed``, sub-env i ``seed + i``) and the agent's generator.
        config: the settings (default :data:`DEFAULT_CONFIGS` ``["q_learning"]``).
        env_kwargs: ``Caresser-v0`` arguments.

    Returns:
        A :class:`TrainingRun`; checkpoints hold the greedy policy, ``model`` the (S, A) Q-table.
    """
    config = DEFAULT_CONFIGS["q_learning"] if config is None else config
    if not isinstance(config, QLearningConfig):
        raise ValueError(f"config must be a QLearningConfig, got {type(config).__name__}")
    checkpoints = check_budgets(env_steps)
    seed = check_seed(seed)
    envs = CaresserVectorEnv(config.num_envs, max_episode_steps=None, **(env_kwargs or {}))
    model = envs.model
    n_states, n_actions = model.n_states, model.n_actions
    terminal = model.layout.terminal
    rng = np.random.default_rng(np.random.SeedSequence([seed, 1]))  # the agent's stream
    q = np.full((n_states, n_actions), float(config.initial_q))  # Q[s, a]
    q[terminal] = 0.0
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
        next_state, reward, terminated, _, _ = envs.step(actions)
        real = ~resetting
        if real.any():
            s, a, r, s_next = state[real], actions[real], reward[real], next_state[real]
            bootstrap = np.where(s_next == terminal, 0.0, q[s_next].max(axis=1))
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
        resetting = terminated.copy()
        state = next_state
        while pending and steps >= pending[0]:
            began = time.perf_counter()
            greedy = np.eye(n_actions)[q.argmax(axis=1)]
            records.append(Checkpoint(pending[0], steps, began - start - evaluating, greedy))
            evaluating += time.perf_counter() - began
            pending.pop(0)
    return TrainingRun("q_learning", seed, records, q)
