"""EPIC (Gleave et al. 2021) against hand-computed values, its invariances, and a slow
reference that canonicalises by explicit sums over states and actions."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import irl


def slow_epic(reward_a, reward_b, discount, state_dist, action_dist):
    """EPIC by the definition, loop by loop: C(R)(s, a, s') = R(s, a, s') + gamma E R(s', A, S')
    - E R(s, A, S') - gamma E R(S, A, S'), then 1 - rho from the weighted moments."""
    n_states, n_actions = len(state_dist), len(action_dist)

    def mean_from(reward, x):
        return sum(
            action_dist[a] * state_dist[t] * reward[x, a, t]
            for a in range(n_actions)
            for t in range(n_states)
        )

    def canonical(reward):
        overall = sum(state_dist[x] * mean_from(reward, x) for x in range(n_states))
        out = np.zeros_like(reward)
        for s, a, t in itertools.product(range(n_states), range(n_actions), range(n_states)):
            out[s, a, t] = (
                reward[s, a, t]
                + discount * mean_from(reward, t)
                - mean_from(reward, s)
                - discount * overall
            )
        return out

    ca, cb = canonical(reward_a), canonical(reward_b)
    weight = np.einsum("s,a,t->sat", state_dist, action_dist, state_dist)
    mean_a, mean_b = (weight * ca).sum(), (weight * cb).sum()
    cov = (weight * (ca - mean_a) * (cb - mean_b)).sum()
    var_a, var_b = (weight * (ca - mean_a) ** 2).sum(), (weight * (cb - mean_b) ** 2).sum()
    rho = cov / math.sqrt(var_a * var_b)
    return math.sqrt(max(0.0, (1 - rho) / 2))


def random_problem(rng, n_states=5, n_actions=3):
    state_dist = rng.dirichlet(np.ones(n_states))
    action_dist = rng.dirichlet(np.ones(n_actions))
    return (
        rng.normal(size=(n_states, n_actions, n_states)),
        rng.normal(size=(n_states, n_actions, n_states)),
        state_dist,
        action_dist,
    )


def test_a_potential_shaped_positively_rescaled_reward_is_at_distance_zero():
    rng = np.random.default_rng(0)
    for discount in (0.0, 0.5, 0.99, 1.0):
        for shape in ((6,), (6, 4), (6, 4, 6)):
            if shape == (6,) and discount == 0.0:
                continue  # R(s) is itself a shaping when gamma = 0 (the next test)
            reward = rng.normal(size=shape) * 10
            potential = rng.normal(size=6) * 100
            table = irl.epic.transition_reward(reward, 6, 4)
            shaped = 3.7 * table + discount * potential[None, None, :] - potential[:, None, None]
            state_dist = rng.dirichlet(np.ones(6))
            distance = irl.epic_distance(
                reward, shaped, discount=discount, state_dist=state_dist, action_dist=np.ones(4) / 4
            )
            assert distance == pytest.approx(0.0, abs=1e-9), (discount, shape)


def test_the_distance_matches_a_hand_computed_value_on_a_two_state_chain():
    # S = 2, A = 1, gamma = 1, uniform D_S. R_a pays 1 for 0 -> 1, R_b pays 1 for 0 -> 0.
    # By hand: C(R_a) = (-1/4, 1/4, 1/4, -1/4) and C(R_b) = (3/4, -3/4, 1/4, -1/4) over
    # (0,0), (0,1), (1,0), (1,1); both have mean 0, Cov = -1/16, Var_a = 1/16, Var_b = 5/16,
    # so rho = -1/sqrt(5) and the distance is sqrt((1 + 1/sqrt(5)) / 2).
    reward_a = np.array([[[0.0, 1.0]], [[0.0, 0.0]]])
    reward_b = np.array([[[1.0, 0.0]], [[0.0, 0.0]]])
    canonical = irl.canonicalize_reward(reward_a, 1.0)
    assert canonical[:, 0, :].ravel().tolist() == [-0.25, 0.25, 0.25, -0.25]
    assert irl.canonicalize_reward(reward_b, 1.0)[:, 0, :].ravel().tolist() == [
        0.75,
        -0.75,
        0.25,
        -0.25,
    ]
    expected = math.sqrt((1 + 1 / math.sqrt(5)) / 2)
    assert irl.epic_distance(reward_a, reward_b, discount=1.0) == pytest.approx(expected, 1e-12)


def test_a_state_reward_is_a_shaping_without_discount_and_has_no_distance():
    # gamma = 0: R(s) = -Phi(s) for Phi = -R, so every policy is optimal; EPIC is undefined.
    with pytest.raises(ValueError, match=r"the canonical reward_a is constant"):
        irl.epic_distance(np.arange(3.0), np.eye(3, 2), discount=0.0)


def test_undiscounted_canonicalisation_removes_a_shaping_between_the_two_states():
    # Paying 1 for 0 -> 1 or for 1 -> 0 differs by Phi(s') - Phi(s) with Phi = (0, 1).
    reward_a = np.array([[[0.0, 1.0]], [[0.0, 0.0]]])
    reward_b = np.array([[[0.0, 0.0]], [[1.0, 0.0]]])
    assert irl.epic_distance(reward_a, reward_b, discount=1.0) == pytest.approx(0.0, abs=1e-12)


def test_the_distance_matches_the_slow_reference_with_non_uniform_distributions():
    rng = np.random.default_rng(1)
    for discount in (0.0, 0.7, 1.0):
        reward_a, reward_b, state_dist, action_dist = random_problem(rng)
        fast = irl.epic_distance(
            reward_a, reward_b, discount=discount, state_dist=state_dist, action_dist=action_dist
        )
        slow = slow_epic(reward_a, reward_b, discount, state_dist, action_dist)
        assert fast == pytest.approx(slow, abs=1e-12)


def test_the_distance_is_symmetric_in_0_1_and_1_for_a_negated_reward():
    rng = np.random.default_rng(2)
    for _ in range(20):
        reward_a, reward_b, state_dist, action_dist = random_problem(rng, 4, 2)
        kwargs = {"discount": 0.9, "state_dist": state_dist, "action_dist": action_dist}
        forward = irl.epic_distance(reward_a, reward_b, **kwargs)
        assert forward == irl.epic_distance(reward_b, reward_a, **kwargs)
        assert 0.0 <= forward <= 1.0
        assert irl.epic_distance(reward_a, -2 * reward_a, **kwargs) == pytest.approx(1.0, 1e-12)


def test_a_state_action_reward_equals_its_transition_form():
    rng = np.random.default_rng(3)
    state_action = rng.normal(size=(5, 3))
    other = rng.normal(size=(5, 3, 5))
    as_transition = np.repeat(state_action[:, :, None], 5, axis=2)
    assert irl.epic_distance(state_action, other, discount=1.0) == pytest.approx(
        irl.epic_distance(as_transition, other, discount=1.0), abs=1e-14
    )
    state_only = rng.normal(size=5)
    assert irl.epic_distance(state_only, other, discount=0.5) == pytest.approx(
        irl.epic_distance(np.broadcast_to(state_only[:, None], (5, 3)), other, discount=0.5),
        abs=1e-14,
    )


def test_a_coverage_distribution_restricts_where_the_rewards_are_compared():
    # Two rewards that agree on transitions out of state 0 and disagree elsewhere: with all the
    # coverage on state 0's transitions (and D_S on state 0, so no other state enters the
    # canonicalisation) they are at distance 0.
    rng = np.random.default_rng(4)
    reward_a = rng.normal(size=(3, 2, 3))
    reward_b = reward_a.copy()
    reward_b[1:] = rng.normal(size=(2, 2, 3))
    state_dist = np.array([1.0, 0.0, 0.0])
    coverage = np.zeros((3, 2, 3))
    coverage[0, :, 0] = 0.5
    distance = irl.epic_distance(
        reward_a, reward_b, discount=1.0, state_dist=state_dist, coverage=coverage
    )
    assert distance == pytest.approx(0.0, abs=1e-12)
    assert irl.epic_distance(reward_a, reward_b, discount=1.0) > 0.1


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (
            {"reward_b": np.zeros((3, 3))},
            r"reward_b must have shape \(S,\), \(S, A\) or \(S, A, S\)",
        ),
        ({"reward_a": np.ones((3, 2)) * np.nan}, r"reward_a must be finite"),
        ({"discount": 1.5}, r"discount must be in \[0, 1\], got 1.5"),
        ({"state_dist": np.ones(2) / 2}, r"state_dist must have shape \(3,\), got \(2,\)"),
        ({"action_dist": np.array([0.7, 0.7])}, r"action_dist must sum to 1"),
        ({"coverage": np.ones((3, 2, 2))}, r"coverage must have shape \(S, A, S\) = \(3, 2, 3\)"),
        ({"coverage": np.ones((3, 2, 3))}, r"coverage must sum to 1"),
        ({"reward_b": np.ones((3, 2))}, r"the canonical reward_b is constant under the coverage"),
        ({"reward_a": np.float64(2.0)}, r"reward_a must have shape .* got a scalar"),
    ],
)
def test_bad_input_is_refused_naming_the_argument(kwargs, match):
    arguments = {
        "reward_a": np.arange(6.0).reshape(3, 2),
        "reward_b": np.eye(3, 2),
        "discount": 1.0,
    }
    arguments |= kwargs
    reward_a, reward_b = arguments.pop("reward_a"), arguments.pop("reward_b")
    with pytest.raises(ValueError, match=match):
        irl.epic_distance(reward_a, reward_b, **arguments)


def test_a_state_reward_without_a_number_of_actions_is_refused():
    with pytest.raises(ValueError, match=r"reward is a state reward \(S,\): pass action_dist"):
        irl.canonicalize_reward(np.ones(3), 1.0)
    assert irl.canonicalize_reward(np.ones(3), 1.0, n_actions=2).shape == (3, 2, 3)


def test_pearson_distance_refuses_arrays_of_different_shapes():
    with pytest.raises(ValueError, match=r"x, y and weights must have one shape"):
        irl.pearson_distance(np.ones(3), np.ones(4), np.ones(3) / 3)
