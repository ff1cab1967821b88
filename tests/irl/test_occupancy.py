"""Tests for irl.occupancy: visitation against a forward loop, and the log-partition identity."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import irl

pytestmark = pytest.mark.usefixtures("float64")


def reference_occupancy(transition, initial, policy, discount, n_steps):
    """Forward loop over t, s, a, s': sum_{t < n_steps} gamma^t D_t(s, a), and D_t itself."""
    n_states, n_actions, _ = transition.shape
    state = np.array(initial, dtype=float)
    per_step = np.zeros((n_steps, n_states, n_actions))
    total = np.zeros((n_states, n_actions))
    for t in range(n_steps):
        pi_t = policy[t] if policy.ndim == 3 else policy
        following = np.zeros(n_states)
        for s in range(n_states):
            for a in range(n_actions):
                per_step[t, s, a] = state[s] * pi_t[s, a]
                total[s, a] += discount**t * per_step[t, s, a]
                for s2 in range(n_states):
                    following[s2] += per_step[t, s, a] * transition[s, a, s2]
        state = following
    return total, per_step


def _random_policy(seed, shape):
    return np.random.default_rng(seed).dirichlet(np.ones(shape[-1]), size=shape[:-1])


@pytest.mark.slow
@pytest.mark.parametrize("discount", [1.0, 0.8])
def test_finite_horizon_occupancy_matches_a_forward_loop(make_random_mdp, discount):
    mdp = make_random_mdp(30, discount=discount, n_successors=3, absorbing=[3])
    policy = _random_policy(30, (5, 6, 3))
    want, want_per_step = reference_occupancy(
        np.asarray(mdp.transition), np.asarray(mdp.initial), policy, discount, 5
    )
    for layout in (mdp, mdp.to_sparse()):
        occupancy = irl.occupancy_measures(layout, policy)
        assert occupancy.state.shape == (6,) and occupancy.state_action.shape == (6, 3)
        np.testing.assert_allclose(occupancy.state_action, want, rtol=0, atol=1e-10)
        np.testing.assert_allclose(occupancy.state, want.sum(-1), rtol=0, atol=1e-10)
        per_step = irl.occupancy_measures(layout, policy, per_step=True)
        assert per_step.state.shape == (5, 6) and per_step.state_action.shape == (5, 6, 3)
        np.testing.assert_allclose(per_step.state_action, want_per_step, rtol=0, atol=1e-10)
        np.testing.assert_allclose(per_step.state.sum(-1), 1.0, atol=1e-12)


@pytest.mark.parametrize("method", ["solve", "iterate"])
def test_discounted_occupancy_matches_a_long_forward_loop(make_random_mdp, method):
    mdp = make_random_mdp(31, horizon=None, discount=0.7, n_successors=3, absorbing=[0])
    policy = _random_policy(31, (6, 3))
    steps = int(np.log(1e-17) / np.log(0.7)) + 10
    want, _ = reference_occupancy(
        np.asarray(mdp.transition), np.asarray(mdp.initial), policy, 0.7, steps
    )
    for layout in (mdp, mdp.to_sparse()):
        occupancy, info = irl.occupancy_measures(layout, policy, method=method, with_info=True)
        assert bool(info.converged)
        np.testing.assert_allclose(occupancy.state_action, want, rtol=0, atol=1e-10)


def test_occupancy_sums_to_the_discounted_horizon(make_random_mdp):
    for horizon, discount, total in (
        (5, 1.0, 5.0),
        (5, 0.5, (1 - 0.5**5) / 0.5),
        (None, 0.9, 10.0),
    ):
        mdp = make_random_mdp(32, horizon=horizon, discount=discount, absorbing=[2])
        shape = (6, 3) if horizon is None else (horizon, 6, 3)
        occupancy = irl.occupancy_measures(mdp, _random_policy(32, shape))
        assert float(occupancy.state_action.sum()) == pytest.approx(total, abs=1e-10)


def test_hand_built_two_state_occupancy(two_state_mdp):
    # Leave state 0 with probability p at every step; state 1 is absorbing; H = 2.
    p = 0.25
    policy = np.array([[1 - p, p], [0.5, 0.5]])
    occupancy = irl.occupancy_measures(two_state_mdp, policy)
    # t = 0: in state 0 surely; t = 1: in state 0 with probability 1 - p.
    np.testing.assert_allclose(occupancy.state, [1 + (1 - p), p], atol=1e-15)
    np.testing.assert_allclose(occupancy.state_action[0], [(1 - p) * (2 - p), p * (2 - p)])


def test_a_float32_policy_on_a_float64_mdp_is_promoted(make_random_mdp):
    mdp = make_random_mdp(40)
    policy = _random_policy(40, (5, 6, 3))
    low = irl.occupancy_measures(mdp, policy.astype(np.float32))
    assert low.state_action.dtype == jnp.float64
    np.testing.assert_allclose(
        low.state_action, irl.occupancy_measures(mdp, policy).state_action, atol=1e-6
    )


def test_stationary_policy_is_repeated_over_a_finite_horizon(make_random_mdp):
    mdp = make_random_mdp(33)
    policy = _random_policy(33, (6, 3))
    stationary = irl.occupancy_measures(mdp, policy)
    repeated = irl.occupancy_measures(mdp, np.broadcast_to(policy, (5, 6, 3)))
    np.testing.assert_allclose(stationary.state_action, repeated.state_action, atol=1e-15)


