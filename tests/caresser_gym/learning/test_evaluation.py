"""Tests of caresser_gym.learning.evaluation: exact policy evaluation against a hand count on a
scripted patient and a dense Bellman loop, the optimum against optimal backups, and the
Monte-Carlo check."""

from __future__ import annotations

import numpy as np
import pytest
from references import SCRIPT, attempt_policy, scripted_outcome_probs, uniform_policy

from caresser_gym import baselines
from caresser_gym.learning import evaluation
from caresser_gym.task.mdp import ExerciseMDP, RewardWeights, StateLayout

pytestmark = pytest.mark.usefixtures("float64")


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


def bellman_return(mdp, policy, reward) -> float:
    """An independent reference: H undiscounted policy backups with a dense loop over s, a;
    ``policy`` is (S, A) or (H, S, A)."""
    reward = np.array(reward, dtype=np.float64)
    reward[mdp.layout.terminal] = 0.0
    policy = np.broadcast_to(policy, (mdp.horizon, mdp.n_states, mdp.n_actions))
    values = np.zeros(mdp.n_states)
    for t in reversed(range(mdp.horizon)):
        new = np.zeros(mdp.n_states)
        for s in range(mdp.n_states):
            for a in range(mdp.n_actions):
                future = sum(
                    mdp.transition_matrix[s, a, u] * values[u] for u in range(mdp.n_states)
                )
                new[s] += policy[t, s, a] * (reward[s, a] + future)
        values = new
    return float(values[mdp.layout.initial])


def test_the_return_of_a_scripted_patient_is_the_hand_count():
    # SCRIPT fixes every move (references.SCRIPTED_MOVES): 12 moves under level = attempt - 1,
    # with L = 4 levels and the default weights: 4 correct (+1), 6 wrong (-0.25), 2 timeouts
    # (-0.5), the therapist places token 0 (-1), and the levels 0,1,2,3,0,1,0,1,0,0,1,2 cost
    # 0.6 * 11 / 3 = 2.2; the return is 4 - 1.5 - 1 - 1 - 2.2 = -1.7.
    layout = StateLayout()
    mdp = ExerciseMDP(
        layout, scripted_outcome_probs(SCRIPT, n_levels=4), RewardWeights().table(layout, 4)
    )
    assert evaluation.policy_return(mdp, attempt_policy(4)) == pytest.approx(-1.7, abs=1e-12)


@pytest.mark.parametrize("time_indexed", [False, True])
def test_policy_return_equals_a_dense_bellman_loop(mdp, time_indexed):
    rng = np.random.default_rng(4)
    shape = (mdp.horizon, mdp.n_states) if time_indexed else (mdp.n_states,)
    policy = rng.dirichlet(np.ones(mdp.n_actions), size=shape)
    reward = rng.normal(size=(mdp.n_states, mdp.n_actions))
    assert evaluation.policy_return(mdp, policy, reward) == pytest.approx(
        bellman_return(mdp, policy, reward), abs=1e-9
    )


def test_policy_return_takes_a_policy_object(mdp):
    from caresser_gym.learning.policy import Policy

    policy = Policy.uniform()
    assert evaluation.policy_return(mdp, policy) == evaluation.policy_return(
        mdp, uniform_policy(mdp)
    )


def test_the_optimal_policy_earns_the_value_of_optimal_bellman_backups(mdp):
    plan = evaluation.optimal_policy(mdp)
    assert plan.policy.shape == (mdp.n_states, mdp.n_actions)
    assert plan.q.shape == (mdp.n_states, mdp.n_actions)
    assert evaluation.policy_return(mdp, plan.policy) == pytest.approx(plan.value, abs=1e-9)
    assert plan.value == pytest.approx(bellman_optimum(mdp, mdp.reward_matrix), abs=1e-9)


