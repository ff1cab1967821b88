"""Tests for irl.mdp: construction, validation, layouts, pytree behaviour and constructors."""

from __future__ import annotations

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import irl
from irl.mdp import expected_next, next_state_distribution, policy_transition_matrix

pytestmark = pytest.mark.usefixtures("float64")

# --------------------------------------------------------------------------------- construction


def test_dense_mdp_keeps_shapes_dtype_and_static_horizon(make_random_mdp):
    mdp = make_random_mdp(0, 6, 3, horizon=4, discount=0.9)
    assert mdp.transition.shape == (6, 3, 6)
    assert mdp.initial.shape == (6,)
    assert mdp.absorbing.shape == (6,) and mdp.absorbing.dtype == jnp.bool_
    assert mdp.discount.shape == ()
    assert (mdp.n_states, mdp.n_actions, mdp.horizon) == (6, 3, 4)
    assert mdp.dtype == jnp.float64 and not mdp.is_sparse
    assert repr(mdp) == (
        "TabularMDP(n_states=6, n_actions=3, horizon=4, discount=0.9, layout='dense', "
        "n_absorbing=0)"
    )


def test_float32_inputs_stay_float32(make_random_transition):
    transition = make_random_transition(np.random.default_rng(0), 4, 2).astype(np.float32)
    mdp = irl.TabularMDP(transition, np.full(4, 0.25, np.float32), horizon=3)
    assert mdp.dtype == jnp.float32 and mdp.initial.dtype == jnp.float32


def test_absorbing_states_become_self_loops_whatever_their_rows(two_state_mdp):
    transition = np.zeros((3, 2, 3))
    transition[0, :, 1] = 1.0
    transition[1, :, 2] = 1.0
    # Row 2 is left all zero: it is absorbing, so the constructor fills it in.
    mdp = irl.TabularMDP(transition, [1.0, 0.0, 0.0], horizon=3, absorbing=[2])
    np.testing.assert_array_equal(mdp.transition[2], [[0, 0, 1], [0, 0, 1]])
    np.testing.assert_array_equal(mdp.absorbing, [False, False, True])
    mask_mdp = irl.TabularMDP(transition, [1.0, 0.0, 0.0], horizon=3, absorbing=np.eye(3)[2] > 0)
    np.testing.assert_array_equal(mask_mdp.transition, mdp.transition)
    sparse = mdp.to_sparse()
    assert sparse.successors[2, 0, 0] == 2 and sparse.transition[2, 0, 0] == 1.0
    assert two_state_mdp.absorbing.tolist() == [False, True]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (
            {"horizon": None, "discount": 1.0},
            r"horizon=None \(infinite horizon\) requires discount < 1",
        ),
        ({"horizon": 0}, r"horizon must be >= 1 or None, got 0"),
        ({"horizon": 3, "discount": 0.0}, r"discount must be in \(0, 1\], got 0.0"),
        ({"horizon": 3, "discount": 1.5}, r"discount must be in \(0, 1\], got 1.5"),
        ({"horizon": 3, "discount": -0.1}, r"discount must be in \(0, 1\], got -0.1"),
        ({"horizon": 3, "absorbing": [7]}, r"absorbing state indices must be in \[0, 2\), got 7"),
        ({"horizon": 3, "absorbing": [True]}, r"absorbing mask must have shape \(S,\) = \(2,\)"),
    ],
)
def test_bad_horizon_discount_or_absorbing_raise(kwargs, match):
    transition = np.full((2, 1, 2), 0.5)
    with pytest.raises(ValueError, match=match):
        irl.TabularMDP(transition, [0.5, 0.5], **kwargs)


def test_non_integer_horizon_raises_type_error():
    with pytest.raises(TypeError, match=r"horizon must be an int or None, got float 2.5"):
        irl.TabularMDP(np.full((2, 1, 2), 0.5), [0.5, 0.5], horizon=2.5)


