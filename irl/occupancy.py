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
    ActionMajor,
    TabularMDP,
    action_major,
    predecessors,
    push_action_major,
)
from irl.planning import (
    DEFAULT_MAX_ITERATIONS,
    NEWTON_MAX_STATES,
    SolverInfo,
    default_tolerance,
    policy_evaluation_solve,
    scan_unroll,
)

_METHODS = ("auto", "solve", "iterate")

#: MDPs up to this many states solve the discounted occupancy exactly by default.
SOLVE_MAX_STATES = NEWTON_MAX_STATES


def auto_method(mdp: TabularMDP) -> str:
    """The default discounted-occupancy method: "solve" for MDPs with S <= 1024 states
    (an exact O(S^3) linear solve), "iterate" otherwise (O(S A B) per sweep)."""
    return "iterate" if mdp.n_states > SOLVE_MAX_STATES else "solve"


class Occupancy(NamedTuple):
    """Visitation measures.

    Attributes:
        state: (S,) ``sum_t gamma^t d_t(s)``; with ``per_step=True``, (H, S) ``d_t(s)``.
        state_action: (S, A) ``sum_t gamma^t D_t(s, a)``; with ``per_step=True``, (H, S, A)
            ``D_t(s, a)`` (per-step marginals, not discounted).
    """

    state: jax.Array
    state_action: jax.Array


def _check_policy(mdp: TabularMDP, policy: Any, validate: bool) -> None:
    n_states, n_actions = mdp.n_states, mdp.n_actions
    stationary = (n_states, n_actions)
    shape = tuple(jnp.shape(policy))
    if mdp.horizon is None:
        if shape != stationary:
            raise ValueError(
                f"policy must have shape (S, A) = {stationary} for a discounted MDP, got {shape}"
            )
    elif shape not in (stationary, (mdp.horizon, *stationary)):
        raise ValueError(
            f"policy must have shape (H, S, A) = {(mdp.horizon, *stationary)} or (S, A) = "
            f"{stationary}, got {shape}"
        )
    if validate and _checks.is_concrete(policy):
        axes = ("t", "s") if len(shape) == 3 else ("s",)
        _checks.check_probability_rows("policy", policy, axis_names=axes)


def finite_forward(
    op: ActionMajor,
    policy: jax.Array,
    initial: jax.Array,
    discount: jax.Array,
    *,
    per_step: bool = False,
) -> jax.Array:
    """Forward pass over t = 0..H-1 in action-major layout.

    Args:
        op: the action-major transition.
        policy: (H, A, S) time-indexed policy.
        initial: (S,) mu_0.
        discount: () gamma.
        per_step: return the per-step D_t (H, A, S) instead of their discounted sum.

    Returns:
        (A, S) ``sum_t gamma^t D_t``, or (H, A, S).
    """
    dtype = policy.dtype
    discount = discount.astype(dtype)
    d0 = initial.astype(dtype)
    if per_step:

        def step(d_t, pi_t):
            sa_t = d_t[None, :] * pi_t
            return push_action_major(op, sa_t), sa_t

        return jax.lax.scan(step, d0, policy, unroll=scan_unroll(policy[0].size, policy.shape[0]))[
            1
        ]

    def accumulate(carry, pi_t):
        # Scanning the whole policy (no policy[1:] copy) costs one unused push at the end.
        d_t, weight_t, total = carry
        sa_t = d_t[None, :] * pi_t
        return (push_action_major(op, sa_t), weight_t * discount, total + weight_t * sa_t), None

    init = (d0, jnp.ones((), dtype), jnp.zeros(policy.shape[1:], dtype))
    (_, _, total), _ = jax.lax.scan(
        accumulate, init, policy, unroll=scan_unroll(policy[0].size, policy.shape[0])
    )
    return total


def discounted_iterate(
    op: ActionMajor,
    policy: jax.Array,
    initial: jax.Array,
    discount: jax.Array,
    tol: jax.Array,
    max_iterations: Any,
    d0: jax.Array | None = None,
) -> tuple[jax.Array, SolverInfo]:
    """Iterates d <- mu_0 + gamma M_pi^T d from ``d0`` (default mu_0) to the L1 tolerance.

    ``policy`` is (A, S); returns the state occupancy (S,) and its info.
    """
    discount = discount.astype(policy.dtype)
    initial = initial.astype(policy.dtype)
    d0 = initial if d0 is None else d0.astype(policy.dtype)
    factor = discount / (1 - discount)

    def cond(state):
        iteration, _, _, done = state
        return jnp.logical_not(done) & (iteration < max_iterations)

    def body(state):
        iteration, d, _, _ = state
        d_new = initial + discount * push_action_major(op, d[None, :] * policy)
        bound = factor * jnp.sum(jnp.abs(d_new - d))
        return iteration + 1, d_new, bound, bound <= tol * jnp.sum(d_new)

    inf = jnp.asarray(jnp.inf, policy.dtype)
    state = (jnp.asarray(0, jnp.int32), d0, inf, jnp.asarray(False))
    iterations, d, bound, done = jax.lax.while_loop(cond, body, state)
    return d, SolverInfo(done, iterations, bound)


def discounted_solve_occupancy(
    op: ActionMajor,
    policy: jax.Array,
    initial: jax.Array,
    discount: jax.Array,
    lu: Any = None,
) -> jax.Array:
    """The exact state occupancy (S,) solving ``(I - gamma M_pi^T) d = mu_0`` (reuses ``lu``)."""
    return policy_evaluation_solve(
        op,
        policy,
        discount.astype(policy.dtype),
        initial.astype(policy.dtype),
        lu,
        transpose=True,
    )


