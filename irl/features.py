"""Rewards and features normalised to the state-action form used by every planner.

The planners work with a state-action reward r(s, a), shape (S, A), and MCE-IRL with
state-action features phi(s, a), shape (S, A, F), and the linear reward of the paper's Eq. 11,

.. math:: R_\\theta(s, a) = \\sum_k \\theta_k \\phi_k(s, a).

Other forms are reduced to these:

* state rewards r(s), (S,), and state features phi(s), (S, F), are repeated over actions;
* transition rewards r(s, a, s'), (S, A, S), and features phi(s, a, s'), (S, A, S, F), are
  replaced by their expectation under the transition, ``sum_s' P(s' | s, a) r(s, a, s')``.
  This is exact for planning (the soft and hard Bellman backups only see the expected reward)
  and is used for both the learner and the demonstrator in MCE-IRL, so the feature-matching
  gradient stays exact.

In absorbing states the normalised reward and features are zero for every action (see
:mod:`irl.mdp`).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from irl import _checks
from irl.mdp import TabularMDP


def _live(mdp: TabularMDP, dtype: Any) -> jax.Array:
    """(S,) 1 for live states, 0 for absorbing ones."""
    return 1 - mdp.absorbing.astype(dtype)


@jax.jit
def state_action_reward(mdp: TabularMDP, reward: Any) -> jax.Array:
    """Normalises a reward to the state-action form r(s, a), zero in absorbing states.

    Args:
        mdp: the MDP.
        reward: r(s) (S,), r(s, a) (S, A) or r(s, a, s') (S, A, S) (dense indices s' also for
            sparse MDPs).

    Returns:
        (S, A) reward in the promoted dtype of ``reward`` and ``mdp.transition``.

    Raises:
        ValueError: ``reward`` has none of the accepted shapes.
    """
    n_states, n_actions = mdp.n_states, mdp.n_actions
    reward = jnp.asarray(reward)
    dtype = _checks.float_dtype(reward, mdp.transition)
    reward = reward.astype(dtype)
    if reward.shape == (n_states,):
        reward = jnp.broadcast_to(reward[:, None], (n_states, n_actions))
    elif reward.shape == (n_states, n_actions):
        pass
    elif reward.shape == (n_states, n_actions, n_states):
        reward = _expect_over_next(mdp, reward)
    else:
        raise ValueError(
            f"reward must have shape (S,), (S, A) or (S, A, S) with S={n_states}, A={n_actions}; "
            f"got {_checks.shape_str(reward.shape)}"
        )
    return reward * _live(mdp, dtype)[:, None]


@jax.jit
def state_action_features(mdp: TabularMDP, features: Any) -> jax.Array:
    """Normalises features to the state-action form phi(s, a), zero in absorbing states.

    Args:
        mdp: the MDP.
        features: phi(s) (S, F), phi(s, a) (S, A, F) or phi(s, a, s') (S, A, S, F).

    Returns:
        (S, A, F) features in the promoted dtype of ``features`` and ``mdp.transition``.

    Raises:
        ValueError: ``features`` has none of the accepted shapes.
    """
    n_states, n_actions = mdp.n_states, mdp.n_actions
    features = jnp.asarray(features)
    dtype = _checks.float_dtype(features, mdp.transition)
    features = features.astype(dtype)
    shape = features.shape
    if features.ndim == 2 and shape[0] == n_states:
        features = jnp.broadcast_to(features[:, None, :], (n_states, n_actions, shape[1]))
    elif features.ndim == 3 and shape[:2] == (n_states, n_actions):
        pass
    elif features.ndim == 4 and shape[:3] == (n_states, n_actions, n_states):
        features = jnp.moveaxis(
            jax.vmap(lambda f: _expect_over_next(mdp, f), in_axes=-1)(features), 0, -1
        )
    else:
        raise ValueError(
            f"features must have shape (S, F), (S, A, F) or (S, A, S, F) with S={n_states}, "
            f"A={n_actions}; got {_checks.shape_str(shape)}"
        )
    return features * _live(mdp, dtype)[:, None, None]


@jax.jit
def linear_reward(features: jax.Array, theta: jax.Array) -> jax.Array:
    """The linear reward of Eq. 11, ``R(s, a) = theta . phi(s, a)``.

    Args:
        features: (S, A, F) state-action features.
        theta: (F,) reward weights.

    Returns:
        (S, A) reward.
    """
    return features @ theta


def one_hot_features(
    n_states: int, n_actions: int | None = None, *, dtype: Any = None
) -> jax.Array:
    """Indicator features: one per state, or one per state-action pair.

    Args:
        n_states: S.
        n_actions: A; None gives state indicators.
        dtype: floating dtype (default: JAX's default float).

    Returns:
        (S, S) state indicators, or (S, A, S * A) state-action indicators with
        ``phi[s, a, s * A + a] = 1``.
    """
    n_states = _checks.check_positive_int("n_states", n_states)
    dtype = dtype if dtype is not None else _checks.float_dtype(jnp.float64)
    if n_actions is None:
        return jnp.eye(n_states, dtype=dtype)
    n_actions = _checks.check_positive_int("n_actions", n_actions)
    return jnp.eye(n_states * n_actions, dtype=dtype).reshape(
        n_states, n_actions, n_states * n_actions
    )


def _expect_over_next(mdp: TabularMDP, values: jax.Array) -> jax.Array:
    """(S, A, S) function of (s, a, s') -> (S, A) expectation over s' ~ P(. | s, a)."""
    if mdp.successors is None:
        return jnp.sum(mdp.transition * values, axis=-1)
    n_states, n_actions = mdp.n_states, mdp.n_actions
    rows = jnp.arange(n_states)[:, None, None]
    cols = jnp.arange(n_actions)[None, :, None]
    return jnp.sum(mdp.transition * values[rows, cols, mdp.successors], axis=-1)
