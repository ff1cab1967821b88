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

Terminal states
    Entering an absorbing state ends the episode (``TabularMDP(terminal="end")``, the default):
    its soft value is 0 at every step. The planner implements this exactly by giving the
    absorbing self-loop the reward ``-log A`` under every action, which cancels the ``log A``
    that a log-sum-exp over A equal actions adds: ``V(absorbing) = -log A + log A + V = 0``.
    Every state then keeps a stochastic row, so the re-centring and the MacQueen bounds below
    stay exact; the returned Q of an absorbing state is ``-log A`` (so that ``V = logsumexp Q``
    and ``pi = exp(Q - V)`` hold everywhere) and its policy is uniform. With
    ``terminal="loop"`` the absorbing state earns ``(H - t) log A``.

Time indexing
    Finite horizon H: rewards are earned at t = 0..H-1, ``V[H] = 0``; outputs are
    ``Q[t, s, a]`` (H, S, A), ``V[t, s]`` (H + 1, S) and ``policy[t, s, a]`` (H, S, A).
    Infinite horizon (``horizon=None``, ``discount < 1``): stationary ``Q`` (S, A), ``V`` (S,),
    ``policy`` (S, A).

Discounted solvers
    ``method="newton"`` (the default up to ``NEWTON_MAX_STATES`` states) applies Newton's method
    to ``V = T(V)``: each step solves the policy-evaluation system
    ``(I - gamma P_pi) V = r_pi + H_pi`` of the current soft policy by an LU factorisation
    (soft policy iteration), converging quadratically in a handful of steps at any gamma. The
    last factorisation is reused for the discounted occupancy (:mod:`irl.occupancy`).
    ``method="value_iteration"`` (the default beyond) repeats the backup; it needs about
    ``log(1 / tol) / (1 - gamma)`` sweeps. Both stop on the MacQueen/Porteus bounds: after a
    backup with increments ``delta = T(V) - V`` the fixed point lies within
    ``gamma / (1 - gamma) * [min delta, max delta]`` of ``T(V)``; ``error_bound`` is half that
    interval's width.

Numerics
    Backups use log-sum-exp with the maximum subtracted. In the finite-horizon scan the values
    carried from step to step are re-centred (their maximum over states is moved into a separate
    scalar offset, which leaves the policy unchanged because rows of P sum to 1), so the policy
    stays accurate even in float32 when rewards of 1e3 accumulate over horizons of 1e4.

Differentiation
    Everything is differentiable with ``jax.grad`` and ``jax.jvp``: the finite-horizon scan
    directly, the discounted fixed point by the implicit function theorem (the converged value
    ``x`` is corrected by one exact Newton step, ``x + (I - gamma P_pi)^{-1} (T(x) - x)``, whose
    value is ``x`` and whose derivatives are those of the fixed point). In particular
    ``jax.grad(log_partition)`` with respect to r(s, a) equals the discounted state-action
    occupancy of the soft policy (see :mod:`irl.occupancy`).

