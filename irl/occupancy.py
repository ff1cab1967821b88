"""State and state-action visitation (occupancy) measures of a policy.

With the planner's time indexing (:mod:`irl.planning`), the per-step marginals are

.. math::

    d_0 = \\mu_0, \\qquad D_t(s, a) = d_t(s) \\pi_t(a | s), \\qquad
    d_{t+1}(s') = \\sum_{s, a} D_t(s, a) P(s' | s, a),

and the occupancy is their discounted sum over the steps that earn rewards,

.. math::

    D(s, a) = \\sum_{t=0}^{H-1} \\gamma^t D_t(s, a)
    \\quad\\text{(finite horizon)}, \\qquad
    D(s, a) = \\sum_{t=0}^{\\infty} \\gamma^t D_t(s, a) \\quad\\text{(discounted)}.

This is exactly the gradient of :func:`irl.log_partition` with respect to r(s, a) (in live
states), the visitation term ``D_S`` of the paper's Eq. 12 (Ziebart 2010, Alg. 9.3). The state
``d_H`` is never formed: no reward is earned at t = H. (imitation's ``mce_occupancy_measures``
adds it, and plans undiscounted while discounting the occupancy; neither happens here.)

Absorbing states keep their probability mass (the occupancy sums to ``sum_{t<H} gamma^t``, or
``1 / (1 - gamma)``); their reward and features are zero, so they contribute nothing to returns
or feature expectations.

The discounted occupancy solves ``(I - gamma M_pi^T) d = mu_0`` exactly with a dense linear solve
(``method="solve"``, the default for dense MDPs of at most 1024 states) or iterates
``d <- mu_0 + gamma M_pi^T d`` to a tolerance (``method="iterate"``, the default otherwise).
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from irl import _checks
from irl.features import state_action_reward
from irl.mdp import (
    TabularMDP,
    action_major,
    next_state_distribution,
    policy_transition_matrix,
    push_action_major,
)
from irl.planning import DEFAULT_MAX_ITERATIONS, SolverInfo, default_tolerance

_METHODS = ("auto", "solve", "iterate")

#: Dense MDPs up to this many states solve the discounted occupancy exactly by default.
SOLVE_MAX_STATES = 1024


def auto_method(mdp: TabularMDP) -> str:
    """The default discounted-occupancy method: "solve" for dense MDPs with S <= 1024 states
    (an exact O(S^3) linear solve), "iterate" otherwise (O(S A B) per sweep)."""
    return "iterate" if mdp.is_sparse or mdp.n_states > SOLVE_MAX_STATES else "solve"


class Occupancy(NamedTuple):
    """Visitation measures.

    Attributes:
        state: (S,) ``sum_t gamma^t d_t(s)``; with ``per_step=True``, (H, S) ``d_t(s)``.
        state_action: (S, A) ``sum_t gamma^t D_t(s, a)``; with ``per_step=True``, (H, S, A)
            ``D_t(s, a)`` (per-step marginals, not discounted).
    """

    state: jax.Array
    state_action: jax.Array


def _check_policy(mdp: TabularMDP, policy: jax.Array) -> None:
    n_states, n_actions = mdp.n_states, mdp.n_actions
    stationary = (n_states, n_actions)
    if mdp.horizon is None:
        if policy.shape != stationary:
            raise ValueError(
                f"policy must have shape (S, A) = {stationary} for a discounted MDP, got "
                f"{policy.shape}"
            )
    elif policy.shape not in (stationary, (mdp.horizon, *stationary)):
        raise ValueError(
            f"policy must have shape (H, S, A) = {(mdp.horizon, *stationary)} or (S, A) = "
            f"{stationary}, got {policy.shape}"
        )


def _finite(
    mdp: TabularMDP, policy: jax.Array, per_step: bool, *, action_major_policy: bool = False
) -> Occupancy:
    """Forward pass over t = 0..H-1; ``policy`` is (H, S, A), (S, A), or (H, A, S) when
    ``action_major_policy`` (the planners' internal layout)."""
    horizon = mdp.horizon
    if not action_major_policy:
        policy = jnp.swapaxes(policy, -1, -2)  # (..., A, S)
    if policy.ndim == 2:
        policy = jnp.broadcast_to(policy, (horizon, *policy.shape))
    op = action_major(mdp)
    discount = mdp.discount.astype(policy.dtype)
    d0 = mdp.initial.astype(policy.dtype)
    sa_0 = d0[None, :] * policy[0]  # (A, S)

    if per_step:

        def step(sa_t, pi_tp1):
            sa_tp1 = push_action_major(op, sa_t)[None, :] * pi_tp1
            return sa_tp1, sa_tp1

        _, rest = jax.lax.scan(step, sa_0, policy[1:])
        state_action = jnp.swapaxes(jnp.concatenate([sa_0[None], rest]), 1, 2)
        return Occupancy(state_action.sum(-1), state_action)

    def accumulate(carry, pi_tp1):
        sa_t, weight_t, total = carry
        sa_tp1 = push_action_major(op, sa_t)[None, :] * pi_tp1
        weight_tp1 = weight_t * discount
        return (sa_tp1, weight_tp1, total + weight_tp1 * sa_tp1), None

    one = jnp.ones((), policy.dtype)
    (_, _, state_action), _ = jax.lax.scan(accumulate, (sa_0, one, sa_0), policy[1:])
    return Occupancy(state_action.sum(0), state_action.T)


def _discounted_iterate(
    mdp: TabularMDP,
    policy: jax.Array,
    tol: jax.Array,
    max_iterations: Any,
    d0: jax.Array | None = None,
) -> tuple[jax.Array, SolverInfo]:
    """Iterates d <- mu_0 + gamma M_pi^T d from ``d0`` (default mu_0) to the L1 tolerance."""
    discount = mdp.discount.astype(policy.dtype)
    initial = mdp.initial.astype(policy.dtype)
    d0 = initial if d0 is None else d0.astype(policy.dtype)
    factor = discount / (1 - discount)

    def cond(state):
        iteration, _, _, done = state
        return jnp.logical_not(done) & (iteration < max_iterations)

    def body(state):
        iteration, d, _, _ = state
        d_new = initial + discount * next_state_distribution(mdp, d[:, None] * policy)
        bound = factor * jnp.sum(jnp.abs(d_new - d))
        return iteration + 1, d_new, bound, bound <= tol * jnp.sum(d_new)

    inf = jnp.asarray(jnp.inf, policy.dtype)
    state = (jnp.asarray(0, jnp.int32), d0, inf, jnp.asarray(False))
    iterations, d, bound, done = jax.lax.while_loop(cond, body, state)
    return d, SolverInfo(done, iterations, bound)


def _discounted_solve(mdp: TabularMDP, policy: jax.Array) -> jax.Array:
    matrix = policy_transition_matrix(mdp, policy)
    eye = jnp.eye(mdp.n_states, dtype=policy.dtype)
    system = eye - mdp.discount.astype(policy.dtype) * matrix.T
    return jnp.linalg.solve(system, mdp.initial.astype(policy.dtype))


@functools.partial(jax.jit, static_argnames=("per_step", "method", "max_iterations", "with_info"))
def occupancy_measures(
    mdp: TabularMDP,
    policy: Any,
    *,
    per_step: bool = False,
    method: str = "auto",
    tol: Any = None,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    with_info: bool = False,
) -> Occupancy | tuple[Occupancy, SolverInfo]:
    """State and state-action occupancy of a policy, indexed like the planner.

    Args:
        mdp: the MDP; finite horizon or discounted.
        policy: (H, S, A) time-indexed ``pi[t, s, a]`` or (S, A) stationary (finite horizon);
            (S, A) for a discounted MDP.
        per_step: finite horizon only: return the per-step marginals d_t (H, S) and D_t
            (H, S, A) instead of their discounted sums.
        method: discounted only: "solve" (exact dense linear solve, O(S^3)), "iterate" (to
            ``tol``), or "auto" ("solve" for dense MDPs with at most 1024 states, "iterate"
            otherwise).
        tol: "iterate" only: relative tolerance on the L1 error; default 1e-12 in float64,
            1e-5 in float32.
        max_iterations: "iterate" only: cap on sweeps (non-convergence is in the info).
        with_info: also return a ``SolverInfo``.

    Returns:
        ``Occupancy(state, state_action)``: (S,) and (S, A) discounted sums (or per-step
        (H, S) and (H, S, A)); with ``with_info``, ``(occupancy, info)``.

    Raises:
        ValueError: bad ``policy`` shape, an unknown ``method``, or ``per_step`` with a
            discounted MDP.

    Example:
        >>> import numpy as np, irl
        >>> mdp = irl.TabularMDP(np.ones((1, 2, 1)), [1.0], horizon=3)
        >>> irl.occupancy_measures(mdp, np.full((1, 2), 0.5)).state_action.tolist()
        [[1.5, 1.5]]
    """
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    policy = jnp.asarray(policy)
    _check_policy(mdp, policy)
    policy = policy.astype(_checks.float_dtype(policy, mdp.transition))
    zero = jnp.zeros((), policy.dtype)
    if mdp.horizon is not None:
        occupancy = _finite(mdp, policy, per_step)
        info = SolverInfo(jnp.asarray(True), jnp.asarray(mdp.horizon, jnp.int32), zero)
        return (occupancy, info) if with_info else occupancy
    if per_step:
        raise ValueError("per_step=True needs a finite horizon; this MDP has horizon=None")
    if method == "auto":
        method = auto_method(mdp)
    if method == "solve":
        state = _discounted_solve(mdp, policy)
        info = SolverInfo(jnp.asarray(True), jnp.asarray(1, jnp.int32), zero)
    else:
        tol = default_tolerance(policy.dtype) if tol is None else tol
        state, info = _discounted_iterate(
            mdp, policy, jnp.asarray(tol, policy.dtype), max_iterations
        )
    occupancy = Occupancy(state, state[:, None] * policy)
    return (occupancy, info) if with_info else occupancy


@functools.partial(jax.jit, static_argnames=("method",))
def expected_return(
    mdp: TabularMDP, policy: Any, reward: Any, *, method: str = "auto"
) -> jax.Array:
    """Expected (discounted) return of a policy, ``sum_{s,a} D(s, a) r(s, a)``.

    Args:
        mdp: the MDP.
        policy: (H, S, A) or (S, A) policy (see ``occupancy_measures``).
        reward: r(s) (S,), r(s, a) (S, A) or r(s, a, s') (S, A, S); zero in absorbing states.
        method: discounted only, see ``occupancy_measures``.

    Returns:
        () the expected return ``E[sum_{t<H} gamma^t r(s_t, a_t)]``.
    """
    occupancy = occupancy_measures(mdp, policy, method=method)
    reward = state_action_reward(mdp, reward)
    return jnp.sum(occupancy.state_action * reward)
