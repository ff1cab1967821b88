"""Planning in a known MDP: soft (maximum causal entropy) and hard value iteration.

Soft value iteration computes the MCE policy of the paper's Eqs. 8-10 (Ziebart 2010, Alg. 9.1,
with the discount of Eq. 6), in log space:

.. math::

    Q_t(s, a) = r(s, a) + \\gamma \\sum_{s'} P(s' | s, a) V_{t+1}(s'),  \\qquad
    V_t(s) = \\log \\sum_a \\exp Q_t(s, a),  \\qquad
    \\pi_t(a | s) = \\exp(Q_t(s, a) - V_t(s)).

(The paper's Eq. 10 prints the sum without its ``+`` and the discount; this is the intended
backup.) Hard value iteration replaces the log-sum-exp by a max (the final step of the paper's
Alg. 3) and returns a greedy or a Boltzmann policy.

Time indexing
    Finite horizon H: rewards are earned at t = 0..H-1, ``V[H] = 0``; outputs are
    ``Q[t, s, a]`` (H, S, A), ``V[t, s]`` (H + 1, S) and ``policy[t, s, a]`` (H, S, A).
    Infinite horizon (``horizon=None``, ``discount < 1``): stationary ``Q`` (S, A), ``V`` (S,),
    ``policy`` (S, A), from value iteration to a tolerance with an iteration cap.

Numerics
    Backups use log-sum-exp with the maximum subtracted. In the finite-horizon scan the values
    carried from step to step are re-centred (their maximum over states is moved into a separate
    scalar offset, which leaves the policy unchanged because rows of P sum to 1), so the policy
    stays accurate even in float32 when rewards of 1e3 accumulate over horizons of 1e4.
    The discounted iteration stops with the MacQueen/Porteus bounds: after a backup with
    increments ``delta = V_{k+1} - V_k`` the fixed point lies within
    ``gamma / (1 - gamma) * [min delta, max delta]`` of ``V_{k+1}``, so the midpoint is returned
    and ``error_bound`` is half that interval's width (both backups are monotone and shift by
    ``gamma * c`` when V shifts by c).

Differentiation
    Everything is differentiable with ``jax.grad``: the finite-horizon scan directly, and the
    discounted fixed point by implicit differentiation (the adjoint equation
    ``u = g + J^T u``, with J the Jacobian of one soft backup, is solved by iteration). In
    particular ``jax.grad(log_partition)`` with respect to r(s, a) equals the discounted
    state-action occupancy of the soft policy (see :mod:`irl.occupancy`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from irl.features import state_action_reward
from irl.mdp import ActionMajor, TabularMDP, action_major, expect_action_major

#: Default cap on discounted value-iteration sweeps.
DEFAULT_MAX_ITERATIONS = 100_000


class Plan(NamedTuple):
    """Values and policy of a planner.

    Attributes:
        q: (H, S, A) ``Q[t, s, a]`` for a finite horizon, (S, A) for the discounted problem.
        v: (H + 1, S) ``V[t, s]`` with ``V[H] = 0`` for a finite horizon, (S,) discounted.
        policy: (H, S, A) ``pi[t, s, a]``, or (S, A); rows sum to 1 over actions.
    """

    q: jax.Array
    v: jax.Array
    policy: jax.Array


class SolverInfo(NamedTuple):
    """Convergence report of an iterative solve.

    Attributes:
        converged: () bool; always True for a finite horizon.
        iterations: () int; sweeps done (H for a finite horizon).
        error_bound: () bound on ``max_s |V(s) - V*(s)|`` (0 for a finite horizon).
    """

    converged: jax.Array
    iterations: jax.Array
    error_bound: jax.Array


def default_tolerance(dtype: Any) -> float:
    """Default relative tolerance of the iterative solvers: 1e-12 in float64, 1e-5 otherwise."""
    return 1e-12 if jnp.dtype(dtype) == jnp.float64 else 1e-5


# --------------------------------------------------------------------------------- aggregators
# Inner loops work in action-major layout (see irl.mdp.ActionMajor): an aggregator maps
# Q (A, S) to (V (S,), policy (A, S)).
_UNROLL_MAX_ACTIONS = 16


def _over_actions(combine: Callable, reduce: Callable, x: jax.Array) -> jax.Array:
    """Reduces (A, S) over actions, unrolled for few actions (faster on XLA:CPU)."""
    if x.shape[0] > _UNROLL_MAX_ACTIONS:
        return reduce(x, axis=0)
    total = x[0]
    for a in range(1, x.shape[0]):
        total = combine(total, x[a])
    return total


def _soft_aggregate(q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Eqs. 8-9: V = logsumexp_a Q, pi = exp(Q - V), stable (maximum subtracted)."""
    peak = _over_actions(jnp.maximum, jnp.max, q)
    weights = jnp.exp(q - peak)
    total = _over_actions(jnp.add, jnp.sum, weights)
    return peak + jnp.log(total), weights / total