Validation
    The public functions check, on concrete inputs, that the reward is finite and small enough
    not to overflow; inside a caller's ``jax.jit`` the inputs are traced and the checks are
    skipped (or pass ``validate=False``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl

from irl import _checks
from irl.features import state_action_reward
from irl.mdp import (
    ActionMajor,
    TabularMDP,
    action_major,
    expect_action_major,
    policy_matrix_action_major,
    push_action_major,
)

#: Default cap on discounted sweeps (value iteration) or Newton steps.
DEFAULT_MAX_ITERATIONS = 100_000

#: ``method="auto"`` uses Newton's method (dense LU, O(S^3) per step) up to this many states.
NEWTON_MAX_STATES = 1024

_METHODS = ("auto", "newton", "value_iteration")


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
        iterations: () int; sweeps or Newton steps done (H for a finite horizon).
        error_bound: () bound on ``max_s |V(s) - V*(s)|`` (0 for a finite horizon).
    """

    converged: jax.Array
    iterations: jax.Array
    error_bound: jax.Array


def default_tolerance(dtype: Any) -> float:
    """Default relative tolerance of the iterative solvers: 1e-12 in float64, 1e-5 otherwise."""
    return 1e-12 if jnp.dtype(dtype) == jnp.float64 else 1e-5


def resolve_method(method: str, n_states: int) -> str:
    """The discounted solver for ``method`` ("auto" -> "newton" up to NEWTON_MAX_STATES)."""
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    if method == "auto":
        return "newton" if n_states <= NEWTON_MAX_STATES else "value_iteration"
    return method


# ------------------------------------------------------------------------------ scan unrolling
# XLA:CPU pays a fixed cost per loop trip (about 1 us: the loop's condition, its carried
# buffers); on small MDPs that is most of a backup. Short scans over small arrays are unrolled,
# as far as the unrolled steps stay small together: compiling grows faster than the unrolled
# code, and unrolling a scan whole over bigger steps cost seconds of compiling for microseconds
# of running. Measured (December 2026, soft value iteration, 61 states x 7 actions, H = 20, XLA's
# optimisations off as in the tests): unrolled whole 2.0-2.4 s to compile, 9 steps at a time
# 0.5-0.8 s, 4 at a time 0.3 s; timed benchmarks of the 37 x 7 (H = 20, 15 steps unrolled) and
# 90 x 4 (H = 18, 11) problems ran as fast as unrolled whole; 4 steps at a time made a 28 x 4
# MDP (H = 10, which stays unrolled whole) run twice as slow.
_UNROLL_MAX_STEP_SIZE = 4096  # elements of one step's (A, S) array
_UNROLL_MAX_STEPS = 32
_UNROLL_MAX_ELEMENTS = 4096  # elements of the (A, S) arrays of the steps unrolled together


def scan_unroll(step_size: int, length: int) -> int:
    """How many steps of a finite-horizon scan to unroll: all of a short scan over small arrays
    (the loop overhead dominates there), as many as keep ``_UNROLL_MAX_ELEMENTS`` of a short
    scan over bigger ones, else 1 (compile time and code size stay bounded)."""
    if step_size <= _UNROLL_MAX_STEP_SIZE and length <= _UNROLL_MAX_STEPS:
        return max(1, min(int(length), _UNROLL_MAX_ELEMENTS // max(int(step_size), 1)))
    return 1


# --------------------------------------------------------------------------------- aggregators
# Inner loops work in action-major layout (see irl.mdp.ActionMajor): an aggregator maps
# Q (A, S) to (V (S,), policy (A, S)). ``unroll`` says how to reduce over the few actions: as
# a chain of (S,) slices when Q is materialised (dense layouts: Q comes from a matmul), with a
# reduction when Q is a fused gather (sparse layouts), which the slices would recompute once per
# action. Measured per MCE-IRL iteration: 28-state cliff (dense) 10.7 us unrolled vs 14.5 us
# reduced; 2,000-state cliff (sparse) 8.7 ms unrolled vs 7.5 ms reduced.
_UNROLL_MAX_ACTIONS = 16


def _over_actions(combine: Callable, reduce: Callable, x: jax.Array, unroll: bool) -> jax.Array:
    """Reduces (A, S) over actions: unrolled for few actions of a materialised Q, else reduced."""
    if not unroll or x.shape[0] > _UNROLL_MAX_ACTIONS:
        return reduce(x, axis=0)
    total = x[0]
    for a in range(1, x.shape[0]):
        total = combine(total, x[a])
    return total


def soft_aggregate(q: jax.Array, unroll: bool = True) -> tuple[jax.Array, jax.Array]:
    """Eqs. 8-9: V = logsumexp_a Q, pi = exp(Q - V), stable (maximum subtracted)."""
    peak = jax.lax.stop_gradient(_over_actions(jnp.maximum, jnp.max, q, unroll))
    weights = jnp.exp(q - peak)
    total = _over_actions(jnp.add, jnp.sum, weights, unroll)
    return peak + jnp.log(total), weights / total


def _greedy_aggregate(q: jax.Array, unroll: bool = True) -> tuple[jax.Array, jax.Array]:
    """V = max_a Q; the greedy policy (one-hot, ties to the lowest action index)."""
    best = jnp.argmax(q, axis=0)
    policy = (jnp.arange(q.shape[0])[:, None] == best[None, :]).astype(q.dtype)
    return _over_actions(jnp.maximum, jnp.max, q, unroll), policy


def _boltzmann_aggregate(temperature: jax.Array) -> Callable:
    """V = max_a Q; the Boltzmann policy softmax(Q / temperature)."""

    def aggregate(q: jax.Array, unroll: bool = True) -> tuple[jax.Array, jax.Array]:
        value = _over_actions(jnp.maximum, jnp.max, q, unroll)
        return value, jax.nn.softmax(q / temperature, axis=0)

    return aggregate


def _materialised(op: ActionMajor) -> bool:
    """Whether backups on ``op`` materialise Q (dense matmul) rather than fuse a gather."""
    return op.flat is not None


# ----------------------------------------------------------------------------- reward forms
def terminal_offset(mdp: TabularMDP, dtype: Any) -> jax.Array:
    """(S,) the soft planner's reward in absorbing states: ``-log A`` ("end") or 0 ("loop")."""
    if mdp.terminal == "loop":
        return jnp.zeros(mdp.absorbing.shape, dtype)
    return jnp.where(mdp.absorbing, -jnp.log(jnp.asarray(mdp.n_actions, dtype)), 0).astype(dtype)


def soft_reward_action_major(mdp: TabularMDP, reward: jax.Array) -> jax.Array:
    """(A, S) reward of the soft planner from a masked (S, A) reward (terminal semantics)."""
    return reward.T + terminal_offset(mdp, reward.dtype)[None, :]


# -------------------------------------------------------------------------------- finite horizon
def finite_backward(
    op: ActionMajor,
    reward_as: jax.Array,
    discount: jax.Array,
    horizon: int,
    aggregate: Callable = soft_aggregate,
    *,
    emit_q: bool = True,
    emit_v: bool = True,
) -> tuple[jax.Array | None, jax.Array, jax.Array]:
    """Backward induction over t = H-1..0 with re-centred values, action-major.

    Args:
        op: the action-major transition (built once, outside loops).
        reward_as: (A, S) reward (absorbing states already handled).
        discount: () gamma.
        horizon: H.
        aggregate: Q (A, S) -> (V (S,), policy (A, S)).
        emit_q: whether to return Q (it is not needed for occupancies).
        emit_v: whether to return V for every t; if False only V_0 is returned, as (S,).

    Returns:
        ``(q, v, policy)``: Q (H, A, S) or None, V (H + 1, S) (or V_0 (S,)), policy (H, A, S).
    """
    n_states = reward_as.shape[1]
    unroll = _materialised(op)

    def step(carry, _):
        # V_{t+1} = v_tp1 + offset_tp1, with v_tp1[0] = 0 (re-centred on state 0: a max over
        # states would cost three dependent reductions per step and bound the values no better).
        v_tp1, offset_tp1 = carry
        q_t = reward_as + discount * expect_action_major(op, v_tp1)  # Q_t - discount * offset
        v_t, pi_t = aggregate(q_t, unroll)  # V_t - discount * offset_tp1
        shift = jax.lax.stop_gradient(v_t[0])
        base = discount * offset_tp1
        outputs = (q_t + base if emit_q else None, v_t + base if emit_v else None, pi_t)
        return (v_t - shift, base + shift), outputs

    init = (jnp.zeros((n_states,), reward_as.dtype), jnp.zeros((), reward_as.dtype))
    (v_0, offset_0), (q, v, policy) = jax.lax.scan(
        step, init, None, length=horizon, reverse=True, unroll=scan_unroll(reward_as.size, horizon)
    )
    if not emit_v:
        return q, v_0 + offset_0, policy
    v = jnp.concatenate([v, jnp.zeros((1, n_states), v.dtype)])  # V[H] = 0
    return q, v, policy


# ---------------------------------------------------------------------------- infinite horizon
class Discounted(NamedTuple):
    """A discounted soft solve: values, policy and what the occupancy can reuse.

    Attributes:
        v: (S,) the value estimate (MacQueen midpoint).
        policy: (A, S) the soft policy whose backup met the tolerance.
        lu: Newton only: the LU factorisation ``(lu, pivots)`` of ``I - gamma P_policy``;
            else None.
        info: the ``SolverInfo``.
    """

    v: jax.Array
    policy: jax.Array
    lu: tuple[jax.Array, jax.Array] | None
    info: SolverInfo


def _macqueen(v: jax.Array, tv: jax.Array, factor: jax.Array, tol: jax.Array):
    """Midpoint estimate, error bound and convergence after the backup v -> tv."""
    delta = tv - v
    low, high = jnp.min(delta), jnp.max(delta)
    v_mid = tv + factor * (low + high) / 2
    bound = factor * (high - low) / 2
    scale = jnp.maximum(1.0, jnp.max(jnp.abs(v_mid)))
    return v_mid, bound, bound <= tol * scale


def discounted_solve(
    op: ActionMajor,
    reward_as: jax.Array,
    discount: jax.Array,
    v0: jax.Array,
    tol: jax.Array,
    max_iterations: Any,
    method: str,
    aggregate: Callable = soft_aggregate,
) -> Discounted:
    """The discounted fixed point ``V = aggregate(r + gamma P V)`` (not differentiated).

    Args:
        op: action-major transition.
        reward_as: (A, S) reward.
        discount: () gamma < 1.
        v0: (S,) warm start.
        tol: () relative tolerance on ``max_s |V - V*|``.
        max_iterations: cap on sweeps or Newton steps.
        method: "newton" (soft aggregate only) or "value_iteration".
        aggregate: the backup's aggregator.

    Returns:
        ``Discounted(v, policy, lu, info)``.
    """
    n_actions, n_states = reward_as.shape
    factor = discount / (1 - discount)
    dtype = reward_as.dtype
    inf = jnp.asarray(jnp.inf, dtype)
    zero = jnp.asarray(0, jnp.int32)
    policy0 = jnp.full((n_actions, n_states), 1.0 / n_actions, dtype)

    def backup(v):
        return aggregate(reward_as + discount * expect_action_major(op, v), _materialised(op))

    if method == "value_iteration":

        def vi_cond(state):
            iteration, _, _, _, done = state
            return jnp.logical_not(done) & (iteration < max_iterations)

        def vi_body(state):
            iteration, v, _, _, _ = state
            tv, policy = backup(v)
            v_mid, bound, done = _macqueen(v, tv, factor, tol)
            return iteration + 1, v_mid, policy, bound, done

        state = (zero, v0.astype(dtype), policy0, inf, jnp.asarray(False))
        iterations, v, policy, bound, done = jax.lax.while_loop(vi_cond, vi_body, state)
        return Discounted(v, policy, None, SolverInfo(done, iterations, bound))

    eye = jnp.eye(n_states, dtype=dtype)

    def factorise(policy):
        return jsl.lu_factor(eye - discount * policy_matrix_action_major(op, policy))

    def nt_cond(state):
        iteration, _, _, _, _, done = state
        return jnp.logical_not(done) & (iteration < max_iterations)

    def nt_body(state):
        iteration, v, _, _, _, _ = state
        tv, policy = backup(v)
        v_mid, bound, done = _macqueen(v, tv, factor, tol)
        lu = factorise(policy)
        # Newton step on V - T(V): solve (I - gamma P_pi) V' = T(v) - gamma P_pi v = r_pi + H_pi.
        rhs = tv - discount * jnp.sum(policy * expect_action_major(op, v), axis=0)
        v_next = jnp.where(done, v_mid, jsl.lu_solve(lu, rhs))
        return iteration + 1, v_next, policy, lu, bound, done

    lu0 = (eye, jnp.arange(n_states, dtype=jnp.int32))
    state = (zero, v0.astype(dtype), policy0, lu0, inf, jnp.asarray(False))
    iterations, v, policy, lu, bound, done = jax.lax.while_loop(nt_cond, nt_body, state)
    return Discounted(v, policy, lu, SolverInfo(done, iterations, bound))


def implicit_values(
    op: ActionMajor,
    reward_as: jax.Array,
    discount: jax.Array,
    solution: Discounted,
    aggregate: Callable = soft_aggregate,
) -> tuple[jax.Array, jax.Array]:
    """Values and policy with the derivatives of the exact fixed point (implicit function).

    One Newton step from the converged ``x``: ``x + (I - gamma P_pi)^{-1} (T(x) - x)``, with
    the system held constant; its value is ``x`` up to the tolerance, its derivatives with
    respect to the reward and the transition are those of V*.

    Returns:
        ``(v (S,), policy (A, S))``.
    """
    x = jax.lax.stop_gradient(solution.v)
    tx, _ = aggregate(reward_as + discount * expect_action_major(op, x), _materialised(op))
    residual = tx - x
    policy = jax.lax.stop_gradient(solution.policy)
    v = x + policy_evaluation_solve(
        jax.lax.stop_gradient(op), policy, jax.lax.stop_gradient(discount), residual, solution.lu
    )
    _, policy = aggregate(reward_as + discount * expect_action_major(op, v), _materialised(op))
    return v, policy


def policy_evaluation_solve(
    op: ActionMajor,
    policy: jax.Array,
    discount: jax.Array,
    rhs: jax.Array,
    lu: tuple[jax.Array, jax.Array] | None = None,
    *,
    transpose: bool = False,
    iterative: bool = False,
) -> jax.Array:
    """``(I - gamma P_pi)^{-1} rhs`` (or its transpose), linear and differentiable in ``rhs``.

    Uses the LU factorisation when given (or builds one for S <= NEWTON_MAX_STATES unless
    ``iterative``); otherwise a
    ``lax.custom_linear_solve`` around the iteration ``x <- rhs + gamma P_pi x`` (a
    gamma-contraction), which JAX can transpose for reverse-mode derivatives.
    """
    n_states = rhs.shape[0]
    if lu is None and n_states <= NEWTON_MAX_STATES and not iterative:
        eye = jnp.eye(n_states, dtype=rhs.dtype)
        lu = jsl.lu_factor(eye - discount * policy_matrix_action_major(op, policy))
    if lu is not None:
        return jsl.lu_solve(lu, rhs, trans=1 if transpose else 0)

    def apply(x):  # gamma P_pi x, (S,)
        return discount * jnp.sum(policy * expect_action_major(op, x), axis=0)

    def apply_transpose(x):  # gamma P_pi^T x
        return discount * push_action_major(op, policy * x[None, :])

    def iterate(step):
        def solve(_, b):
            tol = 10 * jnp.finfo(b.dtype).eps * jnp.maximum(1.0, jnp.max(jnp.abs(b)))
            factor = discount / (1 - discount)

            def cond(state):
                iteration, _, change = state
                return (change > tol) & (iteration < DEFAULT_MAX_ITERATIONS)

            def body(state):
                iteration, x, _ = state
                new = b + step(x)
                return iteration + 1, new, factor * jnp.max(jnp.abs(new - x))

            return jax.lax.while_loop(cond, body, (0, b, jnp.asarray(jnp.inf, b.dtype)))[1]

        return solve

    first, second = (apply_transpose, apply) if transpose else (apply, apply_transpose)
    return jax.lax.custom_linear_solve(
        lambda x: x - first(x), rhs, solve=iterate(first), transpose_solve=iterate(second)
    )


# ------------------------------------------------------------------------------------ public API
def _validated_reward(mdp: TabularMDP, reward: Any, validate: bool) -> jax.Array:
    if not isinstance(mdp, TabularMDP):
        raise TypeError(f"mdp must be a TabularMDP, got {type(mdp).__name__}")
    if validate and _checks.is_concrete(reward):
        _checks.check_finite("reward", reward)
        terms = mdp.horizon if mdp.horizon is not None else None
        if terms is None and _checks.is_concrete(mdp.discount) and mdp.discount.ndim == 0:
            terms = 1.0 / (1.0 - float(mdp.discount))
        _checks.check_magnitude(
            "reward", reward, terms or 1.0, _checks.float_dtype(reward, mdp.transition)
        )
    return reward


def _check_method(mdp: TabularMDP, method: str) -> str:
    return resolve_method(method, mdp.n_states)


def soft_value_iteration(
    mdp: TabularMDP,
    reward: Any,
    *,
    tol: Any = None,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    v0: Any = None,
    with_info: bool = False,
    method: str = "auto",
    validate: bool = True,
) -> Plan | tuple[Plan, SolverInfo]:
    """Soft (maximum causal entropy) value iteration, Eqs. 8-10, in log space.

    Args:
        mdp: the MDP; finite horizon or discounted.
        reward: r(s) (S,), r(s, a) (S, A) or r(s, a, s') (S, A, S); zero in absorbing states.
        tol: discounted only: relative tolerance on ``max_s |V - V*|`` (scaled by
            ``max(1, max_s |V|)``); default 1e-12 in float64, 1e-5 in float32.
        max_iterations: discounted only: cap on Newton steps or sweeps; non-convergence is
            reported in the info.
        v0: discounted only: (S,) starting values (warm start); default zeros.
        with_info: also return a ``SolverInfo``.
        method: discounted only: "newton", "value_iteration" or "auto" (see the module
            docstring).
        validate: check (on concrete inputs) that the reward is finite and cannot overflow.

    Returns:
        ``Plan(q, v, policy)``: finite horizon Q (H, S, A), V (H + 1, S), policy (H, S, A);
        discounted Q (S, A), V (S,), policy (S, A). With ``with_info``, ``(plan, info)``.

    Raises:
        ValueError: ``reward`` has an unsupported shape, is not finite or would overflow; an
            unknown ``method``.

    Example:
        >>> import numpy as np, irl
        >>> mdp = irl.TabularMDP(np.ones((1, 2, 1)), [1.0], horizon=2)
        >>> plan = irl.soft_value_iteration(mdp, np.zeros((1, 2)))
        >>> np.round(np.asarray(plan.v[:, 0]) / np.log(2), 6)
        array([2., 1., 0.])
    """
    reward = _validated_reward(mdp, reward, validate)
    method = _check_method(mdp, method)
    return _soft_value_iteration(
        mdp,
        reward,
        tol=tol,
        max_iterations=max_iterations,
        v0=v0,
        with_info=with_info,
        method=method,
    )


@functools.partial(jax.jit, static_argnames=("with_info", "method"))
def _soft_value_iteration(mdp, reward, *, tol, max_iterations, v0, with_info, method):
    reward = state_action_reward(mdp, reward)
    reward_as = soft_reward_action_major(mdp, reward)
    op = action_major(mdp)
    if mdp.horizon is not None:
        q, v, policy = finite_backward(op, reward_as, mdp.discount, mdp.horizon)
        plan = Plan(jnp.swapaxes(q, 1, 2), v, jnp.swapaxes(policy, 1, 2))
        info = _finite_info(mdp, reward.dtype)
    else:
        tol = default_tolerance(reward.dtype) if tol is None else tol
        sg = jax.lax.stop_gradient  # the loop is not differentiated (see implicit_values)
        solution = discounted_solve(
            sg(op),
            sg(reward_as),
            sg(mdp.discount),
            _initial_values(mdp, v0, reward.dtype),
            jnp.asarray(tol, reward.dtype),
            max_iterations,
            method,
        )
        v, _ = implicit_values(op, reward_as, mdp.discount, solution)
        q = reward_as + mdp.discount * expect_action_major(op, v)
        v_out, policy = soft_aggregate(q, _materialised(op))
        plan, info = Plan(q.T, v_out, policy.T), solution.info
    return (plan, info) if with_info else plan


def value_iteration(
    mdp: TabularMDP,
    reward: Any,
    *,
    temperature: Any = None,
    tol: Any = None,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    with_info: bool = False,
    validate: bool = True,
) -> Plan | tuple[Plan, SolverInfo]:
    """Hard-max value iteration and a greedy or Boltzmann policy (the paper's Alg. 3, line 8).

    .. math::

        Q_t(s, a) = r(s, a) + \\gamma \\sum_{s'} P(s' | s, a) V_{t+1}(s'), \\qquad
        V_t(s) = \\max_a Q_t(s, a).

    Absorbing states have value 0 (with zero reward the max over their actions is 0), whatever
    ``mdp.terminal``.

    Args:
        mdp: the MDP; finite horizon or discounted.
        reward: r(s) (S,), r(s, a) (S, A) or r(s, a, s') (S, A, S); zero in absorbing states.
        temperature: None for the deterministic greedy policy (one-hot rows, ties to the lowest
            action), or a positive temperature for the stochastic Boltzmann policy
            ``softmax(Q / temperature)`` over the optimal Q.
        tol: discounted only: relative tolerance (see ``soft_value_iteration``).
        max_iterations: discounted only: cap on sweeps.
        with_info: also return a ``SolverInfo``.
        validate: check (on concrete inputs) that the reward is finite and cannot overflow and
            that ``temperature`` is a finite number > 0.

    Returns:
        ``Plan(q, v, policy)`` with the shapes of ``soft_value_iteration``; ``v`` is the optimal
        value (it is not the value of the Boltzmann policy). With ``with_info``,
        ``(plan, info)``.

    Raises:
        ValueError: a bad reward (see ``soft_value_iteration``) or temperature.

    Example:
        >>> import numpy as np, irl
        >>> mdp = irl.TabularMDP(np.ones((1, 2, 1)), [1.0], horizon=3)
        >>> plan = irl.value_iteration(mdp, np.array([[1.0, 0.0]]))
        >>> plan.v[:, 0].tolist(), plan.policy[0, 0].tolist()
        ([3.0, 2.0, 1.0, 0.0], [1.0, 0.0])
    """
    reward = _validated_reward(mdp, reward, validate)
    if validate and temperature is not None and _checks.is_concrete(temperature):
        value = float(temperature)
        if not (value > 0 and value < float("inf")):
            raise ValueError(
                f"temperature must be a finite number > 0 or None, got {temperature!r}"
            )
    return _value_iteration(
        mdp,
        reward,
        temperature=temperature,
        tol=tol,
        max_iterations=max_iterations,
        with_info=with_info,
    )


@functools.partial(jax.jit, static_argnames=("with_info",))
def _value_iteration(mdp, reward, *, temperature, tol, max_iterations, with_info):
    reward = state_action_reward(mdp, reward)
    if temperature is None:
        aggregate = _greedy_aggregate
    else:
        aggregate = _boltzmann_aggregate(jnp.asarray(temperature, reward.dtype))
    op, reward_as = action_major(mdp), reward.T
    if mdp.horizon is not None:
        q, v, policy = finite_backward(op, reward_as, mdp.discount, mdp.horizon, aggregate)
        plan = Plan(jnp.swapaxes(q, 1, 2), v, jnp.swapaxes(policy, 1, 2))
        info = _finite_info(mdp, reward.dtype)
    else:
        tol = default_tolerance(reward.dtype) if tol is None else tol
        solution = discounted_solve(
            op,
            reward_as,
            mdp.discount,
            jnp.zeros((mdp.n_states,), reward.dtype),
            jnp.asarray(tol, reward.dtype),
            max_iterations,
            "value_iteration",
            _greedy_aggregate,
        )
        q = reward_as + mdp.discount * expect_action_major(op, solution.v)
        v_out, policy = aggregate(q, _materialised(op))
        plan, info = Plan(q.T, v_out, policy.T), solution.info
    return (plan, info) if with_info else plan


def log_partition(
    mdp: TabularMDP,
    reward: Any,
    *,
    tol: Any = None,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    method: str = "auto",
    validate: bool = True,
) -> jax.Array:
    """The log-partition function of the MCE policy, ``log Z = sum_s initial(s) V_0(s)``.

    Its gradient with respect to r(s, a) is the (discounted) state-action occupancy of the soft
    policy, ``sum_{t<H} gamma^t D_t(s, a)`` (the feature-matching identity behind Eq. 12), in
    live states; it is zero in absorbing states, whose reward is fixed at zero.

    Args:
        mdp: the MDP; finite horizon or discounted.
        reward: r(s) (S,), r(s, a) (S, A) or r(s, a, s') (S, A, S).
        tol: discounted only: relative tolerance.
        max_iterations: discounted only: cap on Newton steps or sweeps.
        method: discounted only: see ``soft_value_iteration``.
        validate: see ``soft_value_iteration``.

    Returns:
        () the log-partition value.
    """
    reward = _validated_reward(mdp, reward, validate)
    return _log_partition(
        mdp, reward, tol=tol, max_iterations=max_iterations, method=_check_method(mdp, method)
    )


@functools.partial(jax.jit, static_argnames=("method",))
def _log_partition(mdp, reward, *, tol, max_iterations, method):
    reward = state_action_reward(mdp, reward)
    reward_as = soft_reward_action_major(mdp, reward)
    op = action_major(mdp)
    if mdp.horizon is not None:
        _, v0, _ = finite_backward(
            op, reward_as, mdp.discount, mdp.horizon, emit_q=False, emit_v=False
        )
    else:
        tol = default_tolerance(reward.dtype) if tol is None else tol
        sg = jax.lax.stop_gradient
        solution = discounted_solve(
            sg(op),
            sg(reward_as),
            sg(mdp.discount),
            jnp.zeros((mdp.n_states,), reward.dtype),
            jnp.asarray(tol, reward.dtype),
            max_iterations,
            method,
        )
        v0, _ = implicit_values(op, reward_as, mdp.discount, solution)
    return jnp.dot(mdp.initial.astype(reward.dtype), v0)


def _initial_values(mdp: TabularMDP, v0: Any, dtype: Any) -> jax.Array:
    if v0 is None:
        return jnp.zeros((mdp.n_states,), dtype)
    v0 = jnp.asarray(v0, dtype)
    if v0.shape != (mdp.n_states,):
        raise ValueError(f"v0 must have shape (S,) = ({mdp.n_states},), got {v0.shape}")
    return v0


def _finite_info(mdp: TabularMDP, dtype: Any) -> SolverInfo:
    return SolverInfo(jnp.asarray(True), jnp.asarray(mdp.horizon, jnp.int32), jnp.zeros((), dtype))
