"""Plain NumPy MCE-IRL in the style of imitation's ``mce_irl`` (the benchmarks' reference).

The structure follows imitation 1.0.1 (``mce_partition_fh``, ``mce_occupancy_measures`` and the
``MCEIRL`` training step): a dense (S, A, S) transition, a backward loop over t with a
vectorised log-sum-exp, a forward loop over t and over actions, and Adam on a linear reward.
Two things differ so that it computes exactly what ``irl`` computes (and the timings compare the
same algorithm): the reward is state-action (S, A) and the occupancy stops at t = H - 1 with the
planner's discount. The log-sum-exp is NumPy's (max-shifted), not SciPy's, which is faster.

Also here: the benchmark problems (a random MDP of the CARESSER size and seals-style windy cliff
grids), built with NumPy only.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


def logsumexp(values: np.ndarray, axis: int) -> np.ndarray:
    """Max-shifted log-sum-exp over ``axis``."""
    peak = values.max(axis=axis, keepdims=True)
    return (peak + np.log(np.exp(values - peak).sum(axis=axis, keepdims=True))).squeeze(axis)


def soft_value_iteration(transition, reward, horizon, discount):
    """imitation's ``mce_partition_fh`` with a state-action reward: V (H, S), Q, pi (H, S, A)."""
    n_states, n_actions, _ = transition.shape
    values = np.zeros((horizon, n_states))
    q = np.zeros((horizon, n_states, n_actions))
    q[horizon - 1] = reward
    values[horizon - 1] = logsumexp(q[horizon - 1], axis=1)
    for t in reversed(range(horizon - 1)):
        q[t] = reward + discount * (transition @ values[t + 1])
        values[t] = logsumexp(q[t], axis=1)
    policy = np.exp(q - values[:, :, None])
    return values, q, policy


def occupancy(transition, initial, policy, horizon, discount):
    """imitation's ``mce_occupancy_measures`` loop (t < H): discounted D (S, A)."""
    n_states, n_actions, _ = transition.shape
    state = np.zeros((horizon, n_states))
    state[0] = initial
    for t in range(1, horizon):
        for a in range(n_actions):
            visits = state[t - 1] * policy[t - 1, :, a]
            state[t] += visits @ transition[:, a, :]
    weights = discount ** np.arange(horizon)
    return np.einsum("t,ts,tsa->sa", weights, state, policy)


class AdamState(NamedTuple):
    step: int
    mu: np.ndarray
    nu: np.ndarray


def adam_init(theta: np.ndarray) -> AdamState:
    return AdamState(0, np.zeros_like(theta), np.zeros_like(theta))


def adam_update(grad, state: AdamState, learning_rate, b1=0.9, b2=0.999, eps=1e-8):
    """optax.adam's update, in NumPy."""
    step = state.step + 1
    mu = b1 * state.mu + (1 - b1) * grad
    nu = b2 * state.nu + (1 - b2) * grad**2
    mu_hat = mu / (1 - b1**step)
    nu_hat = nu / (1 - b2**step)
    return -learning_rate * mu_hat / (np.sqrt(nu_hat) + eps), AdamState(step, mu, nu)


def mce_step(problem, theta, adam_state, learning_rate=0.05):
    """One MCE-IRL iteration: plan, occupancy, feature gap (Eq. 12), Adam update."""
    transition, initial, features, demo_features, horizon, discount = problem
    reward = features @ theta
    _, _, policy = soft_value_iteration(transition, reward, horizon, discount)
    visits = occupancy(transition, initial, policy, horizon, discount)
    gap = np.einsum("sa,saf->f", visits, features) - demo_features
    update, adam_state = adam_update(gap, adam_state, learning_rate)
    return theta + update, adam_state, gap


def mce_solve(problem, theta0, *, max_iterations, gap_tol, learning_rate=0.05):
    """imitation-style training loop: stop when max |gap| <= gap_tol or at the cap."""
    theta, adam_state = theta0.copy(), adam_init(theta0)
    for iteration in range(max_iterations):
        new_theta, new_state, gap = mce_step(problem, theta, adam_state, learning_rate)
        if np.abs(gap).max() <= gap_tol:
            return theta, iteration
        theta, adam_state = new_theta, new_state
    return theta, max_iterations


