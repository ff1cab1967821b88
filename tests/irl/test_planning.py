"""Tests for irl.planning: soft and hard value iteration against slow obvious loops."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import irl

pytestmark = pytest.mark.usefixtures("float64")

# ------------------------------------------------------------------------ slow references


def _logsumexp(values):
    peak = max(values)
    return peak + math.log(sum(math.exp(v - peak) for v in values))


def _backup(transition, reward, values, discount, aggregate, absorbing=()):
    """One episode-ends Bellman backup written as plain loops over live s, a and live s'.

    Entering an absorbing state ends the episode: it contributes nothing to the expectation,
    and its own value is 0 (its Q row is left at NaN: there is no choice there).
    """
    n_states, n_actions = reward.shape
    live = [s for s in range(n_states) if s not in absorbing]
    q = np.full((n_states, n_actions), np.nan)
    v = np.zeros(n_states)
    for s in live:
        for a in range(n_actions):
            future = sum(transition[s, a, s2] * values[s2] for s2 in live)
            q[s, a] = reward[s, a] + discount * future
        v[s] = aggregate(list(q[s]))
    return q, v


def reference_finite(transition, reward, horizon, discount, aggregate=_logsumexp, absorbing=()):
    """Episode-ends backward induction: Q (H, S, A), V (H + 1, S) with V[H] = 0."""
    n_states, n_actions = reward.shape
    q = np.zeros((horizon, n_states, n_actions))
    v = np.zeros((horizon + 1, n_states))
    for t in reversed(range(horizon)):
        q[t], v[t] = _backup(transition, reward, v[t + 1], discount, aggregate, absorbing)
    return q, v


def reference_discounted(
    transition, reward, discount, aggregate=_logsumexp, sweeps=None, absorbing=()
):
    """Plain episode-ends value iteration from zero, run long enough for float64 convergence."""
    sweeps = sweeps or int(math.log(1e-17) / math.log(discount)) + 50
    v = np.zeros(reward.shape[0])
    for _ in range(sweeps):
        q, v = _backup(transition, reward, v, discount, aggregate, absorbing)
    return q, v


def _absorbing(mdp):
    return tuple(int(s) for s in np.flatnonzero(np.asarray(mdp.absorbing)))


def _live(mdp):
    return np.flatnonzero(~np.asarray(mdp.absorbing))


# ---------------------------------------------------------------------------------- soft VI


@pytest.mark.parametrize("discount", [1.0, 0.85])
@pytest.mark.parametrize("sparse", [False, True])
def test_finite_horizon_soft_value_iteration_matches_a_loop(make_random_mdp, discount, sparse):
    mdp = make_random_mdp(10, horizon=5, discount=discount, n_successors=3, absorbing=[4])
    reward = np.random.default_rng(10).normal(size=(6, 3)) * 3
    layout = mdp.to_sparse() if sparse else mdp
    plan = irl.soft_value_iteration(layout, reward)
    q, v = reference_finite(
        np.asarray(mdp.transition), reward, 5, discount, absorbing=_absorbing(mdp)
    )
    live = _live(mdp)
    assert plan.q.shape == (5, 6, 3) and plan.v.shape == (6, 6) and plan.policy.shape == (5, 6, 3)
    np.testing.assert_allclose(plan.q[:, live], q[:, live], rtol=0, atol=1e-10)
    np.testing.assert_allclose(plan.v, v, rtol=0, atol=1e-10)
    want = np.exp(q - v[:5, :, None])
    np.testing.assert_allclose(plan.policy[:, live], want[:, live], rtol=0, atol=1e-10)
    np.testing.assert_allclose(plan.v[:, 4], 0.0, atol=1e-12)  # the episode is over


@pytest.mark.parametrize("method", ["newton", "value_iteration"])
@pytest.mark.parametrize("sparse", [False, True])
def test_discounted_soft_value_iteration_matches_a_loop(make_random_mdp, sparse, method):
    mdp = make_random_mdp(11, horizon=None, discount=0.9, n_successors=3, absorbing=[2])
    reward = np.random.default_rng(11).normal(size=(6, 3))
    layout = mdp.to_sparse() if sparse else mdp
    plan, info = irl.soft_value_iteration(layout, reward, with_info=True, method=method)
    q, v = reference_discounted(np.asarray(mdp.transition), reward, 0.9, absorbing=(2,))
    live = _live(mdp)
    assert plan.q.shape == (6, 3) and plan.v.shape == (6,) and plan.policy.shape == (6, 3)
    assert bool(info.converged) and float(info.error_bound) < 1e-10
    np.testing.assert_allclose(plan.q[live], q[live], rtol=0, atol=1e-10)
    np.testing.assert_allclose(plan.v, v, rtol=0, atol=1e-10)
    np.testing.assert_allclose(plan.policy[live], np.exp(q - v[:, None])[live], atol=1e-10)


@pytest.mark.slow
def test_newton_needs_a_handful_of_steps_where_value_iteration_needs_thousands(make_random_mdp):
    # 12 states, not the canonical 6: value iteration's sweep count is the point, and on six
    # states it converges in about 220 sweeps.
    mdp = make_random_mdp(21, 12, 3, horizon=None, discount=0.99, absorbing=[0])
    reward = np.random.default_rng(21).normal(size=(12, 3))
    newton, newton_info = irl.soft_value_iteration(mdp, reward, method="newton", with_info=True)
    sweeps, sweeps_info = irl.soft_value_iteration(
        mdp, reward, method="value_iteration", with_info=True
    )
    assert bool(newton_info.converged) and bool(sweeps_info.converged)
    assert int(newton_info.iterations) <= 12 < 300 < int(sweeps_info.iterations)
    np.testing.assert_allclose(newton.v, sweeps.v, atol=1e-8)
    np.testing.assert_allclose(newton.policy, sweeps.policy, atol=1e-10)
    with pytest.raises(ValueError, match=r"method must be one of"):
        irl.soft_value_iteration(mdp, reward, method="magic")


@pytest.mark.parametrize("horizon", [5, None])
def test_random_absorbing_mdps_follow_the_episode_ends_recursion(make_random_mdp, horizon):
    discount = 1.0 if horizon else 0.9
    worst_loop = 0.0
    for seed in range(5):
        rng = np.random.default_rng(100 + seed)
        absorbing = sorted(rng.choice(6, size=2, replace=False).tolist())
        mdp = make_random_mdp(100 + seed, horizon=horizon, discount=discount, absorbing=absorbing)
        reward = rng.normal(size=(6, 3))
        transition = np.asarray(mdp.transition)
        if horizon:
            q, v = reference_finite(transition, reward, horizon, discount, absorbing=absorbing)
            want = np.exp(q - v[:horizon, :, None])[:, _live(mdp)]
            got = irl.soft_value_iteration(mdp, reward).policy[:, _live(mdp)]
            loop = irl.soft_value_iteration(mdp.replace(terminal="loop"), reward).policy
            loop = loop[:, _live(mdp)]
        else:
            q, v = reference_discounted(transition, reward, discount, absorbing=absorbing)
            want = np.exp(q - v[:, None])[_live(mdp)]
            got = irl.soft_value_iteration(mdp, reward).policy[_live(mdp)]
            loop = irl.soft_value_iteration(mdp.replace(terminal="loop"), reward).policy
            loop = loop[_live(mdp)]
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)
        worst_loop = max(worst_loop, float(np.max(np.abs(np.asarray(loop) - want))))
    # The behaviour before irl 0.2 (absorbing states earn entropy) is measurably different.
    assert worst_loop > 0.05


def test_loop_terminal_keeps_the_old_self_loop_semantics(two_state_mdp):
    loop = two_state_mdp.replace(terminal="loop")
    assert loop.terminal == "loop" and "terminal='loop'" in repr(loop)
    plan = irl.soft_value_iteration(loop, np.array([[1.0, 0.0], [5.0, 5.0]]))
    # The absorbing state keeps choosing between two zero-reward actions: V_t = (H - t) log 2.
    np.testing.assert_allclose(plan.v[:, 1], [2 * math.log(2), math.log(2), 0.0], atol=1e-14)
    with pytest.raises(ValueError, match=r"terminal must be one of \('end', 'loop'\)"):
        two_state_mdp.replace(terminal="stay")


def test_policy_rows_sum_to_one_and_the_last_value_is_zero(make_random_mdp):
    mdp = make_random_mdp(12)
    plan = irl.soft_value_iteration(mdp, np.random.default_rng(12).normal(size=(6, 3)))
    np.testing.assert_allclose(plan.policy.sum(-1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(plan.v[-1], 0.0)
    assert bool(jnp.all(plan.policy >= 0))


def test_hand_built_two_state_mdp_has_the_hand_computed_soft_values(two_state_mdp):
    # r(0, stay) = 1, r(0, leave) = 0; state 1 is absorbing (reward forced to 0).
    reward = np.array([[1.0, 0.0], [5.0, 5.0]])
    plan = irl.soft_value_iteration(two_state_mdp, reward)
    e = math.e
    # Entering state 1 ends the episode: its value is 0 at every step (no reward, no entropy).
    # t = 1: Q(0) = [1, 0] -> V = log(e + 1).
    np.testing.assert_allclose(plan.v[1], [math.log(e + 1), 0.0], atol=1e-14)
    # t = 0: Q(0) = [1 + log(e + 1), 0] -> V = log(e (e + 1) + 1).
    np.testing.assert_allclose(plan.q[0, 0], [1 + math.log(e + 1), 0.0], atol=1e-14)
    assert float(plan.v[0, 0]) == pytest.approx(math.log(e * (e + 1) + 1), abs=1e-14)
    assert float(plan.policy[1, 0, 0]) == pytest.approx(e / (e + 1), abs=1e-14)
    np.testing.assert_allclose(plan.policy[:, 1], 0.5, atol=1e-14)


@pytest.mark.parametrize(
    ("reward", "n_rewards"),
    [("state", 6), ("transition", 6 * 3 * 6)],
)
def test_state_and_transition_rewards_reduce_to_their_state_action_form(
    make_random_mdp, reward, n_rewards
):
    mdp = make_random_mdp(13)
    rng = np.random.default_rng(13)
    transition = np.asarray(mdp.transition)
    if reward == "state":
        raw = rng.normal(size=6)
        state_action = np.repeat(raw[:, None], 3, axis=1)
    else:
        raw = rng.normal(size=(6, 3, 6))
        state_action = np.einsum("sax,sax->sa", transition, raw)
    assert raw.size == n_rewards
    for layout in (mdp, mdp.to_sparse()):
        np.testing.assert_allclose(
            irl.soft_value_iteration(layout, raw).q,
            irl.soft_value_iteration(mdp, state_action).q,
            atol=1e-12,
        )


def test_a_reward_of_the_wrong_shape_raises(make_random_mdp):
    mdp = make_random_mdp(14)
    with pytest.raises(
        ValueError,
        match=r"reward must have shape \(S,\), \(S, A\) or \(S, A, S\) "
        r"with S=6, A=3; got \(3, 6\)",
    ):
        irl.soft_value_iteration(mdp, np.zeros((3, 6)))


def test_discounted_non_convergence_is_reported_not_hidden(make_random_mdp):
    mdp = make_random_mdp(15, horizon=None, discount=0.99)
    reward = np.random.default_rng(15).normal(size=(6, 3))
    _, info = irl.soft_value_iteration(mdp, reward, max_iterations=3, with_info=True)
    assert not bool(info.converged) and int(info.iterations) == 3
    assert float(info.error_bound) > 1e-6
    _, info = irl.soft_value_iteration(mdp, reward, with_info=True)
    assert bool(info.converged) and 3 < int(info.iterations) < 100_000


def test_warm_start_needs_fewer_sweeps(make_random_mdp):
    mdp = make_random_mdp(16, horizon=None, discount=0.95)
    reward = np.random.default_rng(16).normal(size=(6, 3))
    plan, cold = irl.soft_value_iteration(mdp, reward, with_info=True)
    warm_plan, warm = irl.soft_value_iteration(mdp, reward, v0=plan.v, with_info=True)
    assert int(warm.iterations) < int(cold.iterations)
    np.testing.assert_allclose(warm_plan.v, plan.v, atol=1e-10)


def test_jit_and_no_jit_give_the_same_plans(make_random_mdp):
    reward = np.random.default_rng(17).normal(size=(6, 3))
    for mdp in (make_random_mdp(17), make_random_mdp(17, horizon=None, discount=0.8)):
        jitted = irl.soft_value_iteration(mdp, reward)
        with jax.disable_jit():
            eager = irl.soft_value_iteration(mdp, reward)
        for got, want in zip(eager, jitted, strict=True):
            np.testing.assert_allclose(got, want, atol=1e-12)


def test_float32_planning_stays_float32_and_close_to_float64(make_random_mdp):
    mdp64 = make_random_mdp(18)
    mdp32 = irl.TabularMDP(
        np.asarray(mdp64.transition, np.float32), np.asarray(mdp64.initial, np.float32), horizon=5
    )
    reward = np.random.default_rng(18).normal(size=(6, 3))
    plan64 = irl.soft_value_iteration(mdp64, reward)
    plan32 = irl.soft_value_iteration(mdp32, reward.astype(np.float32))
    assert plan32.q.dtype == jnp.float32 and plan32.policy.dtype == jnp.float32
    np.testing.assert_allclose(plan32.v, plan64.v, atol=1e-4)
    discounted = mdp32.replace(horizon=None, discount=np.float32(0.9))
    plan, info = irl.soft_value_iteration(discounted, reward.astype(np.float32), with_info=True)
    assert bool(info.converged) and plan.v.dtype == jnp.float32


@pytest.mark.slow
def test_large_rewards_and_long_horizons_stay_finite_and_accurate(make_random_mdp):
    horizon = 10_000
    mdp64 = make_random_mdp(19, horizon=horizon)
    # Rewards of magnitude 1e3 whose differences are O(1), so the policy is far from greedy.
    reward = 1e3 + np.random.default_rng(19).normal(size=(6, 3))
    plan64 = irl.soft_value_iteration(mdp64, reward)
    assert bool(jnp.all(jnp.isfinite(plan64.v))) and bool(jnp.all(jnp.isfinite(plan64.policy)))
    np.testing.assert_allclose(plan64.policy.sum(-1), 1.0, atol=1e-12)
    # The largest value is about horizon * max reward: nothing overflowed.
    assert 0.99e7 < float(jnp.max(jnp.abs(plan64.v))) < 1.01e7
    # Re-centring keeps the float32 policy accurate although V reaches ~1e7.
    mdp32 = irl.TabularMDP(
        np.asarray(mdp64.transition, np.float32),
        np.asarray(mdp64.initial, np.float32),
        horizon=horizon,
    )
    plan32 = irl.soft_value_iteration(mdp32, reward.astype(np.float32))
    np.testing.assert_allclose(plan32.policy, plan64.policy, atol=1e-3)
    # Discounted with gamma close to 1.
    discounted = mdp64.replace(horizon=None, discount=0.999)
    plan, info = irl.soft_value_iteration(discounted, reward, with_info=True)
    assert bool(info.converged) and bool(jnp.all(jnp.isfinite(plan.policy)))


# ---------------------------------------------------------------------------------- hard VI


@pytest.mark.parametrize("horizon", [5, None])
def test_hard_value_iteration_matches_a_loop(make_random_mdp, horizon):
    mdp = make_random_mdp(
        20, horizon=horizon, discount=0.9 if horizon is None else 1.0, absorbing=[1]
    )
    reward = np.random.default_rng(20).normal(size=(6, 3))
    transition = np.asarray(mdp.transition)
    absorbing = _absorbing(mdp)
    if horizon is None:
        q, v = reference_discounted(transition, reward, 0.9, aggregate=max, absorbing=absorbing)
    else:
        q, v = reference_finite(
            transition, reward, horizon, 1.0, aggregate=max, absorbing=absorbing
        )
    live = _live(mdp)
    for layout in (mdp, mdp.to_sparse()):
        plan = irl.value_iteration(layout, reward)
        np.testing.assert_allclose(plan.q[..., live, :], q[..., live, :], rtol=0, atol=1e-10)
        np.testing.assert_allclose(plan.v, v, rtol=0, atol=1e-10)
        greedy = np.eye(3)[np.argmax(np.nan_to_num(q), axis=-1)]
        np.testing.assert_array_equal(plan.policy[..., live, :], greedy[..., live, :])
        boltzmann = irl.value_iteration(layout, reward, temperature=0.5).policy
        expected = np.exp(q / 0.5 - (q / 0.5).max(-1, keepdims=True))
        expected = expected / expected.sum(-1, keepdims=True)
        np.testing.assert_allclose(boltzmann[..., live, :], expected[..., live, :], atol=1e-10)


def test_hand_built_two_state_mdp_has_the_hand_computed_hard_values(two_state_mdp):
    plan = irl.value_iteration(two_state_mdp, np.array([[1.0, 0.0], [0.0, 0.0]]))
    np.testing.assert_allclose(plan.v[:, 0], [2.0, 1.0, 0.0])
    np.testing.assert_array_equal(plan.policy[:, 0], [[1, 0], [1, 0]])
    # Ties go to the lowest action index (the absorbing state's actions are all worth 0).
    np.testing.assert_array_equal(plan.policy[:, 1], [[1, 0], [1, 0]])


# ------------------------------------------------------------------------------- validation


@pytest.mark.parametrize("planner", ["soft", "hard", "log_partition"])
@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (np.nan, r"reward must be finite; got nan at index \(1, 2\)"),
        (np.inf, r"reward must be finite; got inf at index \(1, 2\)"),
        (5e307, r"reward is too large: max \|reward\| = 5e\+307 accumulated over 5 steps"),
    ],
)
def test_non_finite_or_overflowing_rewards_raise(make_random_mdp, planner, bad, match):
    mdp = make_random_mdp(22)
    reward = np.zeros((6, 3))
    reward[1, 2] = bad
    function = {
        "soft": irl.soft_value_iteration,
        "hard": irl.value_iteration,
        "log_partition": irl.log_partition,
    }[planner]
    with pytest.raises(ValueError, match=match):
        function(mdp, reward)


def test_validation_is_skipped_inside_a_callers_jit_and_with_validate_false(make_random_mdp):
    mdp = make_random_mdp(23)
    reward = np.zeros((6, 3))
    reward[0, 0] = np.nan
    traced = jax.jit(lambda r: irl.soft_value_iteration(mdp, r).v)(reward)
    assert bool(jnp.isnan(traced).any())  # the caller asked for no checks: garbage in, out
    assert bool(jnp.isnan(irl.soft_value_iteration(mdp, reward, validate=False).v).any())


@pytest.mark.parametrize("temperature", [0.0, -1.0, np.inf, np.nan])
def test_bad_temperatures_raise(make_random_mdp, temperature):
    mdp = make_random_mdp(24)
    with pytest.raises(ValueError, match=r"temperature must be a finite number > 0 or None"):
        irl.value_iteration(mdp, np.zeros((6, 3)), temperature=temperature)


def test_discounted_values_are_differentiable_in_both_modes(make_random_mdp):
    mdp = make_random_mdp(25, horizon=None, discount=0.95, absorbing=[3])
    # NumPy arrays: the shifted rewards cost no eager jnp programs.
    reward = np.random.default_rng(25).normal(size=(6, 3))
    direction = np.random.default_rng(26).normal(size=(6, 3))

    def value(r):
        return irl.soft_value_iteration(mdp, r).v.sum()

    step = 1e-6
    up, down = float(value(reward + step * direction)), float(value(reward - step * direction))
    numeric = (up - down) / (2 * step)
    _, forward = jax.jvp(value, (reward,), (direction,))
    backward = np.sum(np.asarray(jax.grad(value)(reward)) * direction)
    assert float(forward) == pytest.approx(float(numeric), rel=1e-6)
    assert float(backward) == pytest.approx(float(numeric), rel=1e-6)


# ------------------------------------------------------------------------------ scan unrolling


def test_scans_are_unrolled_whole_over_small_steps_and_in_bounded_blocks_over_bigger_ones():
    from irl.planning import _UNROLL_MAX_ELEMENTS, scan_unroll

    assert scan_unroll(6 * 3, 5) == 5  # the canonical MDP: the whole scan
    assert scan_unroll(28 * 4, 10) == 10  # 1,120 elements in all: still whole
    assert scan_unroll(61 * 7, 20) == _UNROLL_MAX_ELEMENTS // (61 * 7) == 9  # the patient's
    assert scan_unroll(1000, 6) == 4  # blocks that do not divide the horizon
    assert scan_unroll(5000, 6) == 1 and scan_unroll(10, 40) == 1  # big steps, long scans
    assert scan_unroll(0, 0) == 1


def test_a_scan_unrolled_in_blocks_that_do_not_divide_the_horizon_matches_a_loop(
    make_random_mdp,
):
    # 250 states x 4 actions: 4 of the 6 steps at a time, then a remainder of 2
    mdp = make_random_mdp(12, 250, 4, horizon=6, n_successors=3, absorbing=[7])
    reward = np.random.default_rng(12).normal(size=(250, 4))
    plan = irl.soft_value_iteration(mdp, reward)
    q, v = reference_finite(np.asarray(mdp.transition), reward, 6, 1.0, absorbing=(7,))
    live = _live(mdp)
    np.testing.assert_allclose(plan.q[:, live], q[:, live], rtol=0, atol=1e-10)
    np.testing.assert_allclose(plan.v, v, rtol=0, atol=1e-10)
    # the forward pass (occupancy's scan, unrolled the same way) against a plain loop
    d = np.asarray(mdp.initial)
    transition = np.asarray(mdp.transition)
    want = np.zeros((250, 4))
    for t in range(6):
        visits = d[:, None] * np.asarray(plan.policy[t])
        want += visits
        d = np.einsum("sa,sat->t", visits, transition)
        d[7] = 0.0  # the episode ends in the absorbing state
    np.testing.assert_allclose(
        irl.occupancy_measures(mdp, plan.policy).state_action[live], want[live], atol=1e-10
    )
