"""PPO, A2C and DQN from stable-baselines3 on ``Caresser-v0`` or any discrete env (the ``rl`` extra).

torch and stable-baselines3 are imported only inside the functions that need them;
without them :func:`train_sb3` raises an ImportError naming the install command.

Global state. stable-baselines3 seeds Python's, numpy's and torch's global generators; the SB3
trainer saves and restores them (and torch's thread count, set to 1 while training: it is both
faster for these small networks and deterministic), so a caller's global RNG state is left as
it was.
"""

from __future__ import annotations

import contextlib
import random
import time
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from caresser_gym.baselines.configs import (
    _CONFIG_TYPES,
    DEFAULT_CONFIGS,
    INSTALL_HINT,
    SB3_METHODS,
    A2CConfig,
    Checkpoint,
    DQNConfig,
    PPOConfig,
    RLEnvironment,
    TrainingRun,
    check_budgets,
    check_seed,
    training_environment,
)


def _require_sb3():
    try:
        import stable_baselines3
        import torch
    except ImportError as err:
        raise ImportError(
            f"the SB3 baselines need stable-baselines3 and torch ({err.name} is missing); "
            f"install them with: {INSTALL_HINT}"
        ) from None
    return stable_baselines3, torch


def _require_tensorboard() -> None:
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        raise ImportError(
            f"TensorBoard logs need the tensorboard package; install it with: {INSTALL_HINT}"
        ) from None


@contextlib.contextmanager
def _isolated_global_state(torch: Any) -> Iterator[None]:
    """Run with one torch thread and restore the global RNGs SB3's seeding overwrites."""
    python_state = random.getstate()
    numpy_state = np.random.get_state()  # noqa: NPY002 (saved, not used)
    torch_state = torch.get_rng_state()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)
        torch.set_rng_state(torch_state)
        np.random.set_state(numpy_state)  # noqa: NPY002
        random.setstate(python_state)


def sb3_policy_table(model: Any, n_states: int, *, deterministic: bool = True) -> np.ndarray:
    """The (S, A) policy of an SB3 model, queried at every (Discrete) observation.

    Args:
        model: a trained PPO / A2C / DQN model on ``Discrete(S)`` observations.
        n_states: S.
        deterministic: one-hot greedy actions (``model.predict(..., deterministic=True)``), or the
            stochastic policy: the action distribution of PPO / A2C, DQN's epsilon-greedy at its
            current exploration rate.
    """
    _, torch = _require_sb3()
    observations = np.arange(n_states)
    n_actions = int(model.action_space.n)
    if deterministic:
        actions, _ = model.predict(observations, deterministic=True)
        return np.eye(n_actions)[np.asarray(actions, dtype=np.int64)]
    obs_tensor, _ = model.policy.obs_to_tensor(observations)
    with torch.no_grad():
        if hasattr(model.policy, "get_distribution"):
            probs = model.policy.get_distribution(obs_tensor).distribution.probs
            probs = probs.cpu().numpy().astype(np.float64)
            return probs / probs.sum(axis=1, keepdims=True)
        greedy = model.q_net(obs_tensor).argmax(dim=1).cpu().numpy()
    epsilon = float(model.exploration_rate)
    return (1 - epsilon) * np.eye(n_actions)[greedy] + epsilon / n_actions