def test_rows_that_do_not_sum_to_one_report_the_worst_row():
    transition = np.full((3, 2, 3), 1 / 3)
    transition[1, 0] = [0.5, 0.3, 0.1]  # sums to 0.9
    transition[2, 1] = [0.4, 0.3, 0.3 + 1e-7]  # within tolerance
    with pytest.raises(ValueError, match=r"worst row \(s=1, a=0\) sums to 0\.9"):
        irl.TabularMDP(transition, [1.0, 0.0, 0.0], horizon=2)


def test_negative_probabilities_raise_with_their_position():
    transition = np.full((2, 2, 2), 0.5)
    transition[0, 1] = [1.2, -0.2]
    with pytest.raises(ValueError, match=r"non-negative; got -0\.2.* \(s=0, a=1, s'=1\)"):
        irl.TabularMDP(transition, [1.0, 0.0], horizon=2)


def test_non_finite_probabilities_raise():
    transition = np.full((2, 1, 2), 0.5)
    transition[1, 0, 0] = np.nan
    with pytest.raises(
        ValueError, match=r"transition must be finite; got nan at index \(1, 0, 0\)"
    ):
        irl.TabularMDP(transition, [1.0, 0.0], horizon=2)


@pytest.mark.parametrize(
    ("transition_shape", "initial", "match"),
    [
        (
            (2, 2, 3),
            [1.0, 0.0],
            r"transition must have shape \(S, A, S\) = \(2, 2, 2\), got \(2, 2, 3\)",
        ),
        ((2, 2), [1.0, 0.0], r"transition must have shape \(S, A, S\), got \(2, 2\)"),
        ((2, 2, 2), [1.0, 0.0, 0.0], r"initial must have shape \(S,\) = \(2,\), got \(3,\)"),
    ],
)
def test_shape_mismatches_say_expected_and_got(transition_shape, initial, match):
    transition = np.ones(transition_shape) / transition_shape[-1]
    with pytest.raises(ValueError, match=match):
        irl.TabularMDP(transition, initial, horizon=2)


@pytest.mark.parametrize(
    ("initial", "match"),
    [
        ([0.7, 0.7], r"initial must sum to 1 \(tolerance 1e-06\); got sum 1\.4"),
        ([1.5, -0.5], r"initial must be non-negative; got initial\[1\] = -0\.5"),
    ],
)
def test_initial_must_be_a_distribution(initial, match):
    with pytest.raises(ValueError, match=match):
        irl.TabularMDP(np.full((2, 1, 2), 0.5), initial, horizon=2)


def test_sparse_layout_checks_successor_indices_and_shapes():
    probabilities = np.ones((2, 1, 1))
    with pytest.raises(
        ValueError, match=r"successors must be in \[0, 2\); got 5 at \(s=1, a=0, b=0\)"
    ):
        irl.TabularMDP(probabilities, [1.0, 0.0], horizon=2, successors=[[[0]], [[5]]])
    with pytest.raises(
        ValueError, match=r"successors must have the shape of transition \(2, 1, 1\)"
    ):
        irl.TabularMDP(probabilities, [1.0, 0.0], horizon=2, successors=np.zeros((2, 1, 2), int))
    with pytest.raises(TypeError, match=r"successors must be integer indices"):
        irl.TabularMDP(probabilities, [1.0, 0.0], horizon=2, successors=np.zeros((2, 1, 1)))


def test_validate_false_skips_value_checks_but_not_shapes():
    bad = np.full((2, 1, 2), 0.7)
    mdp = irl.TabularMDP(bad, [1.0, 0.0], horizon=2, validate=False)
    assert float(mdp.transition.sum()) == pytest.approx(2.8)
    with pytest.raises(ValueError, match=r"initial must have shape"):
        irl.TabularMDP(bad, [1.0], horizon=2, validate=False)


def test_replace_validates_the_changed_mdp(make_random_mdp):
    mdp = make_random_mdp(1, horizon=3)
    assert mdp.replace(horizon=7).horizon == 7
    with pytest.raises(ValueError, match=r"requires discount < 1"):
        mdp.replace(horizon=None)


# ------------------------------------------------------------------------------------ layouts


