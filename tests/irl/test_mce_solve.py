"""Tests for the pure solve (jit / vmap / grad), recompilation and dtype behaviour of irl.mce."""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import irl
from irl.mce import CHUNK_ITERATIONS


def _problem(make_random_mdp, seed, *, horizon=5, discount=1.0, n_states=6):
    """The canonical MDP (tests/irl/conftest.py) with 2 features and its expert's features."""
    mdp = make_random_mdp(seed, n_states, 3, horizon=horizon, discount=discount, absorbing=[0])
    rng = np.random.default_rng(seed)
    features = rng.normal(size=(n_states, 3, 2))
    expert = irl.soft_value_iteration(mdp, features @ np.array([0.8, -0.4])).policy
    occupancy = irl.occupancy_measures(mdp, expert).state_action
    demo_features = np.einsum(
        "sa,saf->f", np.asarray(occupancy), features * (np.arange(n_states) != 0)[:, None, None]
    )
    return mdp, features, demo_features


# --------------------------------------------------------------------------- the pure solve

# The solves that the pure-solve tests differentiate and compare: l2 is an argument, the rest
# is fixed. mce_solve keeps an 8-entry history (a static length, NaN-padded).
SOLVE_OPTIONS = {"l2": 0.05, "grad_tol": 1e-11, "gap_tol": None, "max_iterations": 500}
WEIGHTS = np.array([0.3, -1.0])


@pytest.fixture(scope="module")
def differentiated_solves():
    """(horizon, discount) -> (mdp, features, demo_features, value_and_grad), built once.

    ``value_and_grad(target, l2)`` is one jitted program: ``((objective, result), (d/dtarget,
    d/dl2))`` of ``objective = result.theta . WEIGHTS + result.loss`` for ``result =
    mce_solve(...)``. The solve under jax.grad costs the most of these tests' programs to
    compile, and the same program gives the solution (compared with mce_irl) and, at shifted
    points, the values of the finite differences.
    """
    built = {}

    def get(make_random_mdp, horizon, discount):
        if (horizon, discount) not in built:
            mdp, features, demo_features = _problem(
                make_random_mdp, 82, horizon=horizon, discount=discount
            )

            def objective(target, l2):
                options = {**SOLVE_OPTIONS, "l2": l2}
                result = irl.mce_solve(mdp, features, target, history_size=8, **options)
                return result.theta @ WEIGHTS + result.loss, result

            value_and_grad = jax.jit(jax.value_and_grad(objective, argnums=(0, 1), has_aux=True))
            built[horizon, discount] = (mdp, features, demo_features, value_and_grad)
        return built[horizon, discount]

    return get


@pytest.mark.slow
@pytest.mark.parametrize(("horizon", "discount"), [(5, 1.0), (None, 0.9)])
def test_mce_solve_under_jit_equals_mce_irl(
    float64, make_random_mdp, differentiated_solves, horizon, discount
):
    # mce_solve under jit (inside jax.value_and_grad: its forward pass is the plain solve; a
    # jitted solve alone is in test_mce_solve_vmaps_over_demonstrations and the docstring).
    mdp, features, demo_features, value_and_grad = differentiated_solves(
        make_random_mdp, horizon, discount
    )
    host = irl.mce_irl(mdp, features, demo_features, **SOLVE_OPTIONS)
    (_, pure), _ = value_and_grad(np.asarray(demo_features), SOLVE_OPTIONS["l2"])
    assert bool(pure.converged) and bool(host.converged)
    assert int(pure.iterations) == int(host.iterations)
    assert pure.gap_history.shape == (8,)
    np.testing.assert_allclose(pure.theta, host.theta, atol=1e-9)
    np.testing.assert_allclose(pure.policy, host.policy, atol=1e-9)
    np.testing.assert_allclose(pure.gap_history[:1], host.gap_history[:1], atol=1e-12)


