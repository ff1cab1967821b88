"""RL baselines on ``Caresser-v0`` and the IRL-versus-RL comparison protocol (issue 6).

Baselines (the ``rl`` extra: ``pip install "caresser-gym[rl]"``; torch and stable-baselines3 are
imported only inside the functions that need them):

* :func:`train_sb3`: PPO, A2C and DQN from stable-baselines3 with the typed frozen configs
  :class:`PPOConfig`, :class:`A2CConfig` and :class:`DQNConfig`;
* :func:`train_q_learning`: tabular Q-learning in numpy on the native vector env
  (:class:`QLearningConfig`; no extra needed);
* :func:`optimal_policy`: the optimal policy under the env's reward by value iteration on the
  exact model, the upper bound of every learner.

Every trainer takes a budget of environment steps and a seed, and returns a
:class:`TrainingRun` whose checkpoints hold the (S, A) policy table at several step counts
within one training run (the learning curve).

Exact evaluation. :func:`expected_return` is finite-horizon policy evaluation on the exact model
(no sampling noise)::

    V_H(s) = 0,   V_t(s) = sum_a pi_t(a | s) [R(s, a) + sum_s' T(s' | s, a) V_{t+1}(s')],
    G(pi) = sum_s rho_0(s) V_0(s),

with H = 5K (every exercise is over by then, so G is the return of a whole exercise) and the
reward of the absorbing terminal state fixed at 0 (the env never pays it).
:func:`monte_carlo_return` estimates the same number by playing the native vector env, for
cross-checking.

The comparison (:func:`compare`, documented in the README's "IRL versus RL"): an expert, the
MCE (soft-optimal) policy of :func:`irl.soft_value_iteration` under ``rationality`` times a
hidden ground-truth reward (the env's ``reward_matrix``, or a random linear reward in the
CARESSER features), gives N demonstrations; IRL is :func:`irl.mce_irl` on them with
:func:`caresser_gym.features.caresser_features`, then the greedy planned policy; RL is each
SB3 algorithm and Q-learning on the true reward with a budget of environment steps. The result
is a tidy :class:`pandas.DataFrame`, one row per method x seed x budget (:data:`RESULT_COLUMNS`);
:func:`summarise` adds the mean and a 95% confidence interval over seeds.

Global state. stable-baselines3 seeds Python's, numpy's and torch's global generators; the SB3
trainer saves and restores them (and torch's thread count, set to 1 while training: it is both
faster for these small networks and deterministic), so a caller's global RNG state is left as
it was. Everything else takes explicit seeds or ``numpy.random.Generator``s.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import os
import random
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from caresser_gym._io import write_atomic, write_json_atomic
from caresser_gym.env import CaresserVectorEnv, build_mdp, make_profile
from caresser_gym.features import caresser_features
from caresser_gym.mdp import ExerciseMDP
from caresser_gym.metrics import action_match
from caresser_gym.policy import LearningConfig, fit_reward, irl_mdp, plan

INSTALL_HINT = 'pip install "caresser-gym[rl]"'
SB3_METHODS = ("ppo", "a2c", "dqn")
RL_METHODS = (*SB3_METHODS, "q_learning")
IRL_METHOD = "mce_irl"
REFERENCE_METHODS = ("optimal", "expert", "random")
GROUND_TRUTHS = ("env", "random-linear")
RESULT_COLUMNS = [
    "method",
    "kind",
    "seed",
    "budget",
    "env_steps",
    "n_demonstrations",
    "demo_transitions",
    "return",
    "normalised_return",
    "action_match",
    "wall_clock_s",
]
"""Columns of :func:`compare`'s table. ``kind`` is ``rl``, ``irl`` or ``reference``;
``budget`` the nominal budget (env steps for RL, demonstrations for IRL, 0 for the references);
``env_steps`` the environment steps used (0 for IRL and the references; an RL checkpoint is
taken at the first vector step that reaches its budget, so Q-learning may overshoot it by
fewer than ``num_envs`` steps); ``n_demonstrations`` and
``demo_transitions`` the demonstrations given (0 for RL); ``return`` the exact expected return
under the true reward; ``normalised_return`` (random policy = 0, optimal = 1);
``action_match`` Eq. 2 against the expert's greedy policy over reachable states (for the
uniform random policy the chance level 1 / A);
``wall_clock_s`` training (or planning) seconds, evaluation excluded."""


# --- configs ------------------------------------------------------------------------------------


def _check_positive_int(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be a positive int, got {value!r}")


def _check_positive(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise ValueError(f"{name} must be a number > 0, got {value!r}")


def _check_fraction(name: str, value: Any, *, open_low: bool = False) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    ok = ok and (0 < value <= 1 if open_low else 0 <= value <= 1)
    if not ok:
        interval = "(0, 1]" if open_low else "[0, 1]"
        raise ValueError(f"{name} must be in {interval}, got {value!r}")


def _check_net_arch(value: Any) -> None:
    if (
        not isinstance(value, tuple)
        or not value
        or not all(
            isinstance(width, int) and not isinstance(width, bool) and width >= 1 for width in value
        )
    ):
        raise ValueError(f"net_arch must be a non-empty tuple of positive ints, got {value!r}")


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """stable-baselines3 PPO settings for Caresser-v0.

    Why these values: an exercise lasts at most 20 moves and its return is undiscounted, so
    ``gamma = 1``. Eight envs x 128 steps give rollouts of 1,024 moves (about 100 exercises),
    which keeps the advantage estimates of this noisy patient model usable, and eight envs
    make SB3 about 7x faster per step here than one. The one-hot observation and seven actions
    need only a small (64, 64) network, and a learning rate of 1e-3 (above SB3's 3e-4) suits
    budgets of tens of thousands of steps. The best levels of many states differ by a few
    hundredths in return, so a small entropy bonus (0.01) keeps PPO from committing early.

    Attributes:
      n_envs: parallel ``Caresser-v0`` copies (a DummyVecEnv).
      learning_rate, n_steps, batch_size, n_epochs, gamma, gae_lambda, clip_range, ent_coef,
        vf_coef, max_grad_norm: as in ``stable_baselines3.PPO``.
      net_arch: hidden layer widths of the policy and value networks.
    """

    n_envs: int = 8
    learning_rate: float = 1e-3
    n_steps: int = 128
    batch_size: int = 256
    n_epochs: int = 4
    gamma: float = 1.0
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    net_arch: tuple[int, ...] = (64, 64)

    def __post_init__(self) -> None:
        for name in ("n_envs", "n_steps", "batch_size", "n_epochs"):
            _check_positive_int(name, getattr(self, name))
        for name in ("learning_rate", "clip_range", "max_grad_norm"):
            _check_positive(name, getattr(self, name))
        _check_fraction("gamma", self.gamma, open_low=True)
        _check_fraction("gae_lambda", self.gae_lambda)
        for name in ("ent_coef", "vf_coef"):
            if not isinstance(getattr(self, name), int | float) or getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if self.batch_size > self.n_envs * self.n_steps:
            raise ValueError(
                f"batch_size must be <= n_envs * n_steps = {self.n_envs * self.n_steps}, "
                f"got {self.batch_size!r}"
            )
        _check_net_arch(self.net_arch)

    def kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``stable_baselines3.PPO`` (``n_envs`` excluded)."""
        fields = dataclasses.asdict(self)
        fields.pop("n_envs")
        fields["policy_kwargs"] = {"net_arch": list(fields.pop("net_arch"))}
        return fields


@dataclasses.dataclass(frozen=True)
class A2CConfig:
    """stable-baselines3 A2C settings for Caresser-v0.

    Why these values: ``gamma = 1`` (undiscounted exercises of at most 20 moves); eight envs
    x 8 steps give 64 moves per update (SB3's default, one env x 5 steps, makes very noisy
    updates on this stochastic patient, and eight envs run about 8x faster per step); SB3's
    RMSprop learning rate 7e-4; ``gae_lambda = 1`` is A2C's plain n-step return. Entropy
    bonus and network as for :class:`PPOConfig`.

    Attributes:
      n_envs: parallel ``Caresser-v0`` copies.
      learning_rate, n_steps, gamma, gae_lambda, ent_coef, vf_coef, max_grad_norm: as in
        ``stable_baselines3.A2C``.
      net_arch: hidden layer widths.
    """

    n_envs: int = 8
    learning_rate: float = 7e-4
    n_steps: int = 8
    gamma: float = 1.0
    gae_lambda: float = 1.0
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    net_arch: tuple[int, ...] = (64, 64)

    def __post_init__(self) -> None:
        for name in ("n_envs", "n_steps"):
            _check_positive_int(name, getattr(self, name))
        for name in ("learning_rate", "max_grad_norm"):
            _check_positive(name, getattr(self, name))
        _check_fraction("gamma", self.gamma, open_low=True)
        _check_fraction("gae_lambda", self.gae_lambda)
        for name in ("ent_coef", "vf_coef"):
            if not isinstance(getattr(self, name), int | float) or getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        _check_net_arch(self.net_arch)

    def kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``stable_baselines3.A2C`` (``n_envs`` excluded)."""
        fields = dataclasses.asdict(self)
        fields.pop("n_envs")
        fields["policy_kwargs"] = {"net_arch": list(fields.pop("net_arch"))}
        return fields


@dataclasses.dataclass(frozen=True)
class DQNConfig:
    """stable-baselines3 DQN settings for Caresser-v0.

    Why these values: ``gamma = 1`` (undiscounted, at most 20 moves); four envs with one
    gradient step per vector step (one update per 4 moves, SB3's default ratio) run about 1.5x
    faster per step than one env; learning starts after 1,000 moves (about 100 exercises, every
    early state visited); a 50,000-move buffer holds a whole small-budget run; the target
    network is copied every 500 gradient steps; epsilon falls from 1 to 0.05 over the first 30%
    of the budget. A learning rate of 5e-4 and batches of 64 learn within tens of thousands of
    moves without diverging on the patient's noisy outcomes.

    Attributes:
      n_envs: parallel ``Caresser-v0`` copies.
      learning_rate, buffer_size, learning_starts, batch_size, train_freq, gradient_steps,
        target_update_interval, exploration_fraction, exploration_initial_eps,
        exploration_final_eps, gamma: as in ``stable_baselines3.DQN`` (``train_freq`` counts
        vector steps).
      net_arch: hidden layer widths of the Q-network.
    """

    n_envs: int = 4
    learning_rate: float = 5e-4
    buffer_size: int = 50_000
    learning_starts: int = 1_000
    batch_size: int = 64
    train_freq: int = 1
    gradient_steps: int = 1
    target_update_interval: int = 500
    exploration_fraction: float = 0.3
    exploration_initial_eps: float = 1.0
    exploration_final_eps: float = 0.05
    gamma: float = 1.0
    net_arch: tuple[int, ...] = (64, 64)

    def __post_init__(self) -> None:
        for name in (
            "n_envs",
            "buffer_size",
            "batch_size",
            "train_freq",
            "gradient_steps",
            "target_update_interval",
        ):
            _check_positive_int(name, getattr(self, name))
        if (
            isinstance(self.learning_starts, bool)
            or not isinstance(self.learning_starts, int)
            or self.learning_starts < 0
        ):
            raise ValueError(f"learning_starts must be an int >= 0, got {self.learning_starts!r}")
        _check_positive("learning_rate", self.learning_rate)
        _check_fraction("gamma", self.gamma, open_low=True)
        for name in ("exploration_fraction", "exploration_initial_eps", "exploration_final_eps"):
            _check_fraction(name, getattr(self, name))
        _check_net_arch(self.net_arch)

    def kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``stable_baselines3.DQN`` (``n_envs`` excluded)."""
        fields = dataclasses.asdict(self)
        fields.pop("n_envs")
        fields["policy_kwargs"] = {"net_arch": list(fields.pop("net_arch"))}
        return fields


@dataclasses.dataclass(frozen=True)
class QLearningConfig:
    """Tabular Q-learning (Watkins) with epsilon-greedy exploration on the native vector env.

    The update, for each real transition (s, a, r, s') of the ``num_envs`` sub-environments::

        Q(s, a) <- Q(s, a) + alpha_n(s, a) * (r + gamma * [s' live] * max_b Q(s', b) - Q(s, a))
        alpha_n(s, a) = max(min_learning_rate, n(s, a) ** -learning_rate_power)

    with n(s, a) the visits so far (including this one). A power in (1/2, 1] satisfies the
    Robbins-Monro conditions (Even-Dar and Mansour, "Learning rates for Q-learning", JMLR 2003,
    found 0.7-0.85 fastest), which matters here because the patient's outcomes are noisy: a
    constant rate never averages them out. The k transitions of one (s, a) in one vector step
    are applied as one update of rate ``min(1, k alpha)`` on their mean TD error.

    Exploration: epsilon falls linearly from ``epsilon_start`` to ``epsilon_end`` over the first
    ``exploration_fraction`` of the budget, then stays. Greedy ties go to the lowest level.

    Attributes:
      num_envs: sub-environments of :class:`caresser_gym.env.CaresserVectorEnv` (16 keeps the
        per-step numpy overhead low while the schedule still sees each step's transitions).
      gamma: discount (1: exercises are short and undiscounted).
      learning_rate_power, min_learning_rate: the step-size schedule above.
      epsilon_start, epsilon_end, exploration_fraction: the exploration schedule.
      initial_q: the starting Q-values.
    """

    num_envs: int = 16
    gamma: float = 1.0
    learning_rate_power: float = 0.7
    min_learning_rate: float = 0.0
    epsilon_start: float = 1.0
    epsilon_end: float = 0.05
    exploration_fraction: float = 0.5
    initial_q: float = 0.0

    def __post_init__(self) -> None:
        _check_positive_int("num_envs", self.num_envs)
        _check_fraction("gamma", self.gamma, open_low=True)
        if not isinstance(self.learning_rate_power, int | float) or not (
            0.5 < self.learning_rate_power <= 1
        ):
            raise ValueError(
                f"learning_rate_power must be in (0.5, 1], got {self.learning_rate_power!r}"
            )
        for name in ("min_learning_rate", "epsilon_start", "epsilon_end", "exploration_fraction"):
            _check_fraction(name, getattr(self, name))
        if self.epsilon_end > self.epsilon_start:
            raise ValueError(
                f"epsilon_end must be <= epsilon_start = {self.epsilon_start!r}, "
                f"got {self.epsilon_end!r}"
            )
        if not isinstance(self.initial_q, int | float) or not np.isfinite(self.initial_q):
            raise ValueError(f"initial_q must be a finite number, got {self.initial_q!r}")


RLConfig = PPOConfig | A2CConfig | DQNConfig | QLearningConfig
DEFAULT_CONFIGS: dict[str, RLConfig] = {
    "ppo": PPOConfig(),
    "a2c": A2CConfig(),
    "dqn": DQNConfig(),
    "q_learning": QLearningConfig(),
}
_CONFIG_TYPES = {
    "ppo": PPOConfig,
    "a2c": A2CConfig,
    "dqn": DQNConfig,
    "q_learning": QLearningConfig,
}


# --- exact evaluation ---------------------------------------------------------------------------


def _policy_array(policy: Any, n_states: int, n_actions: int, horizon: int) -> np.ndarray:
    """(H, S, A) float64 probabilities from a (S, A) / (H', S, A) array or a ``Policy``."""
    probs = np.asarray(getattr(policy, "probabilities", policy), dtype=np.float64)
    if probs.shape == (n_states, n_actions):
        probs = np.broadcast_to(probs, (horizon, n_states, n_actions))
    elif probs.ndim != 3 or probs.shape[1:] != (n_states, n_actions) or probs.shape[0] < horizon:
        raise ValueError(
            f"policy must have shape (S, A) = {(n_states, n_actions)} or (H, S, A) with "
            f"H >= {horizon}, got {probs.shape}"
        )
    if not np.all(np.isfinite(probs)) or np.any(probs < 0):
        raise ValueError("policy probabilities must be finite and non-negative")
    sums = probs[:horizon].sum(axis=-1)
    worst = np.unravel_index(np.argmax(np.abs(sums - 1)), sums.shape)
    if abs(sums[worst] - 1) > 1e-6:
        raise ValueError(
            f"policy rows must sum to 1; (t, s) = {tuple(int(i) for i in worst)} sums to "
            f"{float(sums[worst])!r}"
        )
    return probs[:horizon]


def _reward_array(mdp: ExerciseMDP, reward: Any) -> np.ndarray:
    """(S, A) float64 reward (default the MDP's), zero in the terminal state."""
    table = mdp.reward_matrix if reward is None else np.asarray(reward, dtype=np.float64)
    if table.shape != (mdp.n_states, mdp.n_actions):
        raise ValueError(
            f"reward must have shape (S, A) = {(mdp.n_states, mdp.n_actions)}, got {table.shape}"
        )
    if not np.all(np.isfinite(table)):
        raise ValueError("reward must be finite, got NaN or infinite entries")
    table = table.copy()
    table[mdp.layout.terminal] = 0.0
    return table


def policy_evaluation(
    transition: np.ndarray, reward: np.ndarray, policy: np.ndarray, *, horizon: int
) -> np.ndarray:
    """Finite-horizon policy evaluation by backward induction.

    ``V[H] = 0`` and ``V[t, s] = sum_a pi[t, s, a] (R[s, a] + sum_s' T[s, a, s'] V[t + 1, s'])``.

    Args:
      transition: (S, A, S) transition probabilities, rows sum to 1.
      reward: (S, A) expected reward (absorbing states should have reward 0).
      policy: (S, A) stationary or (H, S, A) time-indexed action probabilities.
      horizon: H >= 1.

    Returns:
      (H + 1, S) the values ``V[t, s]`` of following the policy from state s at time t.
    """
    _check_positive_int("horizon", horizon)
    transition = np.asarray(transition, dtype=np.float64)
    reward = np.asarray(reward, dtype=np.float64)
    n_states, n_actions = reward.shape
    if transition.shape != (n_states, n_actions, n_states):
        raise ValueError(
            f"transition must have shape (S, A, S) = {(n_states, n_actions, n_states)}, "
            f"got {transition.shape}"
        )
    pi = _policy_array(policy, n_states, n_actions, horizon)
    values = np.zeros((horizon + 1, n_states))  # V[t, s]
    for t in range(horizon - 1, -1, -1):
        q_t = reward + transition @ values[t + 1]  # (S, A)
        values[t] = np.einsum("sa,sa->s", pi[t], q_t)
    return values


def expected_return(mdp: ExerciseMDP, policy: Any, reward: Any = None) -> float:
    """The exact expected return of a policy from the initial state distribution.

    Args:
      mdp: the exact model (:func:`caresser_gym.env.build_mdp`, or ``env.unwrapped.model``).
      policy: (S, A) or (H, S, A) action probabilities, or a :class:`caresser_gym.policy.Policy`.
      reward: (S, A) reward to evaluate under; default ``mdp.reward_matrix``. The terminal
        state's reward is taken as 0.

    Returns:
      ``sum_s rho_0(s) V_0(s)`` over the horizon H = 5K (every exercise ends within it).
    """
    values = policy_evaluation(
        mdp.transition_matrix, _reward_array(mdp, reward), policy, horizon=mdp.horizon
    )
    return float(mdp.initial_state_dist @ values[0])


class OptimalPlan(NamedTuple):
    """The optimal policy of a finite-horizon undiscounted MDP (the upper bound)."""

    policy: np.ndarray
    """(S, A) one-hot greedy policy of the first step (optimal and stationary: every exercise
    ends within the horizon from any state); ties go to the lowest level."""
    q: np.ndarray
    """(S, A) optimal Q-values of the first step."""
    value: float
    """The optimal expected return from the initial state distribution."""


def optimal_policy(mdp: ExerciseMDP, reward: Any = None) -> OptimalPlan:
    """Value iteration (backward induction over H = 5K steps) on the exact model, in float64.

    ``Q[t] = R + T V[t + 1]``, ``V[t] = max_a Q[t]``, ``V[H] = 0``; the first step's greedy
    policy is returned (:class:`OptimalPlan`).

    Args:
      mdp: the exact model.
      reward: (S, A) reward; default ``mdp.reward_matrix`` (terminal reward taken as 0).
    """
    reward = _reward_array(mdp, reward)
    transition = mdp.transition_matrix
    v_tp1 = np.zeros(mdp.n_states)
    for _ in range(mdp.horizon):
        q_t = reward + transition @ v_tp1  # (S, A)
        v_tp1 = q_t.max(axis=1)
    policy = np.eye(mdp.n_actions)[q_t.argmax(axis=1)]
    return OptimalPlan(policy, q_t, float(mdp.initial_state_dist @ v_tp1))


class MonteCarloReturn(NamedTuple):
    """A Monte-Carlo estimate of the expected return."""

    mean: float
    stderr: float
    """Standard error of the mean (sample SD / sqrt(n))."""
    n_episodes: int


def monte_carlo_return(
    policy: Any,
    n_episodes: int,
    rng: np.random.Generator,
    *,
    batch_size: int = 4096,
    **env_kwargs: Any,
) -> MonteCarloReturn:
    """Estimate a policy's return by playing whole exercises in the native vector env.

    Args:
      policy: (S, A) or (H, S, A) action probabilities (or a ``Policy``).
      n_episodes: exercises to play.
      rng: draws the actions and the env seeds.
      batch_size: exercises played at once.
      **env_kwargs: ``Caresser-v0`` arguments (``patient``, ``patient_seed``, ``reward``, ...).

    Returns:
      The mean return, its standard error and the number of episodes.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    _check_positive_int("n_episodes", n_episodes)
    _check_positive_int("batch_size", batch_size)
    returns = []
    remaining = int(n_episodes)
    probs = None
    while remaining > 0:
        count = min(remaining, batch_size)
        envs = CaresserVectorEnv(count, max_episode_steps=None, **env_kwargs)
        model = envs.model
        if probs is None:
            probs = _policy_array(policy, model.n_states, model.n_actions, model.horizon)
            cdf = np.cumsum(probs, axis=-1)
            cdf /= cdf[..., -1:]
        state, _ = envs.reset(seed=int(rng.integers(2**31)))
        total = np.zeros(count)
        live = np.ones(count, dtype=bool)
        for t in range(model.horizon):
            u = rng.random(count)
            actions = (cdf[t, state] <= u[:, None]).sum(axis=1)
            state, reward, terminated, _, _ = envs.step(actions)
            total += np.where(live, reward, 0.0)
            live &= ~terminated
        if live.any():
            raise RuntimeError("an exercise lasted longer than the horizon")  # cannot happen
        returns.append(total)
        remaining -= count
    values = np.concatenate(returns)
    stderr = float(values.std(ddof=1) / np.sqrt(values.size)) if values.size > 1 else float("nan")
    return MonteCarloReturn(float(values.mean()), stderr, int(values.size))


# --- training -----------------------------------------------------------------------------------


class Checkpoint(NamedTuple):
    """A learner's policy at one point of its training run."""

    budget: int
    """The checkpoint asked for (environment steps)."""
    env_steps: int
    """Environment steps (real transitions) taken so far (>= budget)."""
    seconds: float
    """Training wall-clock so far, checkpoint evaluation excluded."""
    policy: np.ndarray
    """(S, A) action probabilities (one-hot for greedy policies)."""


class TrainingRun(NamedTuple):
    """One training run of an RL baseline."""

    method: str
    seed: int
    checkpoints: list[Checkpoint]
    """In increasing ``env_steps``; the last one is the final policy."""
    model: Any
    """The trained SB3 model, or the (S, A) Q-table of Q-learning."""


def _check_checkpoints(env_steps: Sequence[int] | int) -> tuple[int, ...]:
    steps = (env_steps,) if isinstance(env_steps, int | np.integer) else tuple(env_steps)
    if not steps:
        raise ValueError("env_steps must give at least one budget, got an empty sequence")
    for value in steps:
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise ValueError(f"env_steps must be positive ints, got {value!r}")
    if any(b <= a for a, b in itertools.pairwise(steps)):
        raise ValueError(f"env_steps must be strictly increasing, got {list(steps)!r}")
    return tuple(int(v) for v in steps)


def _check_seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, got {seed!r}")
    return int(seed)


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
) -> TrainingRun:
    """Train PPO, A2C or DQN on ``Caresser-v0`` with a budget of environment steps.

    Training stops at the last budget of ``env_steps``; the policy table is taken at every
    budget on the way (within the one run), at the first vector step that reaches it.

    Args:
      method: ``"ppo"``, ``"a2c"`` or ``"dqn"``.
      env_steps: the budget, or increasing checkpoints whose last is the budget.
      seed: seeds the model, its envs (``seed + i`` for env i) and SB3's global generators.
      config: the algorithm's config (default :data:`DEFAULT_CONFIGS`).
      deterministic: checkpoint the greedy policy (True) or the stochastic one.
      env_kwargs: ``Caresser-v0`` arguments (``patient``, ``reward``, ...).

    Returns:
      A :class:`TrainingRun` with one checkpoint per budget and the SB3 model.

    Raises:
      ValueError: unknown method, config of the wrong kind, bad budgets or seed.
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
    checkpoints = _check_checkpoints(env_steps)
    seed = _check_seed(seed)
    sb3, torch = _require_sb3()
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    import caresser_gym  # noqa: F401  (registers Caresser-v0)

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

    env_kwargs = dict(env_kwargs or {})
    with _isolated_global_state(torch):
        envs = make_vec_env(
            "Caresser-v0",
            n_envs=config.n_envs,
            seed=seed,
            env_kwargs=env_kwargs,
            vec_env_cls=DummyVecEnv,
        )
        n_states = int(envs.observation_space.n)
        model = algorithm("MlpPolicy", envs, seed=seed, device="cpu", verbose=0, **config.kwargs())
        callback = CheckpointCallback()
        # A margin over the budget: the callback, not SB3's rounding to whole rollouts, stops.
        margin = config.n_envs * getattr(config, "n_steps", 1)
        model.learn(total_timesteps=checkpoints[-1] + margin, callback=callback)
        envs.close()
    return TrainingRun(method, seed, callback.records, model)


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
    checkpoints = _check_checkpoints(env_steps)
    seed = _check_seed(seed)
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


def train(
    method: str,
    env_steps: Sequence[int] | int,
    seed: int,
    config: RLConfig | None = None,
    *,
    deterministic: bool = True,
    env_kwargs: dict[str, Any] | None = None,
) -> TrainingRun:
    """Train any RL baseline of :data:`RL_METHODS` (dispatches to :func:`train_sb3` or
    :func:`train_q_learning`)."""
    if method == "q_learning":
        return train_q_learning(env_steps, seed, config, env_kwargs=env_kwargs)  # type: ignore[arg-type]
    if method not in SB3_METHODS:
        raise ValueError(f"method must be one of {list(RL_METHODS)}, got {method!r}")
    return train_sb3(
        method, env_steps, seed, config, deterministic=deterministic, env_kwargs=env_kwargs
    )


# --- the comparison protocol --------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class ComparisonConfig:
    """The IRL-versus-RL comparison (module docstring; README "IRL versus RL").

    Attributes:
      seeds: one run of every method per seed (the seed draws the demonstrations and seeds
        the RL runs).
      n_demonstrations: the numbers N of expert demonstrations given to IRL (the first N of
        one sample per seed, so the sets are nested).
      env_steps: increasing environment-step budgets at which every RL run is evaluated; the
        last is each run's budget.
      methods: the RL methods to run (a subset of :data:`RL_METHODS`); IRL and the references
        (optimal, expert, random) always run.
      ground_truth: the hidden reward: ``"env"`` (the env's ``reward_matrix``) or
        ``"random-linear"`` (theta ~ N(0, I) from ``reward_seed`` in the CARESSER features,
        scaled to max |R| = 1 over live states; the RL envs are made with this reward).
      reward_seed: seed of the random linear reward.
      rationality: beta; the expert is the MCE policy of soft value iteration under beta * R
        (beta = 1 is the plain soft-optimal policy, larger is closer to optimal). The reward's
        per-move scale is about 1 while the best levels' returns differ by hundredths, so
        beta = 1 gives an expert barely better than random; the default 10 gives a stochastic
        but competent expert (its return is reported as the ``expert`` reference).
      patient, patient_seed: the patient (``Caresser-v0``'s arguments).
      deterministic: evaluate the greedy policies of PPO, A2C and DQN (True, as SB3's
        ``evaluate_policy(deterministic=True)``) or their stochastic ones (DQN's
        epsilon-greedy at its current rate); Q-learning and IRL are always evaluated greedily.
      irl: MCE-IRL and planning settings (:class:`caresser_gym.policy.LearningConfig`; greedy
        planning is required).
      rl_configs: per-method configs overriding :data:`DEFAULT_CONFIGS`, as (method, config)
        pairs.
    """

    seeds: tuple[int, ...] = (0, 1, 2)
    n_demonstrations: tuple[int, ...] = (3, 10, 30, 100, 300)
    env_steps: tuple[int, ...] = (1_000, 2_000, 5_000, 10_000, 20_000, 50_000)
    methods: tuple[str, ...] = RL_METHODS
    ground_truth: str = "env"
    reward_seed: int = 0
    rationality: float = 10.0
    patient: str = "default"
    patient_seed: int | None = None
    deterministic: bool = True
    irl: LearningConfig = dataclasses.field(default_factory=LearningConfig)
    rl_configs: tuple[tuple[str, RLConfig], ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.seeds, tuple) or not self.seeds:
            raise ValueError(f"seeds must be a non-empty tuple of ints, got {self.seeds!r}")
        for seed in self.seeds:
            _check_seed(seed)
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct, got {self.seeds!r}")
        if not isinstance(self.n_demonstrations, tuple) or not self.n_demonstrations:
            raise ValueError(
                f"n_demonstrations must be a non-empty tuple of positive ints, "
                f"got {self.n_demonstrations!r}"
            )
        for count in self.n_demonstrations:
            _check_positive_int("n_demonstrations", count)
        if not isinstance(self.env_steps, tuple):
            raise ValueError(f"env_steps must be a tuple of ints, got {self.env_steps!r}")
        if self.methods:
            _check_checkpoints(self.env_steps)
        if not isinstance(self.methods, tuple) or any(m not in RL_METHODS for m in self.methods):
            raise ValueError(
                f"methods must be a tuple from {list(RL_METHODS)}, got {self.methods!r}"
            )
        if self.ground_truth not in GROUND_TRUTHS:
            raise ValueError(
                f"ground_truth must be one of {list(GROUND_TRUTHS)}, got {self.ground_truth!r}"
            )
        _check_seed(self.reward_seed)
        _check_positive("rationality", self.rationality)
        if not isinstance(self.irl, LearningConfig):
            raise ValueError(f"irl must be a LearningConfig, got {type(self.irl).__name__}")
        if not self.irl.deterministic or self.irl.infinite:
            raise ValueError(
                "irl must plan greedily over the finite horizon (deterministic=True, "
                f"infinite=False), got {self.irl!r}"
            )
        for entry in self.rl_configs:
            if not isinstance(entry, tuple) or len(entry) != 2 or entry[0] not in RL_METHODS:
                raise ValueError(
                    f"rl_configs must hold (method, config) pairs with a method from "
                    f"{list(RL_METHODS)}, got {entry!r}"
                )
            if not isinstance(entry[1], _CONFIG_TYPES[entry[0]]):
                raise ValueError(
                    f"rl_configs[{entry[0]!r}] must be a {_CONFIG_TYPES[entry[0]].__name__}, "
                    f"got {type(entry[1]).__name__}"
                )

    def rl_config(self, method: str) -> RLConfig:
        """The config of one RL method (an override or the default)."""
        return dict(self.rl_configs).get(method, DEFAULT_CONFIGS[method])


class ComparisonSetup(NamedTuple):
    """What every method of one comparison shares."""

    mdp: ExerciseMDP
    """The exact model under the true reward."""
    reward: np.ndarray
    """(S, A) the hidden true reward (0 in the terminal state)."""
    env_kwargs: dict[str, Any]
    """``Caresser-v0`` arguments of the RL envs (they pay the true reward)."""
    features: np.ndarray
    """(S, A, F) the CARESSER features IRL uses."""
    expert_policy: np.ndarray
    """(H, S, A) the expert's soft-optimal policy."""
    expert_greedy: np.ndarray
    """(S,) the expert's most likely level in each state (at t = 0)."""
    optimal: OptimalPlan
    expert_return: float
    random_return: float


def random_linear_reward(mdp: ExerciseMDP, seed: int) -> np.ndarray:
    """(S, A) ``phi . theta`` with theta ~ N(0, I), scaled to max |R| = 1 over live states.

    Args:
      mdp: the exact model (its CARESSER features, :func:`caresser_features`).
      seed: seeds theta's generator.
    """
    features = caresser_features(mdp)
    theta = np.random.default_rng(_check_seed(seed)).standard_normal(features.shape[-1])
    reward = features @ theta  # (S, A)
    reward[mdp.layout.terminal] = 0.0
    return reward / np.abs(reward).max()


def make_setup(config: ComparisonConfig = ComparisonConfig()) -> ComparisonSetup:
    """Build the true reward, the expert and the reference returns of a comparison."""
    import irl

    profile = make_profile(config.patient, patient_seed=config.patient_seed)
    env_kwargs: dict[str, Any] = {"patient": profile}
    if config.ground_truth == "env":
        mdp = build_mdp(profile)
        reward = _reward_array(mdp, None)
    else:
        reward = random_linear_reward(build_mdp(profile), config.reward_seed)
        mdp = build_mdp(profile, reward)
        env_kwargs["reward"] = reward
    plan = irl.soft_value_iteration(irl_mdp(mdp, config.irl), config.rationality * reward)
    expert = np.array(plan.policy, dtype=np.float64)
    expert /= expert.sum(axis=-1, keepdims=True)
    uniform = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)
    return ComparisonSetup(
        mdp=mdp,
        reward=reward,
        env_kwargs=env_kwargs,
        features=caresser_features(mdp),
        expert_policy=expert,
        expert_greedy=expert[0].argmax(axis=1),
        optimal=optimal_policy(mdp, reward),
        expert_return=expected_return(mdp, expert, reward),
        random_return=expected_return(mdp, uniform, reward),
    )


def _row(setup: ComparisonSetup, method: str, kind: str, seed: int, policy: np.ndarray, **fields):
    """One tidy result row: the exact return, normalised return and action match of a policy."""
    value = expected_return(setup.mdp, policy, setup.reward)
    span = setup.optimal.value - setup.random_return
    greedy = np.asarray(policy)
    greedy = greedy[0] if greedy.ndim == 3 else greedy
    row = {
        "method": method,
        "kind": kind,
        "seed": int(seed),
        "budget": 0,
        "env_steps": 0,
        "n_demonstrations": 0,
        "demo_transitions": 0,
        "return": value,
        "normalised_return": (value - setup.random_return) / span if span > 0 else float("nan"),
        "action_match": action_match(
            greedy.argmax(axis=1), setup.expert_greedy, setup.mdp.layout.reachable
        ),
        "wall_clock_s": 0.0,
    }
    row.update(fields)
    return row


def run_references(setup: ComparisonSetup, seed: int) -> list[dict[str, Any]]:
    """Rows of the optimal (value iteration), expert and uniform random policies."""
    began = time.perf_counter()
    optimal = optimal_policy(setup.mdp, setup.reward)
    seconds = time.perf_counter() - began
    uniform = np.full((setup.mdp.n_states, setup.mdp.n_actions), 1.0 / setup.mdp.n_actions)
    return [
        _row(setup, "optimal", "reference", seed, optimal.policy, wall_clock_s=seconds),
        _row(setup, "expert", "reference", seed, setup.expert_policy),
        # A uniform policy has no greedy action: its match is the chance level 1 / A.
        _row(setup, "random", "reference", seed, uniform, action_match=1 / setup.mdp.n_actions),
    ]


def sample_expert_demonstrations(setup: ComparisonSetup, n_demonstrations: int, seed: int):
    """N expert demonstrations (an :class:`irl.Demonstrations` of (N, H) numpy arrays)."""
    import irl

    _check_positive_int("n_demonstrations", n_demonstrations)
    rng = np.random.default_rng(np.random.SeedSequence([_check_seed(seed), 2]))
    return irl.sample_demonstrations(irl_mdp(setup.mdp), setup.expert_policy, n_demonstrations, rng)


def fit_irl(setup: ComparisonSetup, demonstrations, config: LearningConfig | None = None):
    """MCE-IRL on demonstrations with the CARESSER features, then the greedy planned policy.

    Returns:
      ``(policy, reward, result)``: the (S, A) one-hot policy, the learnt (S, A) reward and
      the :class:`irl.MCEIRLResult`.
    """
    config = LearningConfig() if config is None else config
    reward, result = fit_reward(setup.mdp, demonstrations, config)
    policy, _ = plan(setup.mdp, reward, config)
    return np.asarray(policy.probabilities), reward, result


def run_irl(
    setup: ComparisonSetup, seed: int, config: ComparisonConfig = ComparisonConfig()
) -> list[dict[str, Any]]:
    """Rows of MCE-IRL for each number of demonstrations (nested samples of one seed)."""
    import irl

    counts = sorted(config.n_demonstrations)
    demos = sample_expert_demonstrations(setup, counts[-1], seed)
    rows = []
    for count in counts:
        subset = irl.Demonstrations(*(np.asarray(x)[:count] for x in demos[:3]))
        began = time.perf_counter()
        policy, _, _ = fit_irl(setup, subset, config.irl)
        seconds = time.perf_counter() - began
        rows.append(
            _row(
                setup,
                IRL_METHOD,
                "irl",
                seed,
                policy,
                budget=count,
                n_demonstrations=count,
                demo_transitions=int(np.asarray(subset.mask).sum()),
                wall_clock_s=seconds,
            )
        )
    return rows


def warm_up_irl(setup: ComparisonSetup, config: ComparisonConfig = ComparisonConfig()) -> float:
    """Run MCE-IRL once so that JAX compiles it; returns the seconds it took (compilation)."""
    began = time.perf_counter()
    fit_irl(setup, sample_expert_demonstrations(setup, 2, 0), config.irl)
    return time.perf_counter() - began


def run_rl(
    setup: ComparisonSetup, method: str, seed: int, config: ComparisonConfig = ComparisonConfig()
) -> list[dict[str, Any]]:
    """Rows of one RL training run, one per checkpoint of ``config.env_steps``."""
    run = train(
        method,
        config.env_steps,
        seed,
        config.rl_config(method),
        deterministic=config.deterministic,
        env_kwargs=setup.env_kwargs,
    )
    return [
        _row(
            setup,
            method,
            "rl",
            seed,
            point.policy,
            budget=point.budget,
            env_steps=point.env_steps,
            wall_clock_s=point.seconds,
        )
        for point in run.checkpoints
    ]


def compare(config: ComparisonConfig = ComparisonConfig()) -> pd.DataFrame:
    """Run the whole comparison: references, MCE-IRL and every RL method, for every seed.

    Returns:
      The tidy table (:data:`RESULT_COLUMNS`), one row per method x seed x budget. IRL times
      exclude JAX's one-off compilation (``df.attrs["irl_compile_s"]``).
    """
    setup = make_setup(config)
    compile_s = warm_up_irl(setup, config)
    rows = []
    for seed in config.seeds:
        rows += run_references(setup, seed)
        rows += run_irl(setup, seed, config)
        for method in config.methods:
            rows += run_rl(setup, method, seed, config)
    table = pd.DataFrame(rows, columns=RESULT_COLUMNS)
    table.attrs.update(
        irl_compile_s=compile_s,
        optimal_return=setup.optimal.value,
        expert_return=setup.expert_return,
        random_return=setup.random_return,
    )
    return table


def t_quantile_975(dof: int) -> float:
    """The 97.5% quantile of Student's t with ``dof`` degrees of freedom (scipy)."""
    from scipy.stats import t

    return float(t.ppf(0.975, dof))


def confidence_interval(values: Sequence[float]) -> tuple[float, float]:
    """Mean and 95% t-interval half-width of a sample (half-width NaN for one value).

    Args:
      values: (N,) the per-seed results.
    """
    data = np.asarray(values, dtype=np.float64)
    if data.ndim != 1 or data.size == 0:
        raise ValueError(f"values must be a non-empty 1-D sequence, got shape {data.shape}")
    if data.size == 1:
        return float(data[0]), float("nan")
    half = t_quantile_975(data.size - 1) * data.std(ddof=1) / np.sqrt(data.size)
    return float(data.mean()), float(half)


SUMMARY_KEYS = ["method", "kind", "budget"]
SUMMARY_MEANS = ["env_steps", "n_demonstrations", "demo_transitions"]
SUMMARY_VALUES = ["return", "normalised_return", "action_match", "wall_clock_s"]


def summarise(results: pd.DataFrame) -> pd.DataFrame:
    """Mean and 95% CI over seeds of each method x budget.

    Args:
      results: :func:`compare`'s table (or rows with its columns).

    Returns:
      One row per (method, kind, budget) with ``n_seeds``, the means of ``env_steps``,
      ``n_demonstrations`` and ``demo_transitions``, and, for each of return,
      normalised_return, action_match and wall_clock_s, ``<name>_mean`` and ``<name>_ci95``
      (the t-interval half-width), in the order the rows first appear.
    """
    missing = [c for c in RESULT_COLUMNS if c not in results.columns]
    if missing:
        raise ValueError(f"results lack the columns {missing}")
    out = []
    for key, group in results.groupby(SUMMARY_KEYS, sort=False):
        entry = dict(zip(SUMMARY_KEYS, key, strict=True))
        entry["n_seeds"] = int(group["seed"].nunique())
        for name in SUMMARY_MEANS:
            entry[name] = float(group[name].mean())
        for name in SUMMARY_VALUES:
            mean, half = confidence_interval(group[name].to_numpy())
            entry[f"{name}_mean"], entry[f"{name}_ci95"] = mean, half
        out.append(entry)
    return pd.DataFrame(out)


def to_records(table: pd.DataFrame) -> list[dict[str, Any]]:
    """A table as JSON-serialisable records (numpy scalars to Python, NaN to None)."""
    records = []
    for row in table.to_dict(orient="records"):
        clean = {}
        for name, value in row.items():
            if isinstance(value, np.generic):
                value = value.item()
            if isinstance(value, float) and not np.isfinite(value):
                value = None
            clean[name] = value
        records.append(clean)
    return records


def write_results(results: pd.DataFrame, folder: str | os.PathLike) -> list[Path]:
    """Write ``results.csv``, ``results.json`` (records and the run's attrs) and
    ``summary.csv`` into ``folder``, atomically."""
    folder = Path(folder)
    summary = summarise(results)
    paths = [
        write_atomic(folder / "results.csv", lambda tmp: results.to_csv(tmp, index=False)),
        write_json_atomic(
            folder / "results.json",
            {
                "attrs": {k: float(v) for k, v in results.attrs.items()},
                "rows": to_records(results),
            },
        ),
        write_atomic(folder / "summary.csv", lambda tmp: summary.to_csv(tmp, index=False)),
    ]
    return paths


__all__ = [
    "DEFAULT_CONFIGS",
    "INSTALL_HINT",
    "IRL_METHOD",
    "RESULT_COLUMNS",
    "RL_METHODS",
    "SB3_METHODS",
    "A2CConfig",
    "Checkpoint",
    "ComparisonConfig",
    "ComparisonSetup",
    "DQNConfig",
    "MonteCarloReturn",
    "OptimalPlan",
    "PPOConfig",
    "QLearningConfig",
    "TrainingRun",
    "compare",
    "confidence_interval",
    "expected_return",
    "fit_irl",
    "make_setup",
    "monte_carlo_return",
    "optimal_policy",
    "policy_evaluation",
    "random_linear_reward",
    "run_irl",
    "run_references",
    "run_rl",
    "sample_expert_demonstrations",
    "sb3_policy_table",
    "summarise",
    "to_records",
    "train",
    "train_q_learning",
    "train_sb3",
    "warm_up_irl",
    "write_results",
]