def test_dense_and_sparse_layouts_round_trip_exactly(make_random_mdp):
    mdp = make_random_mdp(2, 8, 3, n_successors=3, absorbing=[5])
    sparse = mdp.to_sparse()
    assert sparse.is_sparse and sparse.transition.shape == (8, 3, 3)
    assert sparse.successors.dtype == jnp.int32
    np.testing.assert_array_equal(sparse.to_dense().transition, mdp.transition)
    padded = mdp.to_sparse(n_successors=5)
    assert padded.transition.shape == (8, 3, 5)
    np.testing.assert_array_equal(padded.to_dense().transition, mdp.transition)
    with pytest.raises(ValueError, match=r"n_successors must be >= 3 .* got 2"):
        mdp.to_sparse(n_successors=2)


def test_layout_operators_match_a_loop_for_dense_and_sparse(make_random_mdp):
    mdp = make_random_mdp(3, 7, 2, n_successors=3, absorbing=[0])
    rng = np.random.default_rng(3)
    values = rng.normal(size=7)
    measure = rng.random((7, 2))
    policy = rng.dirichlet(np.ones(2), size=7)
    transition = np.asarray(mdp.transition)
    expected = np.zeros((7, 2))
    pushed = np.zeros(7)
    matrix = np.zeros((7, 7))
    for s in range(7):
        for a in range(2):
            for s2 in range(7):
                expected[s, a] += transition[s, a, s2] * values[s2]
                pushed[s2] += measure[s, a] * transition[s, a, s2]
                matrix[s, s2] += policy[s, a] * transition[s, a, s2]

    @jax.jit
    def operators(layout):
        return (
            expected_next(layout, jnp.asarray(values)),
            next_state_distribution(layout, jnp.asarray(measure)),
            policy_transition_matrix(layout, jnp.asarray(policy)),
        )

    for layout in (mdp, mdp.to_sparse(), mdp.to_sparse(n_successors=7)):
        for got, want in zip(operators(layout), (expected, pushed, matrix), strict=True):
            np.testing.assert_allclose(got, want, atol=1e-14)


def test_wide_sparse_rows_use_the_reduction_path(make_random_mdp):
    mdp = make_random_mdp(4, 20, 2)  # dense Dirichlet rows: 20 successors > 16 unrolled slots
    sparse = mdp.to_sparse()
    assert sparse.n_successors == 20
    values = jnp.linspace(-1.0, 1.0, 20)
    np.testing.assert_allclose(
        expected_next(sparse, values), expected_next(mdp, values), atol=1e-14
    )
    measure = jnp.ones((20, 2))
    np.testing.assert_allclose(
        next_state_distribution(sparse, measure), next_state_distribution(mdp, measure), atol=1e-13
    )


# ------------------------------------------------------------------------------------- pytrees


def test_mdp_is_a_pytree_with_horizon_as_static_metadata(make_random_mdp):
    mdp = make_random_mdp(5, horizon=3)
    leaves, treedef = jax.tree.flatten(mdp)
    assert len(leaves) == 4  # transition, initial, discount, absorbing (successors is None)
    rebuilt = jax.tree.unflatten(treedef, leaves)
    assert isinstance(rebuilt, irl.TabularMDP) and rebuilt.horizon == 3
    doubled = jax.tree.map(lambda x: x, mdp)
    np.testing.assert_array_equal(doubled.transition, mdp.transition)
    sparse_leaves = jax.tree.leaves(mdp.to_sparse())
    assert len(sparse_leaves) == 5

    @jax.jit
    def horizon_plus_trace(m):
        return m.horizon + jnp.trace(m.transition[:, 0, :])

    assert float(horizon_plus_trace(mdp)) == pytest.approx(3 + np.trace(mdp.transition[:, 0, :]))


def test_construction_inside_jit_skips_value_checks_only(make_random_transition):
    transition = jnp.asarray(make_random_transition(np.random.default_rng(0), 3, 2))

    @jax.jit
    def build_and_sum(t, d):
        mdp = irl.TabularMDP(t, jnp.ones(3) / 3, horizon=2, discount=d, absorbing=[0])
        return mdp.transition.sum()

    assert float(build_and_sum(transition, 0.5)) == pytest.approx(6.0)