@pytest.mark.slow
def test_mce_solve_vmaps_over_demonstrations(float64, make_random_mdp):
    mdp, features, demo_features = _problem(make_random_mdp, 81)
    targets = np.stack([demo_features, 0.9 * demo_features, 1.1 * demo_features])
    # Under jit, as a caller batches solves: one program instead of the op-by-op dispatch of
    # an eager vmap (a program per primitive); the batching rules are the same.
    batched = jax.jit(jax.vmap(lambda f: irl.mce_solve(mdp, features, f, l2=0.01).theta))(targets)
    for row, target in zip(batched, targets, strict=True):
        one = irl.mce_irl(mdp, features, target, l2=0.01)
        np.testing.assert_allclose(row, one.theta, atol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize(("horizon", "discount"), [(5, 1.0), (None, 0.9)])
def test_grad_of_the_solution_matches_finite_differences(
    float64, make_random_mdp, differentiated_solves, horizon, discount
):
    _, _, demo_features, value_and_grad = differentiated_solves(make_random_mdp, horizon, discount)

    def value(target, l2):
        return value_and_grad(target, l2)[0][0]

    target = np.asarray(demo_features)  # NumPy shifts: no eager jnp programs to compile
    (_, result), (gradient, l2_gradient) = value_and_grad(target, 0.05)
    step = 1e-5
    for k in range(2):
        e = np.zeros(2)
        e[k] = step
        numeric = (value(target + e, 0.05) - value(target - e, 0.05)) / (2 * step)
        assert float(gradient[k]) == pytest.approx(float(numeric), rel=1e-4, abs=1e-6)
    numeric = (value(target, 0.05 + step) - value(target, 0.05 - step)) / (2 * step)
    assert float(l2_gradient) == pytest.approx(float(numeric), rel=1e-4, abs=1e-6)
    # At the optimum the feature gap balances the penalty, so theta* = -(f_theta - f_D) / l2.
    np.testing.assert_allclose(result.feature_gap, -0.05 * result.theta, atol=1e-9)


@pytest.mark.slow
def test_grad_with_respect_to_the_transition_matches_finite_differences(float64, make_random_mdp):
    mdp, features, demo_features = _problem(make_random_mdp, 83)
    direction = np.random.default_rng(83).normal(size=mdp.transition.shape)
    direction -= direction.mean(-1, keepdims=True)  # rows keep summing to 1

    def objective(transition):
        moved = irl.TabularMDP(transition, mdp.initial, horizon=5, absorbing=[0])
        return irl.mce_solve(moved, features, demo_features, l2=0.05, grad_tol=1e-11).theta.sum()

    # One program: the forward-mode derivative, and at the shifted points (in any direction)
    # the objective's value for the finite difference.
    jvp = jax.jit(lambda t, d: jax.jvp(objective, (t,), (d,)))
    transition = np.asarray(mdp.transition)
    _, forward = jvp(transition, direction)
    step = 1e-6
    numeric = (
        jvp(transition + step * direction, direction)[0]
        - jvp(transition - step * direction, direction)[0]
    ) / (2 * step)
    assert float(forward) == pytest.approx(float(numeric), rel=1e-4, abs=1e-6)


# ------------------------------------------------------------------------------ recompilation


def test_warm_calls_that_differ_in_data_caps_tolerances_or_rates_do_not_recompile(
    float64, make_random_mdp, compile_counter
):
    problems = [_problem(make_random_mdp, seed) for seed in (84, 85, 86)]
    calls = [
        {"max_iterations": 7},
        {"max_iterations": 300, "grad_tol": 1e-6},
        {"max_iterations": 2000, "gap_tol": 1e-5, "l2": 0.1},
        {"optimizer": "adam", "learning_rate": 0.01, "max_iterations": 40},
        {"optimizer": "adam", "learning_rate": 0.2, "max_iterations": 700, "grad_tol": None},
    ]
    mdp, features, target = problems[0]
    for options in calls:  # warm up: one compilation per optimiser
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", irl.ConvergenceWarning)
            irl.mce_irl(mdp, features, target, **options)
    with compile_counter as counted:
        for mdp, features, target in problems:
            for options in calls:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", irl.ConvergenceWarning)
                    result = irl.mce_irl(mdp, features, target, **options)
                assert result.gap_history.shape == (int(result.iterations) + 1,)
    assert counted.count == 0


@pytest.mark.slow
@pytest.mark.parametrize("optimizer", ["lbfgs", "adam"])
def test_a_solve_longer_than_one_chunk_compiles_nothing_after_a_short_one(
    float64, make_random_mdp, compile_counter, optimizer
):
    # Each chunk's output state must have its input's signature (no weak-typed scalars from
    # the optimiser's init), or the second chunk of the first long solve compiles again. In
    # float64, as the tests above: their compiled chunks serve here (weak typing is the same
    # in either precision), and a chunk whose output signature differed would still compile.
    mdp, features, target = _problem(make_random_mdp, 87)
    options = {"optimizer": optimizer, "grad_tol": None, "gap_tol": None}
    if optimizer == "adam":
        options["learning_rate"] = 0.01
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", irl.ConvergenceWarning)
        irl.mce_irl(mdp, features, target, max_iterations=5, **options)  # one chunk
        long = CHUNK_ITERATIONS + 20
        with compile_counter as counted:
            result = irl.mce_irl(mdp, features, target, max_iterations=long, **options)
    assert int(result.iterations) == long
    assert counted.count == 0


@pytest.mark.slow
def test_warm_batches_of_the_same_size_do_not_recompile(float64, make_random_mdp, compile_counter):
    def batch(seed):
        items = [_problem(make_random_mdp, seed + i) for i in range(5)]
        return (
            irl.stack_mdps([m for m, _, _ in items]),
            np.stack([f for _, f, _ in items]),
            np.stack([t for _, _, t in items]),
        )

    first, second = batch(90), batch(95)
    irl.mce_irl_batch(*first, group_size=2, round_iterations=4)
    with compile_counter as counted:
        irl.mce_irl_batch(*second, group_size=2, round_iterations=4, max_iterations=50, l2=0.2)
    assert counted.count == 0


# ------------------------------------------------------------------------------------- dtypes


def test_float64_input_with_x64_off_warns_and_computes_in_float32(make_random_transition):
    transition = make_random_transition(np.random.default_rng(0), 4, 2)
    with jax.enable_x64(False):
        with pytest.warns(irl.PrecisionWarning, match=r"float64 input is computed in float32"):
            mdp = irl.TabularMDP(transition, np.full(4, 0.25), horizon=3)
        assert mdp.dtype == jnp.float32
        with warnings.catch_warnings():
            warnings.simplefilter("error", irl.PrecisionWarning)
            # An explicit float32 choice is silent, and so are Python lists.
            quiet = irl.TabularMDP(transition, np.full(4, 0.25), horizon=3, dtype=np.float32)
            irl.TabularMDP(transition.tolist(), [0.25] * 4, horizon=3)
        assert quiet.dtype == jnp.float32
        features = np.random.default_rng(0).normal(size=(4, 2, 2))
        demos = irl.Demonstrations(np.zeros((2, 3), int), np.zeros((2, 3), int))
        with pytest.warns(irl.PrecisionWarning):
            result = irl.mce_irl(quiet, features, demos)
        assert result.theta.dtype == jnp.float32


def test_an_explicit_dtype_is_used_throughout(float64, make_random_mdp):
    mdp, features, demo_features = _problem(make_random_mdp, 87)
    result = irl.mce_irl(mdp, features, demo_features, dtype=np.float32, l2=0.01)
    assert result.theta.dtype == jnp.float32 and result.policy.dtype == jnp.float32
    precise = irl.mce_irl(mdp, features, demo_features, l2=0.01)
    assert precise.theta.dtype == jnp.float64
    np.testing.assert_allclose(result.theta, precise.theta, atol=1e-3)
    with pytest.raises(TypeError, match=r"dtype must be a floating dtype, got int32"):
        irl.mce_irl(mdp, features, demo_features, dtype=np.int32)