def test_no_policy_beats_the_optimal_value(mdp):
    rng = np.random.default_rng(0)
    best = evaluation.optimal_policy(mdp).value
    for _ in range(20):
        policy = rng.dirichlet(np.ones(mdp.n_actions), size=mdp.n_states)
        assert evaluation.policy_return(mdp, policy) <= best + 1e-9


@pytest.mark.parametrize("which", ["uniform", "optimal"])
def test_exact_evaluation_equals_monte_carlo_within_statistical_error(mdp, which):
    policy = uniform_policy(mdp) if which == "uniform" else evaluation.optimal_policy(mdp).policy
    exact = evaluation.policy_return(mdp, policy)
    estimate = evaluation.monte_carlo_return(policy, 40_000, np.random.default_rng(1))
    assert estimate.n_episodes == 40_000
    assert abs(estimate.mean - exact) < 4 * estimate.stderr


def test_exact_evaluation_equals_monte_carlo_under_a_reward_table(mdp):
    reward = baselines.make_task("caresser-default", "random-linear", seed=3).reward
    policy = np.random.default_rng(2).dirichlet(np.ones(mdp.n_actions), size=mdp.n_states)
    exact = evaluation.policy_return(mdp, policy, reward)
    estimate = evaluation.monte_carlo_return(
        policy, 20_000, np.random.default_rng(3), batch_size=5_000, reward=reward
    )
    assert abs(estimate.mean - exact) < 4 * estimate.stderr


def test_policy_return_ignores_the_terminal_states_reward(mdp):
    reward = np.array(mdp.reward_matrix)
    shifted = reward.copy()
    shifted[mdp.layout.terminal] = 100.0
    policy = uniform_policy(mdp)
    assert evaluation.policy_return(mdp, policy, shifted) == evaluation.policy_return(
        mdp, policy, reward
    )


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda m: evaluation.policy_return(m, np.ones((3, 7)) / 7), r"policy must have shape"),
        (
            lambda m: evaluation.policy_return(m, np.ones((61, 7))),
            r"\(t, s\) = \(0, 0\) sums to 7",
        ),
        (lambda m: evaluation.policy_return(m, -np.ones((61, 7))), r"non-negative"),
        (
            lambda m: evaluation.policy_return(m, np.ones((61, 7)) / 7, np.zeros((61, 6))),
            r"reward must have shape \(S, A\) = \(61, 7\), got \(61, 6\)",
        ),
        (
            lambda m: evaluation.policy_return(m, np.ones((19, 61, 7)) / 7),
            r"policy must have shape \(S, A\) = \(61, 7\) or \(H, S, A\) with H >= 20",
        ),
        (
            lambda m: evaluation.policy_return(m, uniform_policy(m), np.full((61, 7), np.nan)),
            r"reward must be finite",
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


def test_expected_attempts_solves_the_chain_of_live_states(mdp):
    # An independent reference: the expected number of moves before absorption,
    # t = (I - Q)^-1 1 over the live states of the chain the policy induces.
    rng = np.random.default_rng(7)
    policy = rng.dirichlet(np.ones(7), size=61)
    chain = np.einsum("sa,sat->st", policy, mdp.transition_matrix)
    live = np.arange(mdp.layout.n_live)
    steps = np.linalg.solve(np.eye(len(live)) - chain[np.ix_(live, live)], np.ones(len(live)))
    value = evaluation.expected_attempts(mdp, policy)
    assert value == pytest.approx(steps[mdp.layout.initial], abs=1e-9)
    assert 5 <= value <= 20


def test_expected_attempts_of_the_scripted_patient_is_the_hand_count():
    # SCRIPT fixes every move whatever the level: 12 moves (references.SCRIPTED_MOVES).
    layout = StateLayout()
    mdp = ExerciseMDP(
        layout, scripted_outcome_probs(SCRIPT, n_levels=4), RewardWeights().table(layout, 4)
    )
    assert evaluation.expected_attempts(mdp, uniform_policy(mdp)) == pytest.approx(12)