def test_stack_mdps_adds_a_leading_axis_and_rejects_mixed_mdps(make_random_mdp):
    mdps = [make_random_mdp(seed, horizon=3) for seed in range(4)]
    stacked = irl.stack_mdps(mdps)
    assert stacked.transition.shape == (4, 6, 3, 6)
    assert stacked.initial.shape == (4, 6) and stacked.discount.shape == (4,)
    assert stacked.n_states == 6 and stacked.horizon == 3
    with pytest.raises(ValueError, match=r"mdps must share horizon: .* mdps\[1\]\.horizon = 4"):
        irl.stack_mdps([mdps[0], make_random_mdp(9, horizon=4)])
    with pytest.raises(ValueError, match=r"mdps must share the transition shape"):
        irl.stack_mdps([mdps[0], make_random_mdp(9, 5, 3, horizon=3)])
    with pytest.raises(ValueError, match=r"non-empty sequence"):
        irl.stack_mdps([])


# -------------------------------------------------------------------------------- constructors


def _toy_text_reference(env):
    """Dense arrays read straight from a toy-text model (the obvious loop)."""
    model = env.unwrapped.P
    n_states, n_actions = len(model), len(model[0])
    transition = np.zeros((n_states, n_actions, n_states))
    reward = np.zeros((n_states, n_actions))
    for s in range(n_states):
        for a in range(n_actions):
            for prob, next_state, rew, _ in model[s][a]:
                transition[s, a, next_state] += prob
                reward[s, a] += prob * rew
    return transition, reward


def test_frozen_lake_terminal_states_are_absorbing_and_rows_sum_to_one():
    env = gym.make("FrozenLake-v1")
    mdp, reward = irl.TabularMDP.from_toy_text(env, horizon=100, return_reward=True)
    reward = np.asarray(reward)
    transition, raw_reward = _toy_text_reference(env)
    holes_and_goal = [5, 7, 11, 12, 15]
    assert np.flatnonzero(mdp.absorbing).tolist() == holes_and_goal
    np.testing.assert_allclose(np.asarray(mdp.transition).sum(-1), 1.0, atol=1e-12)
    live = np.setdiff1d(np.arange(16), holes_and_goal)
    np.testing.assert_allclose(mdp.transition[live], transition[live], atol=1e-12)
    np.testing.assert_allclose(reward[live], raw_reward[live], atol=1e-12)
    np.testing.assert_array_equal(reward[holes_and_goal], 0.0)
    np.testing.assert_array_equal(mdp.initial, np.eye(16)[0])
    # From state 14 moving RIGHT (2) on the slippery lake reaches the goal with p = 1/3.
    assert float(reward[14, 2]) == pytest.approx(1 / 3)


def test_frozen_lake_value_iteration_gives_the_known_optimum():
    env = gym.make("FrozenLake-v1")
    discounted, reward = irl.TabularMDP.from_toy_text(
        env, horizon=None, discount=0.99, return_reward=True
    )
    plan = irl.value_iteration(discounted, reward)
    # The well-known optimum of slippery 4x4 FrozenLake with gamma = 0.99.
    assert float(plan.v[0]) == pytest.approx(0.5420, abs=1e-4)
    known_policy = np.array([[0, 3, 3, 3], [0, 0, 0, 0], [3, 1, 0, 0], [0, 2, 1, 0]]).ravel()
    live = np.flatnonzero(~np.asarray(discounted.absorbing))
    np.testing.assert_array_equal(np.argmax(plan.policy, -1)[live], known_policy[live])
    # Undiscounted, long horizon: the best success probability is 14/17.
    long_run = irl.TabularMDP.from_toy_text(env, horizon=2000)
    assert float(irl.value_iteration(long_run, reward).v[0, 0]) == pytest.approx(14 / 17, abs=1e-9)
    # The deterministic lake needs exactly 6 moves from start to goal.
    lake = gym.make("FrozenLake-v1", is_slippery=False)
    for horizon, success in ((5, 0.0), (6, 1.0)):
        mdp, lake_reward = irl.TabularMDP.from_toy_text(lake, horizon=horizon, return_reward=True)
        assert float(irl.value_iteration(mdp, lake_reward).v[0, 0]) == pytest.approx(success)