def occupancy_measures(
    mdp: TabularMDP,
    policy: Any,
    *,
    per_step: bool = False,
    method: str = "auto",
    tol: Any = None,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    with_info: bool = False,
    validate: bool = True,
) -> Occupancy | tuple[Occupancy, SolverInfo]:
    """State and state-action occupancy of a policy, indexed like the planner.

    Args:
        mdp: the MDP; finite horizon or discounted.
        policy: (H, S, A) time-indexed ``pi[t, s, a]`` or (S, A) stationary (finite horizon);
            (S, A) for a discounted MDP.
        per_step: finite horizon only: return the per-step marginals d_t (H, S) and D_t
            (H, S, A) instead of their discounted sums.
        method: discounted only: "solve" (exact linear solve, O(S^3)), "iterate" (to ``tol``),
            or "auto" ("solve" for MDPs with at most 1024 states, "iterate" otherwise).
        tol: "iterate" only: relative tolerance on the L1 error; default 1e-12 in float64,
            1e-5 in float32.
        max_iterations: "iterate" only: cap on sweeps (non-convergence is in the info).
        with_info: also return a ``SolverInfo``.
        validate: check (on concrete inputs) that the policy is finite, non-negative and that
            its rows sum to 1.

    Returns:
        ``Occupancy(state, state_action)``: (S,) and (S, A) discounted sums (or per-step
        (H, S) and (H, S, A)); with ``with_info``, ``(occupancy, info)``.

    Raises:
        ValueError: bad ``policy`` shape or values, an unknown ``method``, or ``per_step`` with
            a discounted MDP.

    Example:
        >>> import numpy as np, irl
        >>> mdp = irl.TabularMDP(np.ones((1, 2, 1)), [1.0], horizon=3)
        >>> irl.occupancy_measures(mdp, np.full((1, 2), 0.5)).state_action.tolist()
        [[1.5, 1.5]]
    """
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    _check_policy(mdp, policy, validate)
    if per_step and mdp.horizon is None:
        raise ValueError("per_step=True needs a finite horizon; this MDP has horizon=None")
    if method == "auto" and mdp.horizon is None:
        method = auto_method(mdp)
    return _occupancy_measures(
        mdp,
        policy,
        predecessors(mdp),
        per_step=per_step,
        method=method,
        tol=tol,
        max_iterations=max_iterations,
        with_info=with_info,
    )


@functools.partial(jax.jit, static_argnames=("per_step", "method", "with_info"))
def _occupancy_measures(mdp, policy, preds, *, per_step, method, tol, max_iterations, with_info):
    policy = jnp.asarray(policy)
    policy = policy.astype(_checks.float_dtype(policy, mdp.transition))
    zero = jnp.zeros((), policy.dtype)
    op = action_major(mdp, preds)
    if mdp.horizon is not None:
        policy_as = jnp.swapaxes(policy, -1, -2)
        if policy_as.ndim == 2:
            policy_as = jnp.broadcast_to(policy_as, (mdp.horizon, *policy_as.shape))
        result = finite_forward(op, policy_as, mdp.initial, mdp.discount, per_step=per_step)
        state_action = jnp.swapaxes(result, -1, -2)
        occupancy = Occupancy(state_action.sum(-1), state_action)
        info = SolverInfo(jnp.asarray(True), jnp.asarray(mdp.horizon, jnp.int32), zero)
        return (occupancy, info) if with_info else occupancy
    policy_as = policy.T
    if method == "solve":
        state = discounted_solve_occupancy(op, policy_as, mdp.initial, mdp.discount)
        info = SolverInfo(jnp.asarray(True), jnp.asarray(1, jnp.int32), zero)
    else:
        tol = default_tolerance(policy.dtype) if tol is None else tol
        tol = jnp.asarray(tol, policy.dtype)
        state, info = discounted_iterate(
            op, policy_as, mdp.initial, mdp.discount, tol, max_iterations
        )
        # Exact derivatives: one correction step of the linear system (value unchanged).
        state = jax.lax.stop_gradient(state)
        initial = mdp.initial.astype(policy.dtype)
        discount = mdp.discount.astype(policy.dtype)
        residual = initial + discount * push_action_major(op, state[None, :] * policy_as) - state
        state = state + policy_evaluation_solve(
            jax.lax.stop_gradient(op),
            jax.lax.stop_gradient(policy_as),
            jax.lax.stop_gradient(discount),
            residual,
            transpose=True,
            iterative=True,
        )
    occupancy = Occupancy(state, state[:, None] * policy)
    return (occupancy, info) if with_info else occupancy


def expected_return(
    mdp: TabularMDP, policy: Any, reward: Any, *, method: str = "auto", validate: bool = True
) -> jax.Array:
    """Expected (discounted) return of a policy, ``sum_{s,a} D(s, a) r(s, a)``.

    Args:
        mdp: the MDP.
        policy: (H, S, A) or (S, A) policy (see ``occupancy_measures``).
        reward: r(s) (S,), r(s, a) (S, A) or r(s, a, s') (S, A, S); zero in absorbing states.
        method: discounted only, see ``occupancy_measures``.
        validate: check the policy (see ``occupancy_measures``) and that the reward is finite.

    Returns:
        () the expected return ``E[sum_{t<H} gamma^t r(s_t, a_t)]``.
    """
    if validate and _checks.is_concrete(reward):
        _checks.check_finite("reward", reward)
    occupancy = occupancy_measures(mdp, policy, method=method, validate=validate)
    reward = state_action_reward(mdp, reward)
    return jnp.sum(occupancy.state_action * reward)