def _greedy_aggregate(q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """V = max_a Q; the greedy policy (one-hot, ties to the lowest action index)."""
    best = jnp.argmax(q, axis=0)
    policy = (jnp.arange(q.shape[0])[:, None] == best[None, :]).astype(q.dtype)
    return _over_actions(jnp.maximum, jnp.max, q), policy


def _boltzmann_aggregate(temperature: jax.Array) -> Callable:
    """V = max_a Q; the Boltzmann policy softmax(Q / temperature)."""

    def aggregate(q: jax.Array) -> tuple[jax.Array, jax.Array]:
        return _over_actions(jnp.maximum, jnp.max, q), jax.nn.softmax(q / temperature, axis=0)

    return aggregate


# -------------------------------------------------------------------------------- finite horizon
def _finite_backward(
    mdp: TabularMDP,
    reward: jax.Array,
    aggregate: Callable,
    *,
    emit_q: bool = True,
    emit_v: bool = True,
    action_major_policy: bool = False,
) -> tuple[jax.Array | None, jax.Array, jax.Array]:
    """Backward induction over t = H-1..0 with re-centred values.

    Args:
        mdp: finite-horizon MDP.
        reward: (S, A) state-action reward (already masked in absorbing states).
        aggregate: Q (A, S) -> (V (S,), policy (A, S)).
        emit_q: whether to return Q (it is not needed for occupancies).
        emit_v: whether to return V for every t; if False only V_0 is returned, as (S,).
        action_major_policy: return the policy as (H, A, S) (for ``occupancy._finite``)
            instead of (H, S, A).

    Returns:
        ``(q, v, policy)``: Q (H, S, A) or None, V (H + 1, S) (or V_0 (S,)), policy (H, S, A).
    """
    discount = mdp.discount
    op = action_major(mdp)
    reward_as = reward.T  # (A, S)

    def step(carry, _):
        # V_{t+1} = v_tp1 + offset_tp1, with max_s v_tp1 = 0 (re-centred).
        v_tp1, offset_tp1 = carry
        q_t = reward_as + discount * expect_action_major(op, v_tp1)  # Q_t - discount * offset
        v_t, pi_t = aggregate(q_t)  # V_t - discount * offset_tp1
        shift = jax.lax.stop_gradient(jnp.max(v_t))
        base = discount * offset_tp1
        outputs = (q_t + base if emit_q else None, v_t + base if emit_v else None, pi_t)
        return (v_t - shift, base + shift), outputs

    init = (jnp.zeros((mdp.n_states,), reward.dtype), jnp.zeros((), reward.dtype))
    (v_0, offset_0), (q, v, policy) = jax.lax.scan(
        step, init, None, length=mdp.horizon, reverse=True
    )
    if not action_major_policy:
        policy = jnp.swapaxes(policy, 1, 2)
    if emit_q:
        q = jnp.swapaxes(q, 1, 2)
    if not emit_v:
        return q, v_0 + offset_0, policy
    v = jnp.concatenate([v, jnp.zeros((1, mdp.n_states), v.dtype)])  # V[H] = 0
    return q, v, policy


# ---------------------------------------------------------------------------- infinite horizon
def _bellman_action_major(
    op: ActionMajor, discount: jax.Array, reward_as: jax.Array, v: jax.Array, aggregate: Callable
) -> jax.Array:
    """One backup T(v) = aggregate(r + gamma P v), all in action-major layout."""
    return aggregate(reward_as + discount * expect_action_major(op, v))[0]


def _bellman(mdp: TabularMDP, reward: jax.Array, v: jax.Array, aggregate: Callable) -> jax.Array:
    """One backup T(v) = aggregate(r + gamma P v) for an (S, A) reward."""
    return _bellman_action_major(action_major(mdp), mdp.discount, reward.T, v, aggregate)


def _iterate(
    mdp: TabularMDP,
    reward: jax.Array,
    v0: jax.Array,
    tol: jax.Array,
    max_iterations: Any,
    aggregate: Callable,
) -> tuple[jax.Array, SolverInfo]:
    """Value iteration with MacQueen bounds; returns the midpoint estimate and its info."""
    factor = mdp.discount / (1 - mdp.discount)
    op, reward_as = action_major(mdp), reward.T

    def cond(state):
        iteration, _, _, done = state
        return jnp.logical_not(done) & (iteration < max_iterations)

    def body(state):
        iteration, v, _, _ = state
        v_new = _bellman_action_major(op, mdp.discount, reward_as, v, aggregate)
        delta = v_new - v
        low, high = jnp.min(delta), jnp.max(delta)
        v_mid = v_new + factor * (low + high) / 2
        bound = factor * (high - low) / 2
        scale = jnp.maximum(1.0, jnp.max(jnp.abs(v_mid)))
        return iteration + 1, v_mid, bound, bound <= tol * scale

    inf = jnp.asarray(jnp.inf, reward.dtype)
    state = (jnp.asarray(0, jnp.int32), v0.astype(reward.dtype), inf, jnp.asarray(False))
    iterations, v, bound, done = jax.lax.while_loop(cond, body, state)
    return v, SolverInfo(done, iterations, bound)


@jax.custom_vjp
def _soft_fixed_point(mdp, reward, v0, tol, max_iterations):
    """The soft Bellman fixed point V* (S,) and its SolverInfo, implicitly differentiable."""
    return _iterate(mdp, reward, v0, tol, max_iterations, _soft_aggregate)


def _soft_fixed_point_fwd(mdp, reward, v0, tol, max_iterations):
    v, info = _iterate(mdp, reward, v0, tol, max_iterations, _soft_aggregate)
    return (v, info), (mdp, reward, v, tol, max_iterations)


def _soft_fixed_point_bwd(residuals, cotangents):
    mdp, reward, v, tol, max_iterations = residuals
    g = cotangents[0]
    # Implicit function theorem at v = T(v, params): solve u = g + (dT/dv)^T u, then pull u back
    # through dT/dparams. (dT/dv)^T contracts the L1 norm by gamma, so the iteration converges.
    _, pull_v = jax.vjp(lambda x: _bellman(mdp, reward, x, _soft_aggregate), v)
    factor = mdp.discount / (1 - mdp.discount)

    def cond(state):
        iteration, _, done = state
        return jnp.logical_not(done) & (iteration < max_iterations)

    def body(state):
        iteration, u, _ = state
        u_new = g + pull_v(u)[0]
        change = factor * jnp.sum(jnp.abs(u_new - u))
        return iteration + 1, u_new, change <= tol * jnp.maximum(1.0, jnp.sum(jnp.abs(u_new)))

    _, u, _ = jax.lax.while_loop(cond, body, (jnp.asarray(0, jnp.int32), g, jnp.asarray(False)))
    _, pull_params = jax.vjp(lambda m, r: _bellman(m, r, v, _soft_aggregate), mdp, reward)
    mdp_cotangent, reward_cotangent = pull_params(u)
    return mdp_cotangent, reward_cotangent, None, None, None


_soft_fixed_point.defvjp(_soft_fixed_point_fwd, _soft_fixed_point_bwd)


def _finish(mdp: TabularMDP, reward: jax.Array, v: jax.Array, aggregate: Callable) -> Plan:
    """Q (S, A), V (S,) and policy (S, A) from a converged stationary value (one more backup)."""
    q = reward.T + mdp.discount * expect_action_major(action_major(mdp), v)
    v_out, policy = aggregate(q)
    return Plan(q.T, v_out, policy.T)


def _initial_values(mdp: TabularMDP, v0: Any, dtype: Any) -> jax.Array:
    if v0 is None:
        return jnp.zeros((mdp.n_states,), dtype)
    v0 = jnp.asarray(v0, dtype)
    if v0.shape != (mdp.n_states,):
        raise ValueError(f"v0 must have shape (S,) = ({mdp.n_states},), got {v0.shape}")
    return v0


def _finite_info(mdp: TabularMDP, dtype: Any) -> SolverInfo:
    return SolverInfo(jnp.asarray(True), jnp.asarray(mdp.horizon, jnp.int32), jnp.zeros((), dtype))


# ------------------------------------------------------------------------------------ public API
@functools.partial(jax.jit, static_argnames=("with_info",))
def soft_value_iteration(
    mdp: TabularMDP,
    reward: Any,
    *,
    tol: Any = None,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    v0: Any = None,
    with_info: bool = False,
) -> Plan | tuple[Plan, SolverInfo]:
    """Soft (maximum causal entropy) value iteration, Eqs. 8-10, in log space.

    Args:
        mdp: the MDP; finite horizon or discounted.
        reward: r(s) (S,), r(s, a) (S, A) or r(s, a, s') (S, A, S); zero in absorbing states.
        tol: discounted only: relative tolerance on ``max_s |V - V*|`` (scaled by
            ``max(1, max_s |V|)``); default 1e-12 in float64, 1e-5 in float32.
        max_iterations: discounted only: cap on sweeps; non-convergence is reported in the info.
        v0: discounted only: (S,) starting values (warm start); default zeros.
        with_info: also return a ``SolverInfo``.

    Returns:
        ``Plan(q, v, policy)``: finite horizon Q (H, S, A), V (H + 1, S), policy (H, S, A);
        discounted Q (S, A), V (S,), policy (S, A). With ``with_info``, ``(plan, info)``.

    Raises:
        ValueError: ``reward`` has an unsupported shape.

    Example:
        >>> import numpy as np, irl
        >>> mdp = irl.TabularMDP(np.ones((1, 2, 1)), [1.0], horizon=2)
        >>> plan = irl.soft_value_iteration(mdp, np.zeros((1, 2)))
        >>> np.round(np.asarray(plan.v[:, 0]) / np.log(2), 6)
        array([2., 1., 0.])
    """
    reward = state_action_reward(mdp, reward)
    if mdp.horizon is not None:
        q, v, policy = _finite_backward(mdp, reward, _soft_aggregate)
        plan, info = Plan(q, v, policy), _finite_info(mdp, reward.dtype)
    else:
        tol = default_tolerance(reward.dtype) if tol is None else tol
        v, info = _soft_fixed_point(
            mdp,
            reward,
            _initial_values(mdp, v0, reward.dtype),
            jnp.asarray(tol, reward.dtype),
            max_iterations,
        )
        plan = _finish(mdp, reward, v, _soft_aggregate)
    return (plan, info) if with_info else plan


@functools.partial(jax.jit, static_argnames=("with_info",))
def value_iteration(
    mdp: TabularMDP,
    reward: Any,
    *,
    temperature: Any = None,
    tol: Any = None,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    with_info: bool = False,
) -> Plan | tuple[Plan, SolverInfo]:
    """Hard-max value iteration and a greedy or Boltzmann policy (the paper's Alg. 3, line 8).

    .. math::

        Q_t(s, a) = r(s, a) + \\gamma \\sum_{s'} P(s' | s, a) V_{t+1}(s'), \\qquad
        V_t(s) = \\max_a Q_t(s, a).

    Args:
        mdp: the MDP; finite horizon or discounted.
        reward: r(s) (S,), r(s, a) (S, A) or r(s, a, s') (S, A, S); zero in absorbing states.
        temperature: None for the deterministic greedy policy (one-hot rows, ties to the lowest
            action), or a positive temperature for the stochastic Boltzmann policy
            ``softmax(Q / temperature)`` over the optimal Q.
        tol: discounted only: relative tolerance (see ``soft_value_iteration``).
        max_iterations: discounted only: cap on sweeps.
        with_info: also return a ``SolverInfo``.

    Returns:
        ``Plan(q, v, policy)`` with the shapes of ``soft_value_iteration``; ``v`` is the optimal
        value (it is not the value of the Boltzmann policy). With ``with_info``,
        ``(plan, info)``.

    Example:
        >>> import numpy as np, irl
        >>> mdp = irl.TabularMDP(np.ones((1, 2, 1)), [1.0], horizon=3)
        >>> plan = irl.value_iteration(mdp, np.array([[1.0, 0.0]]))
        >>> plan.v[:, 0].tolist(), plan.policy[0, 0].tolist()
        ([3.0, 2.0, 1.0, 0.0], [1.0, 0.0])
    """
    reward = state_action_reward(mdp, reward)
    if temperature is None:
        aggregate = _greedy_aggregate
    else:
        aggregate = _boltzmann_aggregate(jnp.asarray(temperature, reward.dtype))
    if mdp.horizon is not None:
        q, v, policy = _finite_backward(mdp, reward, aggregate)
        plan, info = Plan(q, v, policy), _finite_info(mdp, reward.dtype)
    else:
        tol = default_tolerance(reward.dtype) if tol is None else tol
        v, info = _iterate(
            mdp,
            reward,
            jnp.zeros((mdp.n_states,), reward.dtype),
            jnp.asarray(tol, reward.dtype),
            max_iterations,
            _greedy_aggregate,
        )
        plan = _finish(mdp, reward, v, aggregate)
    return (plan, info) if with_info else plan


@jax.jit
def log_partition(
    mdp: TabularMDP,
    reward: Any,
    *,
    tol: Any = None,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
) -> jax.Array:
    """The log-partition function of the MCE policy, ``log Z = sum_s initial(s) V_0(s)``.

    Its gradient with respect to r(s, a) is the (discounted) state-action occupancy of the soft
    policy, ``sum_{t<H} gamma^t D_t(s, a)`` (the feature-matching identity behind Eq. 12), in
    live states; it is zero in absorbing states, whose reward is fixed at zero.

    Args:
        mdp: the MDP; finite horizon or discounted.
        reward: r(s) (S,), r(s, a) (S, A) or r(s, a, s') (S, A, S).
        tol: discounted only: relative tolerance.
        max_iterations: discounted only: cap on sweeps.

    Returns:
        () the log-partition value.
    """
    reward = state_action_reward(mdp, reward)
    if mdp.horizon is not None:
        _, v0, _ = _finite_backward(mdp, reward, _soft_aggregate, emit_q=False, emit_v=False)
    else:
        tol = default_tolerance(reward.dtype) if tol is None else tol
        v0, _ = _soft_fixed_point(
            mdp,
            reward,
            jnp.zeros((mdp.n_states,), reward.dtype),
            jnp.asarray(tol, reward.dtype),
            max_iterations,
        )
    return jnp.dot(mdp.initial.astype(reward.dtype), v0)