@pytest.mark.slow
def test_cliff_walking_goal_is_absorbing_and_the_cliff_sends_back_to_start():
    env = gym.make("CliffWalking-v1")
    mdp, reward = irl.TabularMDP.from_toy_text(env, horizon=20, return_reward=True)
    assert (mdp.n_states, mdp.n_actions) == (48, 4)
    assert np.flatnonzero(mdp.absorbing).tolist() == [47]
    np.testing.assert_allclose(np.asarray(mdp.transition).sum(-1), 1.0, atol=1e-12)
    # From the start (36) moving RIGHT (1) falls into the cliff: back to 36 with reward -100.
    assert float(mdp.transition[36, 1, 36]) == 1.0 and float(reward[36, 1]) == -100.0
    assert float(mdp.transition[35, 2, 47]) == 1.0 and float(reward[35, 2]) == -1.0
    # The shortest safe path (up, 11 x right, down) takes 13 steps of reward -1.
    plan = irl.value_iteration(mdp, reward)
    assert float(plan.v[0, 36]) == pytest.approx(-13.0)
    assert float(irl.expected_return(mdp, plan.policy, reward)) == pytest.approx(-13.0)


def test_toy_text_terminal_flags_must_be_consistent():
    class Env:
        P = {  # noqa: RUF012
            0: {0: [(0.5, 1, 0.0, True), (0.5, 2, 0.0, False)]},
            1: {0: [(1.0, 1, 0.0, True)]},
            2: {0: [(1.0, 1, 0.0, False)]},
        }
        initial_state_distrib = np.array([1.0, 0.0, 0.0])

    with pytest.raises(ValueError, match=r"state 1 is entered with terminated=True elsewhere"):
        irl.TabularMDP.from_toy_text(Env(), horizon=3)
    with pytest.raises(TypeError, match=r"toy-text model"):
        irl.TabularMDP.from_toy_text(object(), horizon=3)


def test_from_env_reads_seals_style_attributes(make_random_transition):
    transition = make_random_transition(np.random.default_rng(0), 5, 2)

    class SealsLike:
        transition_matrix = transition
        initial_state_dist = np.full(5, 0.2)
        horizon = 7
        reward_matrix = np.arange(5.0)

        @property
        def unwrapped(self):
            return self

    mdp, reward = irl.TabularMDP.from_env(SealsLike(), return_reward=True)
    assert mdp.horizon == 7 and not bool(mdp.absorbing.any())
    np.testing.assert_array_equal(mdp.transition, transition)
    np.testing.assert_array_equal(reward, np.arange(5.0))
    assert irl.TabularMDP.from_env(SealsLike(), horizon=None, discount=0.5).horizon is None

    class ProjectStyle:
        transition = np.full((2, 1, 2), 0.5)
        initial = np.array([1.0, 0.0])
        absorbing = np.array([False, True])

    project = irl.TabularMDP.from_env(ProjectStyle(), horizon=3)
    assert project.absorbing.tolist() == [False, True]
    with pytest.raises(TypeError, match=r"env must expose one of the attributes transition_matrix"):
        irl.TabularMDP.from_env(object(), horizon=3)


def test_from_episodes_counts_transitions_and_adds_the_prior():
    states = np.array([[0, 1, 1], [0, 0, 9]])
    actions = np.array([[0, 1, 1], [0, 0, 9]])
    next_states = np.array([[1, 1, 0], [0, 1, 9]])
    mask = np.array([[True, True, True], [True, True, False]])  # last step is padding
    mdp = irl.TabularMDP.from_episodes(
        states, actions, next_states, mask, n_states=2, n_actions=2, prior=1.0, horizon=3
    )
    # (0, 0) goes to 0 once and to 1 twice: (1 + 1, 2 + 1) / (3 + 2).
    np.testing.assert_allclose(mdp.transition[0, 0], [2 / 5, 3 / 5])
    # (1, 1) goes to 1 once and to 0 once: (1 + 1, 1 + 1) / (2 + 2).
    np.testing.assert_allclose(mdp.transition[1, 1], [0.5, 0.5])
    # (0, 1) and (1, 0) were never seen: the prior alone makes them uniform.
    np.testing.assert_allclose(mdp.transition[0, 1], [0.5, 0.5])
    np.testing.assert_allclose(mdp.initial, [1.0, 0.0])
    default = irl.TabularMDP.from_episodes(
        states, actions, next_states, mask, n_states=2, n_actions=2, horizon=3
    )
    # The default prior puts 1/S = 0.5 pseudo-counts in each cell.
    np.testing.assert_allclose(default.transition[0, 0], [1.5 / 4, 2.5 / 4])


