"""Exact and Monte-Carlo evaluation of a policy on the exercise MDP.

Exact evaluation is finite-horizon policy evaluation on the exact model (no sampling noise)::

    V_H(s) = 0,   V_t(s) = sum_a pi_t(a | s) [R(s, a) + sum_s' T(s' | s, a) V_{t+1}(s')],
    G(pi) = sum_s rho_0(s) V_0(s),

with H = 5K (every exercise is over by then, so G is the return of a whole exercise) and the
reward of the absorbing terminal state fixed at 0 (the env never pays it).
:func:`monte_carlo_return` estimates the same number by playing the native vector env, for
cross-checking.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from caresser_gym._checks import check_int
from caresser_gym.envs.vector import CaresserVectorEnv
from caresser_gym.task.mdp import ExerciseMDP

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
    check_int("horizon", horizon)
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
      mdp: the exact model (:func:`caresser_gym.task.mdp.build_mdp`, or
        ``env.unwrapped.model``).
      policy: (S, A) or (H, S, A) action probabilities, or a :class:`caresser_gym.learning.policy.Policy`.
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
    check_int("n_episodes", n_episodes)
    check_int("batch_size", batch_size)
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