def test_bad_policies_and_options_raise(make_random_mdp):
    finite = make_random_mdp(34, horizon=4)
    discounted = make_random_mdp(34, horizon=None, discount=0.5)
    with pytest.raises(ValueError, match=r"policy must have shape \(H, S, A\) = \(4, 6, 3\) or"):
        irl.occupancy_measures(finite, np.ones((5, 6, 3)) / 3)
    with pytest.raises(ValueError, match=r"policy must have shape \(S, A\) = \(6, 3\) for a disc"):
        irl.occupancy_measures(discounted, np.ones((4, 6, 3)) / 3)
    with pytest.raises(ValueError, match=r"per_step=True needs a finite horizon"):
        irl.occupancy_measures(discounted, np.ones((6, 3)) / 3, per_step=True)
    with pytest.raises(ValueError, match=r"method must be one of"):
        irl.occupancy_measures(discounted, np.ones((6, 3)) / 3, method="magic")


def test_iterated_occupancy_reports_non_convergence(make_random_mdp):
    mdp = make_random_mdp(35, horizon=None, discount=0.95)
    policy = _random_policy(35, (6, 3))
    _, info = irl.occupancy_measures(
        mdp, policy, method="iterate", max_iterations=5, with_info=True
    )
    assert not bool(info.converged) and int(info.iterations) == 5


# --------------------------------------------------------------- d log Z / d r = occupancy


@pytest.mark.slow
@pytest.mark.parametrize(("horizon", "discount"), [(5, 1.0), (5, 0.9), (None, 0.9), (None, 0.6)])
def test_gradient_of_log_partition_is_the_soft_policy_occupancy(make_random_mdp, horizon, discount):
    mdp = make_random_mdp(36, horizon=horizon, discount=discount, n_successors=3, absorbing=[5])
    reward = jnp.asarray(np.random.default_rng(36).normal(size=(6, 3)))
    live = 1.0 - np.asarray(mdp.absorbing, float)[:, None]
    for layout in (mdp, mdp.to_sparse()):
        gradient = jax.grad(irl.log_partition, argnums=1)(layout, reward)
        policy = irl.soft_value_iteration(layout, reward).policy
        occupancy = irl.occupancy_measures(layout, policy)
        np.testing.assert_allclose(gradient, occupancy.state_action * live, rtol=0, atol=1e-8)


@pytest.mark.slow
def test_gradient_identity_holds_for_state_and_transition_rewards(make_random_mdp):
    mdp = make_random_mdp(37, horizon=5)
    rng = np.random.default_rng(37)
    state_reward = jnp.asarray(rng.normal(size=6))
    state_gradient = jax.grad(irl.log_partition, argnums=1)(mdp, state_reward)
    policy = irl.soft_value_iteration(mdp, state_reward).policy
    np.testing.assert_allclose(
        state_gradient, irl.occupancy_measures(mdp, policy).state, atol=1e-10
    )
    transition_reward = jnp.asarray(rng.normal(size=(6, 3, 6)))
    sas_gradient = jax.grad(irl.log_partition, argnums=1)(mdp, transition_reward)
    policy = irl.soft_value_iteration(mdp, transition_reward).policy
    occupancy = irl.occupancy_measures(mdp, policy).state_action
    want = occupancy[..., None] * np.asarray(mdp.transition)
    np.testing.assert_allclose(sas_gradient, want, atol=1e-10)


def test_jit_and_no_jit_give_the_same_occupancy(make_random_mdp):
    for mdp, shape in (
        (make_random_mdp(38), (5, 6, 3)),
        (make_random_mdp(38, horizon=None, discount=0.5), (6, 3)),
    ):
        policy = _random_policy(38, shape)
        jitted = irl.occupancy_measures(mdp, policy)
        with jax.disable_jit():
            eager = irl.occupancy_measures(mdp, policy)
        np.testing.assert_allclose(eager.state_action, jitted.state_action, atol=1e-13)


def test_expected_return_is_occupancy_weighted_reward(make_random_mdp):
    mdp = make_random_mdp(39, absorbing=[1])
    rng = np.random.default_rng(39)
    policy = _random_policy(39, (5, 6, 3))
    reward = rng.normal(size=(6, 3))
    want, _ = reference_occupancy(
        np.asarray(mdp.transition), np.asarray(mdp.initial), policy, 1.0, 5
    )
    masked = reward * (1 - np.asarray(mdp.absorbing))[:, None]
    assert float(irl.expected_return(mdp, policy, reward)) == pytest.approx(
        float((want * masked).sum()), abs=1e-12
    )


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (lambda p: p * 5, r"policy rows must sum to 1 .* worst row \(t=0, s=0\) sums to 5\.0"),
        (lambda p: np.where(np.arange(3) == 1, np.nan, p), r"policy must be finite; got nan"),
        (lambda p: p - 0.5, r"policy must be non-negative; got -0\.\d+"),
    ],
)
def test_policies_that_are_not_distributions_raise(make_random_mdp, change, match):
    mdp = make_random_mdp(41)
    policy = change(np.full((5, 6, 3), 1 / 3))
    with pytest.raises(ValueError, match=match):
        irl.occupancy_measures(mdp, policy)
    with pytest.raises(ValueError, match=match):
        irl.expected_return(mdp, policy, np.zeros((6, 3)))
    # validate=False (or a caller's jit) skips the check.
    irl.occupancy_measures(mdp, np.full((5, 6, 3), 1 / 3) * 5, validate=False)