def test_from_episodes_rejects_bad_indices_and_empty_rows():
    states = np.array([[0, 1]])
    with pytest.raises(ValueError, match=r"next_states\[0, 1\] = 2 is out of range \[0, 2\)"):
        irl.TabularMDP.from_episodes(
            states, states, np.array([[1, 2]]), n_states=2, n_actions=2, horizon=2
        )
    zero_prior = np.ones((2, 2, 2))
    zero_prior[1, 1] = 0.0  # (1, 1) is never seen either
    with pytest.raises(ValueError, match=r"row \(s=1, a=1\) has no data and no prior mass"):
        irl.TabularMDP.from_episodes(
            states,
            np.zeros_like(states),
            states,
            n_states=2,
            n_actions=2,
            prior=zero_prior,
            horizon=2,
        )
    with pytest.raises(ValueError, match=r"prior must be non-negative"):
        irl.TabularMDP.from_episodes(
            states, states, states, n_states=2, n_actions=2, prior=-1.0, horizon=2
        )
    with pytest.raises(ValueError, match=r"states must have shape \(N, T\), got \(2,\)"):
        irl.TabularMDP.from_episodes(
            states[0], states[0], states[0], n_states=2, n_actions=2, horizon=2
        )
    with pytest.raises(ValueError, match=r"actions must have the shape of states \(1, 2\)"):
        irl.TabularMDP.from_episodes(
            states, np.zeros((1, 3), int), states, n_states=2, n_actions=2, horizon=2
        )


def test_from_env_reads_toy_text_models_and_picks_the_layout():
    lake = irl.TabularMDP.from_env(gym.make("FrozenLake-v1"), horizon=10, layout="auto")
    direct = irl.TabularMDP.from_toy_text(gym.make("FrozenLake-v1"), horizon=10)
    assert not lake.is_sparse  # 16 states with up to 3 successors: dense is cheaper
    np.testing.assert_array_equal(lake.transition, direct.transition)
    np.testing.assert_array_equal(lake.absorbing, direct.absorbing)
    cliff, reward = irl.TabularMDP.from_env(
        gym.make("CliffWalking-v1"), horizon=20, return_reward=True, layout="auto"
    )
    assert cliff.is_sparse and cliff.n_successors == 1  # deterministic moves
    np.testing.assert_array_equal(
        cliff.to_dense().transition,
        irl.TabularMDP.from_toy_text(gym.make("CliffWalking-v1"), horizon=20).transition,
    )
    assert float(irl.value_iteration(cliff, reward).v[0, 36]) == pytest.approx(-13.0)
    dense = irl.TabularMDP.from_env(gym.make("CliffWalking-v1"), horizon=20)
    assert not dense.is_sparse
    with pytest.raises(ValueError, match=r"layout must be 'auto', 'dense' or 'sparse'"):
        irl.TabularMDP.from_env(gym.make("CliffWalking-v1"), horizon=20, layout="csr")


def test_both_initial_distribution_names_are_read(make_random_transition):
    transition = make_random_transition(np.random.default_rng(1), 3, 2)

    class GymnasiumNames:
        transition_matrix = transition
        initial_state_distrib = np.array([0.2, 0.3, 0.5])

    class SealsToyText:
        P = {s: {a: [(1.0, (s + a) % 3, 0.0, False)] for a in range(2)} for s in range(3)}  # noqa: RUF012
        initial_state_dist = np.array([1.0, 0.0, 0.0])

    np.testing.assert_array_equal(
        irl.TabularMDP.from_env(GymnasiumNames(), horizon=2).initial, [0.2, 0.3, 0.5]
    )
    np.testing.assert_array_equal(
        irl.TabularMDP.from_toy_text(SealsToyText(), horizon=2).initial, [1.0, 0.0, 0.0]
    )