# ------------------------------------------------------------------------- benchmark problems
def random_transition(rng, n_states, n_actions, n_successors=None):
    """Dirichlet rows over all states, or over ``n_successors`` random states per (s, a)."""
    if n_successors is None:
        return rng.dirichlet(np.ones(n_states), size=(n_states, n_actions))
    transition = np.zeros((n_states, n_actions, n_states))
    for s in range(n_states):
        for a in range(n_actions):
            targets = rng.choice(n_states, size=n_successors, replace=False)
            transition[s, a, targets] = rng.dirichlet(np.ones(n_successors))
    return transition


def windy_cliff(width, height, fail_p=0.3):
    """seals' CliffWorld: 4 diagonal moves, wind pushes one row up with probability fail_p.

    Row 0 holds the start (column 0), the cliff and the goal (last column); cliff and goal are
    self-loops. Returns ``transition`` (S, A, S), ``initial`` (S,), state ``features`` (S, 4)
    (x, y, cliff, goal) and the seals state reward (S,) (-1 default, -10 cliff, +10 goal).
    """
    n_states, n_actions = width * height, 4
    transition = np.zeros((n_states, n_actions, n_states))
    reward = np.zeros(n_states)
    features = np.zeros((n_states, 4))
    for row in range(height):
        for col in range(width):
            state = row * width + col
            cliff = row == 0 and 0 < col < width - 1
            goal = row == 0 and col == width - 1
            reward[state] = -10.0 if cliff else (10.0 if goal else -1.0)
            features[state] = [col / (width - 1), row / (height - 1), cliff, goal]
            if cliff or goal:
                transition[state, :, state] = 1.0
                continue
            for action in range(n_actions):
                new_row = np.clip(row + (-1 if action & 1 else 1), 0, height - 1)
                new_col = np.clip(col + (-1 if action & 2 else 1), 0, width - 1)
                wind_row = np.clip(row - 1, 0, height - 1)
                transition[state, action, new_row * width + new_col] += 1 - fail_p
                transition[state, action, wind_row * width + col] += fail_p
    initial = np.zeros(n_states)
    initial[0] = 1.0
    return transition, initial, features, reward


# --------------------------------------------------------------- imitation's own structure
def imitation_soft_value_iteration(transition, state_reward, horizon):
    """imitation 1.0.1's ``mce_partition_fh``: state reward (S,), scipy's logsumexp, undiscounted
    planning (imitation plans without the discount during training)."""
    import scipy.special

    n_states, n_actions, _ = transition.shape
    values = np.full((horizon, n_states), -np.inf)
    q = np.zeros((horizon, n_states, n_actions))
    q[horizon - 1] = state_reward[:, None]
    values[horizon - 1] = scipy.special.logsumexp(q[horizon - 1], axis=1)
    for t in reversed(range(horizon - 1)):
        q[t] = state_reward[:, None] + transition @ values[t + 1]
        values[t] = scipy.special.logsumexp(q[t], axis=1)
    return np.exp(q - values[:, :, None])


def imitation_occupancy(transition, initial, policy, horizon):
    """imitation's ``mce_occupancy_measures`` loop, summed over t < H (irl's indexing)."""
    n_states, n_actions, _ = transition.shape
    state = np.zeros((horizon + 1, n_states))
    state[0] = initial
    for t in range(horizon):
        for a in range(n_actions):
            visits = state[t] * policy[t, :, a]
            state[t + 1] += visits @ transition[:, a, :]
    return state[:horizon].sum(0)


def imitation_step(problem, theta, adam_state, learning_rate=0.05):
    """One ``MCEIRL._train_step`` with a linear reward on the observation matrix (S, F)."""
    transition, initial, observations, demo_state, horizon = problem
    state_reward = observations @ theta
    policy = imitation_soft_value_iteration(transition, state_reward, horizon)
    visits = imitation_occupancy(transition, initial, policy, horizon)
    grad = (visits - demo_state) @ observations
    update, adam_state = adam_update(grad, adam_state, learning_rate)
    return theta + update, adam_state, grad
