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

MCE-IRL keeps each kind of feature in its cheapest form (:class:`FeatureModel`): state features
stay (S, F) and meet the *state* occupancy, state-action features are one flat (A S, F) matrix,
and one-hot (indicator) features, including the tabular rewards ``features="state"`` (theta is
R(s), (S,)) and ``features="state_action"`` (theta is R(s, a), (S, A)), are stored as indices:
the reward is a gather and the feature expectation a segment sum, with no feature matrix.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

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


# ------------------------------------------------------------------------------ feature models
#: Tabular rewards: ``features="state"`` (theta is R(s)) or ``"state_action"`` (theta is R(s, a)).
TABULAR = ("state", "state_action")


@dataclasses.dataclass(frozen=True)
class FeatureModel:
    """Features in the cheapest form for MCE-IRL's inner loop (a pytree; ``kind`` is static).

    Attributes:
        kind: "state" (``matrix`` (S, F)), "state_action" (``matrix`` (A S, F), row
            ``a S + s``), "state_index" (``index`` (S,)) or "state_action_index" (``index``
            (A S,)); an index in [0, F), or F for "no feature" (absorbing states).
        matrix: the dense features (zero rows in absorbing states), or None.
        index: int32 feature index per row, or None.
        n_features: static F.
        theta_shape: static shape of theta as the user sees it ((F,), or (S,) / (S, A) for
            tabular rewards).
    """

    kind: str
    matrix: jax.Array | None
    index: jax.Array | None
    n_features: int
    theta_shape: tuple[int, ...]

    def reward(self, theta: jax.Array, n_actions: int) -> jax.Array:
        """The linear reward of Eq. 11 in action-major layout, (A, S), for flat theta (F,)."""
        if self.kind == "state":
            values = self.matrix @ theta
            return jnp.broadcast_to(values[None, :], (n_actions, values.shape[0]))
        if self.kind == "state_action":
            return (self.matrix @ theta).reshape(n_actions, -1)
        padded = jnp.concatenate([theta, jnp.zeros((1,), theta.dtype)])
        values = padded[self.index]
        if self.kind == "state_index":
            return jnp.broadcast_to(values[None, :], (n_actions, values.shape[0]))
        return values.reshape(n_actions, -1)

    def expectation(self, state_action: jax.Array) -> jax.Array:
        """``sum_{s,a} D(s, a) phi(s, a)``, (F,), for an action-major (A, S) measure."""
        if self.kind == "state":
            return state_action.sum(0) @ self.matrix
        if self.kind == "state_action":
            return state_action.reshape(-1) @ self.matrix
        measure = state_action.sum(0) if self.kind == "state_index" else state_action.reshape(-1)
        sums = jax.ops.segment_sum(measure, self.index, num_segments=self.n_features + 1)
        return sums[: self.n_features]

    def astype(self, dtype: Any) -> FeatureModel:
        matrix = None if self.matrix is None else self.matrix.astype(dtype)
        return dataclasses.replace(self, matrix=matrix)


jax.tree_util.register_dataclass(
    FeatureModel,
    data_fields=["matrix", "index"],
    meta_fields=["kind", "n_features", "theta_shape"],
)


def feature_model(
    mdp: TabularMDP, features: Any, dtype: Any, *, detect: bool = True
) -> FeatureModel:
    """Builds the ``FeatureModel`` of ``features`` for one MDP.

    Args:
        mdp: the MDP (unbatched).
        features: "state" / "state_action" (tabular rewards), or phi(s) (S, F), phi(s, a)
            (S, A, F) or phi(s, a, s') (S, A, S, F).
        dtype: the floating dtype to compute in.
        detect: with concrete features, store one-hot (indicator) rows as indices.

    Raises:
        ValueError: an unsupported shape or name.
    """
    n_states, n_actions = mdp.n_states, mdp.n_actions
    live = ~np.asarray(mdp.absorbing) if _checks.is_concrete(mdp.absorbing) else None
    if isinstance(features, str):
        if features not in TABULAR:
            raise ValueError(
                f"features must be an array or one of {TABULAR} (tabular rewards), got {features!r}"
            )
        absorbing = mdp.absorbing
        if features == "state":
            index = jnp.where(absorbing, n_states, jnp.arange(n_states, dtype=jnp.int32))
            return FeatureModel("state_index", None, index, n_states, (n_states,))
        n_features = n_states * n_actions
        flat = (
            jnp.arange(n_states, dtype=jnp.int32)[None, :] * n_actions
            + jnp.arange(n_actions, dtype=jnp.int32)[:, None]
        )  # (A, S): feature s A + a, as in one_hot_features(S, A)
        index = jnp.where(absorbing[None, :], n_features, flat).reshape(-1)
        return FeatureModel("state_action_index", None, index, n_features, (n_states, n_actions))
    features = jnp.asarray(features)
    shape = features.shape
    if features.ndim == 2 and shape[0] == n_states:
        kind, matrix = "state", features.astype(dtype) * _live(mdp, dtype)[:, None]
    else:
        phi = state_action_features(mdp, features).astype(dtype)  # checks the shape
        kind = "state_action"
        matrix = jnp.swapaxes(phi, 0, 1).reshape(n_actions * n_states, phi.shape[-1])
    n_features = int(matrix.shape[-1])
    if detect and live is not None and _checks.is_concrete(matrix):
        index = one_hot_index(np.asarray(matrix))
        if index is not None:
            kind = "state_index" if kind == "state" else "state_action_index"
            return FeatureModel(kind, None, jnp.asarray(index), n_features, (n_features,))
    return FeatureModel(kind, matrix, None, n_features, (n_features,))


def one_hot_index(matrix: np.ndarray) -> np.ndarray | None:
    """The column of the single 1 in each row of (..., R, F) (F for an all-zero row), or None
    unless every row of every leading index is one-hot (or all zero)."""
    if matrix.size == 0 or matrix.shape[-1] < 2:
        return None
    ones = matrix == 1
    if not np.all(ones | (matrix == 0)):
        return None
    counts = ones.sum(axis=-1)
    if (counts > 1).any():
        return None
    index = np.where(counts == 1, np.argmax(ones, axis=-1), matrix.shape[-1])
    return index.astype(np.int32)