def test_toy_text_horizon_defaults_to_the_registered_time_limit():
    # FrozenLake-v1 is registered with max_episode_steps=100: with no horizon given, the MDP is
    # the finite-horizon one of the env's own episodes (before, discount 1 with no horizon was
    # refused as an infinite undiscounted problem).
    for build in (irl.TabularMDP.from_env, irl.TabularMDP.from_toy_text):
        assert build(gym.make("FrozenLake-v1")).horizon == 100
        assert build(gym.make("FrozenLake-v1", max_episode_steps=7)).horizon == 7
        assert build(gym.make("FrozenLake-v1"), horizon=5).horizon == 5
        discounted = build(gym.make("FrozenLake-v1"), horizon=None, discount=0.9)
        assert discounted.horizon is None  # an explicit None is still the discounted problem
    with pytest.raises(ValueError, match=r"horizon=None \(infinite horizon\) requires discount"):
        irl.TabularMDP.from_toy_text(gym.make("FrozenLake-v1").unwrapped)  # no time limit


def test_an_env_horizon_attribute_wins_over_its_time_limit():
    class WithHorizon:
        P = {s: {0: [(1.0, s, 0.0, False)]} for s in range(2)}  # noqa: RUF012
        initial_state_dist = np.array([1.0, 0.0])
        horizon = 4

    wrapped = gym.wrappers.TimeLimit(gym.make("FrozenLake-v1").unwrapped, max_episode_steps=9)
    wrapped.unwrapped.horizon = 3  # as Caresser-v0 states its own
    assert irl.TabularMDP.from_toy_text(WithHorizon()).horizon == 4
    assert irl.TabularMDP.from_toy_text(wrapped).horizon == 3
    assert irl.TabularMDP.from_env(wrapped).horizon == 3


def test_an_mdp_from_host_arrays_compiles_nothing_and_is_the_one_built_under_jit(caplog):
    # Host arrays are turned into the MDP on the host (each eager jnp operation would compile
    # a program for the new shapes); traced ones by jnp, whose MDP must be the same.
    rng = np.random.default_rng(21)
    transition = rng.dirichlet(np.ones(9), size=(9, 2))
    transition[transition < 0.08] = 0.0
    transition /= transition.sum(-1, keepdims=True)
    initial = rng.dirichlet(np.ones(9))
    with caplog.at_level("WARNING"), jax.log_compiles():
        dense = irl.TabularMDP(transition, initial, horizon=4, absorbing=[2, 5])
        sparse = dense.to_sparse()
        rebuilt = irl.TabularMDP(
            np.asarray(sparse.transition),
            initial,
            horizon=4,
            absorbing=np.isin(np.arange(9), [2, 5]),
            successors=np.asarray(sparse.successors),
        )
    assert not [r.message for r in caplog.records if "Compiling" in r.message]

    @jax.jit
    def traced(transition, probabilities, successors):
        return (
            irl.TabularMDP(transition, initial, horizon=4, absorbing=[2, 5]),
            irl.TabularMDP(
                probabilities, initial, horizon=4, absorbing=[2, 5], successors=successors
            ),
        )

    want_dense, want_sparse = traced(
        jnp.asarray(transition), np.asarray(sparse.transition), np.asarray(sparse.successors)
    )
    for got, want in ((dense, want_dense), (rebuilt, want_sparse)):
        np.testing.assert_array_equal(got.transition, want.transition)
        np.testing.assert_array_equal(got.absorbing, want.absorbing)
        assert got.transition.dtype == want.transition.dtype
    np.testing.assert_array_equal(rebuilt.successors, want_sparse.successors)
    assert rebuilt.successors.dtype == want_sparse.successors.dtype == jnp.int32
    np.testing.assert_array_equal(dense.transition[2, :, 2], 1.0)  # the self-loops
