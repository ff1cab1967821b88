"""Tests of caresser_gym.learning.evaluation: exact policy evaluation against a dense
Bellman loop and a hand-computed chain, and the Monte-Carlo check."""

from __future__ import annotations

import numpy as np
import pytest

from caresser_gym import baselines
from caresser_gym.learning import evaluation
from caresser_gym.patients.profile import load_profile
from caresser_gym.task.mdp import build_mdp

pytestmark = pytest.mark.usefixtures("float64")


@pytest.fixture(scope="module")
def mdp(float64):
    return build_mdp(load_profile("default"))


def uniform(mdp) -> np.ndarray:
    return np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)


def bellman_optimum(mdp, reward) -> float:
    """An independent reference: H undiscounted optimal backups with a dense loop over s, a."""
    reward = np.array(reward, dtype=np.float64)
    reward[mdp.layout.terminal] = 0.0
    values = np.zeros(mdp.n_states)
    for _ in range(mdp.horizon):
        new = np.empty(mdp.n_states)
        for s in range(mdp.n_states):
            new[s] = max(
                reward[s, a]
                + sum(mdp.transition_matrix[s, a, t] * values[t] for t in range(mdp.n_states))
                for a in range(mdp.n_actions)
            )
        values = new
    return float(values[mdp.layout.initial])


def test_policy_evaluation_matches_a_hand_computed_two_state_chain():
    # State 0: action 0 pays 1 and stays (p = 0.5) or moves to the absorbing state 1;
    # action 1 pays 2 and always moves to 1. State 1 pays nothing.
    transition = np.array(
        [
            [[0.5, 0.5], [0.0, 1.0]],
            [[0.0, 1.0], [0.0, 1.0]],
        ]
    )
    reward = np.array([[1.0, 2.0], [0.0, 0.0]])
    policy = np.array([[0.5, 0.5], [1.0, 0.0]])
    values = evaluation.policy_evaluation(transition, reward, policy, horizon=2)
    # V_1(0) = 0.5 * 1 + 0.5 * 2 = 1.5; V_0(0) = 1.5 + 0.5 * (0.5 * 1.5) = 1.875.
    np.testing.assert_allclose(values[:, 0], [1.875, 1.5, 0.0])
    np.testing.assert_allclose(values[:, 1], 0.0)
    assert values.shape == (3, 2)


def test_policy_evaluation_accepts_a_time_indexed_policy():
    transition = np.array([[[0.5, 0.5], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]])
    reward = np.array([[1.0, 2.0], [0.0, 0.0]])
    # t = 0: action 0; t = 1: action 1 -> 1 + 0.5 * 2 = 2.
    policy = np.array([[[1.0, 0.0], [1.0, 0.0]], [[0.0, 1.0], [1.0, 0.0]]])
    values = evaluation.policy_evaluation(transition, reward, policy, horizon=2)
    assert values[0, 0] == pytest.approx(2.0)


def test_expected_return_of_the_optimal_policy_equals_value_iterations_value(mdp):
    plan = evaluation.optimal_policy(mdp)
    assert plan.policy.shape == (mdp.n_states, mdp.n_actions)
    assert plan.q.shape == (mdp.n_states, mdp.n_actions)
    assert evaluation.expected_return(mdp, plan.policy) == pytest.approx(plan.value, abs=1e-9)
    assert plan.value == pytest.approx(bellman_optimum(mdp, mdp.reward_matrix), abs=1e-9)


def test_optimal_value_agrees_with_irls_value_iteration(mdp):
    import irl
    from caresser_gym.learning.policy import irl_mdp

    result = irl.value_iteration(irl_mdp(mdp), mdp.reward_matrix)
    assert float(np.asarray(result.v)[0, mdp.layout.initial]) == pytest.approx(
        evaluation.optimal_policy(mdp).value, abs=1e-9
    )


def test_no_policy_beats_the_optimal_value(mdp):
    rng = np.random.default_rng(0)
    best = evaluation.optimal_policy(mdp).value
    for _ in range(20):
        policy = rng.dirichlet(np.ones(mdp.n_actions), size=mdp.n_states)
        assert evaluation.expected_return(mdp, policy) <= best + 1e-9


@pytest.mark.parametrize("which", ["uniform", "optimal"])
def test_exact_evaluation_equals_monte_carlo_within_statistical_error(mdp, which):
    policy = uniform(mdp) if which == "uniform" else evaluation.optimal_policy(mdp).policy
    exact = evaluation.expected_return(mdp, policy)
    estimate = evaluation.monte_carlo_return(policy, 40_000, np.random.default_rng(1))
    assert estimate.n_episodes == 40_000
    assert abs(estimate.mean - exact) < 4 * estimate.stderr


def test_exact_evaluation_equals_monte_carlo_under_a_reward_table(mdp):
    reward = baselines.random_linear_reward(mdp, 3)
    policy = np.random.default_rng(2).dirichlet(np.ones(mdp.n_actions), size=mdp.n_states)
    exact = evaluation.expected_return(mdp, policy, reward)
    estimate = evaluation.monte_carlo_return(
        policy, 20_000, np.random.default_rng(3), batch_size=5_000, reward=reward
    )
    assert abs(estimate.mean - exact) < 4 * estimate.stderr


def test_expected_return_ignores_the_terminal_states_reward(mdp):
    reward = np.array(mdp.reward_matrix)
    shifted = reward.copy()
    shifted[mdp.layout.terminal] = 100.0
    policy = uniform(mdp)
    assert evaluation.expected_return(mdp, policy, shifted) == evaluation.expected_return(
        mdp, policy, reward
    )


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda m: evaluation.expected_return(m, np.ones((3, 7)) / 7), r"policy must have shape"),
        (
            lambda m: evaluation.expected_return(m, np.ones((61, 7))),
            r"\(t, s\) = \(0, 0\) sums to 7",
        ),
        (lambda m: evaluation.expected_return(m, -np.ones((61, 7))), r"non-negative"),
        (
            lambda m: evaluation.expected_return(m, np.ones((61, 7)) / 7, np.zeros((61, 6))),
            r"reward must have shape \(S, A\) = \(61, 7\), got \(61, 6\)",
        ),
        (
            lambda m: evaluation.policy_evaluation(
                m.transition_matrix, m.reward_matrix, np.ones((61, 7)) / 7, horizon=0
            ),
            r"horizon must be a positive int, got 0",
        ),
        (
            lambda m: evaluation.monte_carlo_return(
                np.ones((61, 7)) / 7, 0, np.random.default_rng()
            ),
            r"n_episodes must be a positive int, got 0",
        ),
    ],
)
def test_bad_evaluation_inputs_raise_value_errors(mdp, call, match):
    with pytest.raises(ValueError, match=match):
        call(mdp)


def test_monte_carlo_needs_a_generator():
    with pytest.raises(TypeError, match=r"rng must be a numpy\.random\.Generator, got int"):
        evaluation.monte_carlo_return(np.ones((61, 7)) / 7, 10, 0)
