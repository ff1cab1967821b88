"""Maximum Causal Entropy inverse reinforcement learning (paper Appendix A.3, Eqs. 5-12).

With a linear reward ``R_theta(s, a) = theta . phi(s, a)`` (Eq. 11), MCE-IRL minimises the convex
dual (Ziebart 2010, ch. 9)

.. math::

    L(\\theta) = \\log Z_\\theta - \\theta \\cdot f_D + \\tfrac{\\lambda}{2} \\lVert\\theta\\rVert^2,
    \\qquad
    \\nabla L(\\theta) = \\underbrace{\\sum_{s,a} D_\\theta(s, a) \\phi(s, a)}_{f_\\theta}
                         - f_D + \\lambda \\theta,

where ``log Z`` is :func:`irl.log_partition`, ``D_theta`` the occupancy of the soft policy
(Eqs. 8-10, :func:`irl.occupancy_measures`) and ``f_D`` the demonstrations' feature expectation
(Eq. 5). The gradient is the feature-matching gap of Eq. 12. Planner and occupancy share one
time indexing and one discount, so this gradient is exact.

The whole training loop is one jit-compiled ``lax.while_loop`` carrying the optax state. It
stops when ``||grad||_2 <= grad_tol`` or ``||f_theta - f_D||_inf <= gap_tol`` (converged), when
the loss stops being finite, or after ``max_iterations`` updates (not converged). Discounted
problems warm-start each soft value iteration from the previous one; their occupancy is an exact
linear solve for dense MDPs of at most 1024 states, and otherwise an iteration warm-started from
the previous occupancy. :func:`mce_irl_batch` runs the same loop under ``jax.vmap`` on stacks of MDPs, features and
demonstrations; each member stops on its own criterion, so batched and one-by-one results agree.

Optimisers: Adam by default; any optax ``GradientTransformation`` works, including
``optax.lbfgs()`` (its line search evaluates the loss through a custom VJP whose gradient is the
occupancy gap). Create an optimiser once and reuse it: jit specialises on the object.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from irl import _checks
from irl.demonstrations import (
    Demonstrations,
    check_demonstrations,
    demonstration_occupancy,
)
from irl.features import linear_reward, state_action_features
from irl.mdp import TabularMDP, stack_mdps
from irl.occupancy import _discounted_iterate, _discounted_solve, _finite, auto_method
from irl.planning import (
    DEFAULT_MAX_ITERATIONS,
    _finish,
    _finite_backward,
    _iterate,
    _soft_aggregate,
    default_tolerance,
)

#: Default Adam learning rate.
DEFAULT_LEARNING_RATE = 0.05


class MCEIRLResult(NamedTuple):
    """Result of :func:`mce_irl` (a leading batch axis N for :func:`mce_irl_batch`).

    Attributes:
        theta: (F,) learned reward weights.
        reward: (S, A) learned reward ``theta . phi(s, a)`` (zero in absorbing states).
        policy: (H, S, A) or (S, A) soft policy of the learned reward.
        converged: () bool, a stopping tolerance was met.
        iterations: () int, optimiser updates done.
        gap_history: (iterations + 1,) ``||f_theta_k - f_D||_inf`` at theta_0..theta_final
            (batched: (N, max_iterations + 1), NaN after each member's last iteration).
        grad_norm_history: like ``gap_history``, ``||grad L(theta_k)||_2``.
        feature_gap: (F,) final ``f_theta - f_D``.
        demo_features: (F,) the demonstrations' feature expectation f_D.
        loss: () final dual objective L(theta).
        planner_converged: () bool, every discounted soft value iteration met its tolerance
            (always True for a finite horizon).
    """

    theta: jax.Array
    reward: jax.Array
    policy: jax.Array
    converged: jax.Array
    iterations: jax.Array
    gap_history: jax.Array
    grad_norm_history: jax.Array
    feature_gap: jax.Array
    demo_features: jax.Array
    loss: jax.Array
    planner_converged: jax.Array


class DualEvaluation(NamedTuple):
    """The dual objective and its gradient at one theta (one MCE-IRL iteration's work).

    Attributes:
        loss: () ``log Z - theta . f_D + l2 / 2 ||theta||^2``.
        grad: (F,) ``f_theta - f_D + l2 theta``.
        feature_gap: (F,) ``f_theta - f_D``.
        policy: soft policy of ``theta . phi``: (S, A) discounted; for a finite horizon the
            internal action-major (H, A, S) inside the training loop, (H, S, A) from
            ``mce_gradient``.
        values: (S,) discounted: the soft value V (the next warm start); finite: V_0.
        state: (S,) state occupancy (discounted: the next warm start).
        planner_converged: () bool (always True for a finite horizon).
    """

    loss: jax.Array
    grad: jax.Array
    feature_gap: jax.Array
    policy: jax.Array
    values: jax.Array
    state: jax.Array
    planner_converged: jax.Array


class _Settings(NamedTuple):
    """Static solver settings (hashable; jit specialises on them)."""

    optimizer: Any
    history_size: int


class _Controls(NamedTuple):
    """Traced solver controls (shape () each), so changing them never recompiles."""

    grad_tol: jax.Array
    gap_tol: jax.Array
    planner_tol: jax.Array
    max_iterations: jax.Array
    planner_max_iterations: jax.Array


# --------------------------------------------------------------------------------- evaluation
def _evaluate(
    mdp: TabularMDP,
    phi: jax.Array,
    demo_features: jax.Array,
    theta: jax.Array,
    l2: jax.Array,
    values0: jax.Array,
    state0: jax.Array,
    planner_tol: jax.Array,
    planner_max_iterations: jax.Array,
) -> DualEvaluation:
    """Dual loss and gradient (Eq. 12) at ``theta``; pure and unbatched."""
    reward = linear_reward(phi, theta)
    initial = mdp.initial.astype(reward.dtype)
    if mdp.horizon is not None:
        _, values, policy = _finite_backward(
            mdp, reward, _soft_aggregate, emit_q=False, emit_v=False, action_major_policy=True
        )
        log_z, converged = initial @ values, jnp.asarray(True)
        state_action = _finite(mdp, policy, False, action_major_policy=True).state_action
    else:
        values, info = _iterate(
            mdp, reward, values0, planner_tol, planner_max_iterations, _soft_aggregate
        )
        policy = _finish(mdp, reward, values, _soft_aggregate).policy
        log_z, converged = initial @ values, info.converged
        if auto_method(mdp) == "iterate":
            state, occupancy_info = _discounted_iterate(
                mdp, policy, planner_tol, planner_max_iterations, state0
            )
            converged = converged & occupancy_info.converged
        else:
            state = _discounted_solve(mdp, policy)
        state_action = state[:, None] * policy
    model_features = jnp.einsum("sa,saf->f", state_action, phi)
    gap = model_features - demo_features
    loss = log_z - theta @ demo_features + 0.5 * l2 * theta @ theta
    return DualEvaluation(
        loss, gap + l2 * theta, gap, policy, values, state_action.sum(-1), converged
    )


@jax.custom_vjp
def _dual_loss(mdp, phi, demo_features, theta, l2, values0, state0, planner_tol, planner_max):
    """The dual loss with the occupancy-gap gradient (for line searches)."""
    return _evaluate(
        mdp, phi, demo_features, theta, l2, values0, state0, planner_tol, planner_max
    ).loss


def _dual_loss_fwd(mdp, phi, demo_features, theta, l2, values0, state0, planner_tol, planner_max):
    evaluation = _evaluate(
        mdp, phi, demo_features, theta, l2, values0, state0, planner_tol, planner_max
    )
    return evaluation.loss, evaluation.grad


def _dual_loss_bwd(grad, cotangent):
    return None, None, None, cotangent * grad, None, None, None, None, None


_dual_loss.defvjp(_dual_loss_fwd, _dual_loss_bwd)


# ------------------------------------------------------------------------------ training loop
class _LoopState(NamedTuple):
    iteration: jax.Array  # () int32, updates applied so far
    theta: jax.Array  # (F,) the point evaluated by the next body
    opt_state: Any
    evaluation: DualEvaluation  # at the last evaluated theta
    done: jax.Array  # () bool
    planner_converged: jax.Array  # () bool, over all evaluations
    gap_history: jax.Array  # (history_size,)
    grad_norm_history: jax.Array  # (history_size,)


def _public_policy(mdp: TabularMDP, policy: jax.Array) -> jax.Array:
    """(H, A, S) internal finite-horizon policy -> (H, S, A); discounted policies pass."""
    return policy if mdp.horizon is None else jnp.swapaxes(policy, 1, 2)


def _met_tolerance(evaluation: DualEvaluation, controls: _Controls) -> jax.Array:
    grad_small = jnp.linalg.norm(evaluation.grad) <= controls.grad_tol
    gap_small = jnp.max(jnp.abs(evaluation.feature_gap)) <= controls.gap_tol
    return grad_small | gap_small


def _train(
    mdp: TabularMDP,
    phi: jax.Array,
    demo_features: jax.Array,
    theta0: jax.Array,
    l2: jax.Array,
    controls: _Controls,
    settings: _Settings,
) -> MCEIRLResult:
    """The jit-compilable MCE-IRL loop for one MDP (vmapped for batches).

    Each loop body evaluates the dual at ``theta_k`` (records its gap), decides whether to stop
    (tolerance met, non-finite loss, or ``k == max_iterations``) and otherwise applies one
    optimiser update, so the graph holds a single planner/occupancy evaluation.
    """
    optimizer = optax.with_extra_args_support(settings.optimizer)
    dtype = phi.dtype
    n_states = mdp.n_states

    def evaluate(theta, values0, state0):
        return _evaluate(
            mdp,
            phi,
            demo_features,
            theta,
            l2,
            values0,
            state0,
            controls.planner_tol,
            controls.planner_max_iterations,
        )

    placeholder = jax.eval_shape(
        evaluate, theta0, jnp.zeros((n_states,), dtype), jnp.zeros((n_states,), dtype)
    )
    placeholder = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), placeholder)
    placeholder = placeholder._replace(
        state=mdp.initial.astype(dtype), planner_converged=jnp.asarray(True)
    )
    history = jnp.full((settings.history_size,), jnp.nan, dtype)
    state = _LoopState(
        iteration=jnp.asarray(0, jnp.int32),
        theta=theta0,
        opt_state=optimizer.init(theta0),
        evaluation=placeholder,
        done=jnp.asarray(False),
        planner_converged=jnp.asarray(True),
        gap_history=history,
        grad_norm_history=history,
    )

    def body(state: _LoopState) -> _LoopState:
        previous = state.evaluation
        evaluation = evaluate(state.theta, previous.values, previous.state)
        finite = jnp.isfinite(evaluation.loss) & jnp.all(jnp.isfinite(evaluation.grad))
        done = (
            _met_tolerance(evaluation, controls)
            | jnp.logical_not(finite)
            | (state.iteration >= controls.max_iterations)
        )

        def value_fn(theta):
            return _dual_loss(
                mdp,
                phi,
                demo_features,
                theta,
                l2,
                evaluation.values,
                evaluation.state,
                controls.planner_tol,
                controls.planner_max_iterations,
            )

        def update(_):
            updates, opt_state = optimizer.update(
                evaluation.grad,
                state.opt_state,
                state.theta,
                value=evaluation.loss,
                grad=evaluation.grad,
                value_fn=value_fn,
            )
            return optax.apply_updates(state.theta, updates), opt_state

        theta, opt_state = jax.lax.cond(
            done, lambda _: (state.theta, state.opt_state), update, None
        )
        k = state.iteration
        return _LoopState(
            iteration=k + jnp.logical_not(done).astype(k.dtype),
            theta=theta,
            opt_state=opt_state,
            evaluation=evaluation,
            done=done,
            planner_converged=state.planner_converged & evaluation.planner_converged,
            gap_history=state.gap_history.at[k].set(jnp.max(jnp.abs(evaluation.feature_gap))),
            grad_norm_history=state.grad_norm_history.at[k].set(jnp.linalg.norm(evaluation.grad)),
        )

    final = jax.lax.while_loop(lambda state: jnp.logical_not(state.done), body, state)
    evaluation = final.evaluation
    return MCEIRLResult(
        theta=final.theta,
        reward=linear_reward(phi, final.theta),
        policy=_public_policy(mdp, evaluation.policy),
        converged=_met_tolerance(evaluation, controls),
        iterations=final.iteration,
        gap_history=final.gap_history,
        grad_norm_history=final.grad_norm_history,
        feature_gap=evaluation.feature_gap,
        demo_features=demo_features,
        loss=evaluation.loss,
        planner_converged=final.planner_converged,
    )


def _demo_features(mdp, phi, target, kind):
    """The demonstrations' feature expectation f_D (F,) from trajectories or an occupancy."""
    if kind == "trajectories":
        occupancy = demonstration_occupancy(mdp, target)
    elif kind == "occupancy":
        occupancy = target
    else:
        return jnp.asarray(target, phi.dtype)
    return jnp.einsum("sa,saf->f", jnp.asarray(occupancy, phi.dtype), phi)


@functools.partial(jax.jit, static_argnames=("kind",))
def _prepare(mdp, features, target, *, kind):
    phi = state_action_features(mdp, features)
    return phi, _demo_features(mdp, phi, target, kind)


@functools.partial(jax.jit, static_argnames=("kind",))
def _prepare_batch(mdps, features, target, *, kind):
    return jax.vmap(lambda m, f, t: _prepare(m, f, t, kind=kind))(mdps, features, target)


@functools.partial(jax.jit, static_argnames=("settings",))
def _solve(mdp, phi, demo_features, theta0, l2, controls, *, settings):
    return _train(mdp, phi, demo_features, theta0, l2, controls, settings)


@functools.partial(jax.jit, static_argnames=("settings",))
def _solve_batch(mdps, phi, demo_features, theta0, l2, controls, *, settings):
    def one(mdp, phi, demo_features, theta0):
        return _train(mdp, phi, demo_features, theta0, l2, controls, settings)

    return jax.vmap(one)(mdps, phi, demo_features, theta0)


# ------------------------------------------------------------------------------------ public API
@functools.lru_cache(maxsize=32)
def _named_optimizer(name: str, learning_rate: float) -> optax.GradientTransformation:
    if name == "adam":
        return optax.adam(learning_rate)
    if name == "lbfgs":
        return optax.lbfgs()
    raise ValueError(
        f"optimizer must be 'adam', 'lbfgs', None or an optax transformation, got {name!r}"
    )


def _resolve_optimizer(optimizer: Any, learning_rate: float) -> Any:
    if optimizer is None:
        optimizer = "adam"
    if isinstance(optimizer, str):
        return _named_optimizer(optimizer, float(learning_rate))
    if not isinstance(optimizer, optax.GradientTransformation):
        raise TypeError(
            f"optimizer must be None, 'adam', 'lbfgs' or an optax GradientTransformation, got "
            f"{type(optimizer).__name__}"
        )
    return optimizer


def _target(mdp: TabularMDP, demonstrations: Any, n_features: int | None, batch_ndim: int):
    """Classifies and validates the demonstrations; returns (kind, array or Demonstrations)."""
    if isinstance(demonstrations, Demonstrations | tuple | list):
        return "trajectories", check_demonstrations(mdp, demonstrations, batch_ndim=batch_ndim)
    array = np.asarray(demonstrations)
    lead = array.shape[:batch_ndim]
    if array.ndim == batch_ndim + 2:
        expected = (*lead, mdp.n_states, mdp.n_actions)
        if array.shape != expected:
            raise ValueError(
                f"a demonstration occupancy must have shape (S, A) = {expected}, got {array.shape}"
            )
        _checks.check_finite("demonstration occupancy", array)
        if (array < 0).any():
            raise ValueError("a demonstration occupancy must be non-negative")
        return "occupancy", jnp.asarray(array)
    if array.ndim == batch_ndim + 1:
        if n_features is not None and array.shape[-1] != n_features:
            raise ValueError(
                f"a demonstration feature expectation must have shape (F,) = ({n_features},), "
                f"got {array.shape}"
            )
        _checks.check_finite("demonstration feature expectation", array)
        return "features", jnp.asarray(array)
    raise ValueError(
        "demonstrations must be trajectories, an (S, A) occupancy or an (F,) feature "
        f"expectation; got an array of shape {array.shape}"
    )


def _history_size(max_iterations: int) -> int:
    """Capacity of the history arrays: the next power of two >= max_iterations + 1 (min 16).

    Buckets keep jit from recompiling for every new ``max_iterations``.
    """
    return max(16, 1 << int(max_iterations).bit_length())


def _common_arguments(
    optimizer,
    learning_rate,
    max_iterations,
    grad_tol,
    gap_tol,
    l2,
    planner_tol,
    planner_max_iterations,
    dtype,
):
    max_iterations = _checks.check_positive_int("max_iterations", max_iterations)
    planner_max_iterations = _checks.check_positive_int(
        "planner_max_iterations", planner_max_iterations
    )
    settings = _Settings(
        optimizer=_resolve_optimizer(optimizer, learning_rate),
        history_size=_history_size(max_iterations),
    )
    grad_tol = -1.0 if grad_tol is None else _checks.check_non_negative("grad_tol", grad_tol)
    gap_tol = -1.0 if gap_tol is None else _checks.check_non_negative("gap_tol", gap_tol)
    planner_tol = (
        default_tolerance(dtype)
        if planner_tol is None
        else _checks.check_non_negative("planner_tol", planner_tol)
    )
    controls = _Controls(
        grad_tol=jnp.asarray(grad_tol, dtype),
        gap_tol=jnp.asarray(gap_tol, dtype),
        planner_tol=jnp.asarray(planner_tol, dtype),
        max_iterations=jnp.asarray(max_iterations, jnp.int32),
        planner_max_iterations=jnp.asarray(planner_max_iterations, jnp.int32),
    )
    l2 = jnp.asarray(_checks.check_non_negative("l2", l2), dtype)
    return settings, controls, l2, max_iterations


def _check_features(features: Any, name: str = "features") -> jax.Array:
    host = np.asarray(features)
    if not (np.issubdtype(host.dtype, np.floating) or np.issubdtype(host.dtype, np.integer)):
        raise TypeError(f"{name} must be numeric, got dtype {host.dtype}")
    _checks.check_finite(name, host)
    return jnp.asarray(features)


def _theta0(theta0: Any, lead: tuple[int, ...], n_features: int, dtype: Any) -> jax.Array:
    if theta0 is None:
        return jnp.zeros((*lead, n_features), dtype)
    theta0 = np.asarray(theta0)
    _checks.check_finite("theta0", theta0)
    if theta0.shape == (n_features,) and lead:
        theta0 = np.broadcast_to(theta0, (*lead, n_features))
    if theta0.shape != (*lead, n_features):
        raise ValueError(f"theta0 must have shape {(*lead, n_features)}, got {theta0.shape}")
    return jnp.asarray(theta0, dtype)


def mce_irl(
    mdp: TabularMDP,
    features: Any,
    demonstrations: Any,
    *,
    optimizer: Any = None,
    learning_rate: float = DEFAULT_LEARNING_RATE,
    max_iterations: int = 1000,
    grad_tol: float | None = 1e-4,
    gap_tol: float | None = 1e-3,
    theta0: Any = None,
    l2: float = 0.0,
    planner_tol: float | None = None,
    planner_max_iterations: int = DEFAULT_MAX_ITERATIONS,
) -> MCEIRLResult:
    """Learns a linear reward by Maximum Causal Entropy IRL (Eqs. 5-12).

    Args:
        mdp: the MDP (finite horizon or discounted, dense or sparse).
        features: phi(s) (S, F), phi(s, a) (S, A, F) or phi(s, a, s') (S, A, S, F).
        demonstrations: ``Demonstrations(states, actions, mask=None, lengths=None)`` or a
            ``(states, actions[, mask])`` tuple of (N, T) arrays; or a precomputed discounted
            state-action occupancy (S, A) on the scale of ``occupancy_measures``; or a feature
            expectation (F,).
        optimizer: None or "adam" (``optax.adam(learning_rate)``), "lbfgs" (``optax.lbfgs()``),
            or any optax ``GradientTransformation`` (create it once and reuse it).
        learning_rate: Adam learning rate for ``optimizer`` None or "adam".
        max_iterations: cap on optimiser updates.
        grad_tol: stop when ``||grad L||_2 <= grad_tol`` (None disables).
        gap_tol: stop when ``||f_theta - f_D||_inf <= gap_tol`` (None disables).
        theta0: (F,) initial weights (default zeros).
        l2: L2 regularisation strength lambda >= 0.
        planner_tol: discounted only: relative tolerance of the inner soft value iteration
            (and sparse occupancy iteration); default 1e-12 in float64, 1e-5 in float32.
        planner_max_iterations: discounted only: cap on inner sweeps.

    Returns:
        ``MCEIRLResult`` (histories trimmed to ``iterations + 1`` entries).

    Raises:
        ValueError: non-finite features or theta0, shape mismatches, demonstrations out of range
            (the first bad index is reported) or beyond the horizon, negative tolerances or l2.
        TypeError: a wrong kind of MDP, optimiser or demonstrations.

    Example:
        >>> import numpy as np, irl
        >>> transition = np.full((2, 2, 2), 0.5)
        >>> mdp = irl.TabularMDP(transition, [0.5, 0.5], horizon=5)
        >>> demos = irl.Demonstrations(np.zeros((4, 5), int), np.ones((4, 5), int))
        >>> result = irl.mce_irl(mdp, irl.one_hot_features(2, 2), demos, max_iterations=50)
        >>> result.reward.shape, bool(result.reward[0, 1] > result.reward[0, 0])
        ((2, 2), True)
    """
    if not isinstance(mdp, TabularMDP):
        raise TypeError(f"mdp must be a TabularMDP, got {type(mdp).__name__}")
    if mdp.initial.ndim != 1:
        raise ValueError("mdp is a stacked batch of MDPs; use mce_irl_batch")
    features = _check_features(features)
    phi = state_action_features(mdp, features)  # shape check with a clear message
    n_features = phi.shape[-1]
    kind, target = _target(mdp, demonstrations, n_features, batch_ndim=0)
    settings, controls, l2, max_iterations = _common_arguments(
        optimizer,
        learning_rate,
        max_iterations,
        grad_tol,
        gap_tol,
        l2,
        planner_tol,
        planner_max_iterations,
        phi.dtype,
    )
    theta0 = _theta0(theta0, (), n_features, phi.dtype)
    phi, demo_features = _prepare(mdp, features, target, kind=kind)
    result = _solve(mdp, phi, demo_features, theta0, l2, controls, settings=settings)
    count = int(result.iterations) + 1
    return result._replace(
        gap_history=result.gap_history[:count],
        grad_norm_history=result.grad_norm_history[:count],
    )


def mce_irl_batch(
    mdps: TabularMDP | Sequence[TabularMDP],
    features: Any,
    demonstrations: Any,
    *,
    optimizer: Any = None,
    learning_rate: float = DEFAULT_LEARNING_RATE,
    max_iterations: int = 1000,
    grad_tol: float | None = 1e-4,
    gap_tol: float | None = 1e-3,
    theta0: Any = None,
    l2: float = 0.0,
    planner_tol: float | None = None,
    planner_max_iterations: int = DEFAULT_MAX_ITERATIONS,
) -> MCEIRLResult:
    """Runs :func:`mce_irl` on a batch of problems in one jit-compiled ``vmap``.

    Every input carries a leading batch axis N; each member stops on its own criterion and
    equals the corresponding one-by-one ``mce_irl`` result.

    Args:
        mdps: a stacked ``TabularMDP`` (see ``irl.stack_mdps``) or a sequence of MDPs of one
            size, horizon and layout.
        features: (N, S, F), (N, S, A, F) or (N, S, A, S, F); for shared features use
            ``jnp.broadcast_to(features, (N, *features.shape))``.
        demonstrations: ``Demonstrations`` with (N, M, T) arrays (M trajectories each), or
            (N, S, A) occupancies, or (N, F) feature expectations.
        optimizer, learning_rate, max_iterations, grad_tol, gap_tol, l2, planner_tol,
            planner_max_iterations: as in ``mce_irl`` (shared by all members).
        theta0: (F,) shared or (N, F) initial weights (default zeros).

    Returns:
        ``MCEIRLResult`` whose fields have a leading axis N; the histories are
        (N, max_iterations + 1), NaN after each member's last iteration.

    Raises:
        ValueError: as ``mce_irl``, or inputs whose batch sizes differ.
    """
    if not isinstance(mdps, TabularMDP):
        mdps = stack_mdps(mdps)
    if mdps.initial.ndim != 2:
        raise ValueError(
            "mdps must be stacked with a leading batch axis (irl.stack_mdps); got a single MDP"
        )
    n_batch = mdps.initial.shape[0]
    first = jax.tree.map(lambda leaf: leaf[0], mdps)
    features = _check_features(features)
    if features.ndim < 3 or features.shape[0] != n_batch:
        raise ValueError(
            f"features must have a leading batch axis of size N = {n_batch}, got shape "
            f"{features.shape}"
        )
    phi = state_action_features(first, features[0])
    n_features = phi.shape[-1]
    kind, target = _target(first, demonstrations, n_features, batch_ndim=1)
    leaves = jax.tree.leaves(target)
    if any(leaf.shape[0] != n_batch for leaf in leaves):
        raise ValueError(
            f"demonstrations must have a leading batch axis of size N = {n_batch}, got shapes "
            f"{[leaf.shape for leaf in leaves]}"
        )
    settings, controls, l2, max_iterations = _common_arguments(
        optimizer,
        learning_rate,
        max_iterations,
        grad_tol,
        gap_tol,
        l2,
        planner_tol,
        planner_max_iterations,
        phi.dtype,
    )
    theta0 = _theta0(theta0, (n_batch,), n_features, phi.dtype)
    phi, demo_features = _prepare_batch(mdps, features, target, kind=kind)
    result = _solve_batch(mdps, phi, demo_features, theta0, l2, controls, settings=settings)
    return result._replace(
        gap_history=result.gap_history[:, : max_iterations + 1],
        grad_norm_history=result.grad_norm_history[:, : max_iterations + 1],
    )


@jax.jit
def mce_gradient(
    mdp: TabularMDP,
    features: Any,
    demo_features: Any,
    theta: Any,
    l2: Any = 0.0,
) -> DualEvaluation:
    """One MCE-IRL gradient evaluation: soft value iteration, occupancy and Eq. 12.

    Args:
        mdp: the MDP.
        features: phi(s) (S, F), phi(s, a) (S, A, F) or phi(s, a, s') (S, A, S, F).
        demo_features: (F,) the demonstrations' feature expectation f_D.
        theta: (F,) reward weights.
        l2: L2 regularisation strength.

    Returns:
        ``DualEvaluation(loss, grad, feature_gap, policy, values, state, planner_converged)``; the
        discounted planner uses its default tolerance and cap.
    """
    phi = state_action_features(mdp, features)
    theta = jnp.asarray(theta, phi.dtype)
    zeros = jnp.zeros((mdp.n_states,), phi.dtype)
    evaluation = _evaluate(
        mdp,
        phi,
        jnp.asarray(demo_features, phi.dtype),
        theta,
        jnp.asarray(l2, phi.dtype),
        zeros,
        mdp.initial.astype(phi.dtype),
        jnp.asarray(default_tolerance(phi.dtype), phi.dtype),
        jnp.asarray(DEFAULT_MAX_ITERATIONS, jnp.int32),
    )
    return evaluation._replace(policy=_public_policy(mdp, evaluation.policy))