def train_sb3(
    method: str,
    env_steps: Sequence[int] | int,
    seed: int,
    config: PPOConfig | A2CConfig | DQNConfig | None = None,
    *,
    deterministic: bool = True,
    env_kwargs: dict[str, Any] | None = None,
    env: RLEnvironment | None = None,
    tensorboard_log: str | None = None,
    tb_log_name: str | None = None,
) -> TrainingRun:
    """Train PPO, A2C or DQN with a budget of environment steps (default on ``Caresser-v0``).

    Training stops at the last budget of ``env_steps``; the policy table is taken at every
    budget on the way (within the one run), at the first vector step that reaches it.

    Args:
        method: ``"ppo"``, ``"a2c"`` or ``"dqn"``.
        env_steps: the budget, or increasing checkpoints whose last is the budget.
        seed: seeds the model, its envs (``seed + i`` for env i) and SB3's global generators.
        config: the algorithm's config (default :data:`DEFAULT_CONFIGS`).
        deterministic: checkpoint the greedy policy (True) or the stochastic one.
        env_kwargs: ``Caresser-v0`` arguments (``patient``, ``reward``, ...).
        env: another environment (then ``env_kwargs`` must be None).
        tensorboard_log: a folder for SB3's TensorBoard logs (the ``tensorboard`` package);
            None: no logs.
        tb_log_name: the run's name within it (default the method's name).

    Returns:
        A :class:`TrainingRun` with one checkpoint per budget and the SB3 model.

    Raises:
        ValueError: unknown method, config of the wrong kind, bad budgets or seed, both
            ``env`` and ``env_kwargs``.
        ImportError: stable-baselines3 or torch is missing (names the install command).
    """
    if method not in SB3_METHODS:
        raise ValueError(f"method must be one of {list(SB3_METHODS)}, got {method!r}")
    config = DEFAULT_CONFIGS[method] if config is None else config
    if not isinstance(config, _CONFIG_TYPES[method]):
        raise ValueError(
            f"config for {method!r} must be a {_CONFIG_TYPES[method].__name__}, "
            f"got {type(config).__name__}"
        )
    checkpoints = check_budgets(env_steps)
    seed = check_seed(seed)
    env = training_environment(env, env_kwargs)
    sb3, torch = _require_sb3()
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    import caresser_gym  # noqa: F401  (registers Caresser-v0)

    if tensorboard_log is not None:
        _require_tensorboard()

    algorithm = {"ppo": sb3.PPO, "a2c": sb3.A2C, "dqn": sb3.DQN}[method]

    class CheckpointCallback(BaseCallback):
        """Takes the policy table at each budget; stops training at the last one."""

        def __init__(self) -> None:
            super().__init__()
            self.pending = list(checkpoints)
            self.records: list[Checkpoint] = []
            self.start = 0.0
            self.evaluating = 0.0

        def _on_training_start(self) -> None:
            self.start = time.perf_counter()

        def _on_step(self) -> bool:
            while self.pending and self.num_timesteps >= self.pending[0]:
                began = time.perf_counter()
                table = sb3_policy_table(self.model, n_states, deterministic=deterministic)
                seconds = began - self.start - self.evaluating
                point = Checkpoint(self.pending[0], int(self.num_timesteps), seconds, table)
                self.records.append(point)
                self.evaluating += time.perf_counter() - began
                self.pending.pop(0)
            return bool(self.pending)

    with _isolated_global_state(torch):
        envs = make_vec_env(
            env.env_id,
            n_envs=config.n_envs,
            seed=seed,
            env_kwargs=dict(env.env_kwargs),
            vec_env_cls=DummyVecEnv,
        )
        n_states = int(envs.observation_space.n)
        model = algorithm(
            "MlpPolicy",
            envs,
            seed=seed,
            device="cpu",
            verbose=0,
            tensorboard_log=tensorboard_log,
            **config.kwargs(),
        )
        if tensorboard_log is None:
            # SB3's default logger writes nothing here, yet makes an empty SB3-<time> folder in
            # the temporary directory at every learn(): one per RL cell of a benchmark.
            from stable_baselines3.common.logger import Logger

            model.set_logger(Logger(folder=None, output_formats=[]))
        callback = CheckpointCallback()
        # A margin over the budget: the callback, not SB3's rounding to whole rollouts, stops.
        margin = config.n_envs * getattr(config, "n_steps", 1)
        model.learn(
            total_timesteps=checkpoints[-1] + margin,
            callback=callback,
            tb_log_name=tb_log_name or method,
        )
        envs.close()
    return TrainingRun(method, seed, callback.records, model)
