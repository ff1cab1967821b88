"""Tests for irl.demonstrations: validation, empirical occupancy, feature expectation, sampling."""

from __future__ import annotations

import numpy as np
import pytest

import irl

pytestmark = pytest.mark.usefixtures("float64")


def _demos(states, actions, **kwargs):
    return irl.Demonstrations(np.asarray(states), np.asarray(actions), **kwargs)


def test_masked_steps_may_hold_any_index_and_are_ignored(make_random_mdp):
    mdp = make_random_mdp(50, horizon=4)
    demos = _demos([[0, 1, -1, -1]], [[2, 0, 99, -1]], mask=np.array([[1, 1, 0, 0]], bool))
    checked = irl.check_demonstrations(mdp, demos)
    np.testing.assert_array_equal(checked.states, [[0, 1, 0, 0]])
    np.testing.assert_array_equal(checked.mask, [[True, True, False, False]])
    by_lengths = irl.check_demonstrations(
        mdp, _demos([[0, 1, -1, -1]], [[2, 0, 9, 9]], lengths=[2])
    )
    np.testing.assert_array_equal(by_lengths.mask, checked.mask)
    as_tuple = irl.check_demonstrations(mdp, ([[0, 1, 7, 7]], [[2, 0, 7, 7]], [[1, 1, 0, 0]]))
    np.testing.assert_array_equal(as_tuple.mask, checked.mask)


@pytest.mark.parametrize(
    ("demos", "match"),
    [
        (
            _demos([[0, 6]], [[0, 0]]),
            r"demonstrations\.states\[0, 1\] = 6 is out of range \[0, 6\)",
        ),
        (_demos([[0, -1], [0, 0]], [[0, 0], [0, 0]]), r"states\[0, 1\] = -1 is out of range"),
        (
            _demos([[0, 1]], [[0, 3]]),
            r"demonstrations\.actions\[0, 1\] = 3 is out of range \[0, 3\)",
        ),
        (
            _demos([[0, 1]], [[0, 1, 2]]),
            r"actions must have the shape of states \(1, 2\), got \(1, 3\)",
        ),
        (_demos([0, 1], [0, 1]), r"demonstrations\.states must have shape \(N, T\), got \(2,\)"),
        (
            _demos([[0, 1]], [[0, 1]], mask=np.ones((1, 3), bool)),
            r"mask must have the shape of states",
        ),
        (_demos([[0, 1]], [[0, 1]], lengths=[3]), r"lengths\[0\] = 3 is out of range \[0, 2\]"),
        (
            _demos([[0, 1]], [[0, 1]], mask=np.ones((1, 2), bool), lengths=[1]),
            r"at most one of mask and lengths",
        ),
        (
            _demos(np.zeros((1, 6), int), np.zeros((1, 6), int)),
            r"real step at t = 5 .* beyond the horizon H = 5",
        ),
    ],
)
def test_bad_demonstrations_raise_clear_errors(make_random_mdp, demos, match):
    mdp = make_random_mdp(51, horizon=5)
    with pytest.raises(ValueError, match=match):
        irl.check_demonstrations(mdp, demos)


def test_wrong_kinds_of_demonstrations_raise_type_errors(make_random_mdp):
    mdp = make_random_mdp(52, horizon=5)
    with pytest.raises(TypeError, match=r"demonstrations\.states must hold integers"):
        irl.check_demonstrations(mdp, _demos([[0.5, 1.0]], [[0, 1]]))
    with pytest.raises(TypeError, match=r"demonstrations must be a Demonstrations"):
        irl.check_demonstrations(mdp, "trajectories")


def test_empirical_occupancy_and_features_follow_eq_5(make_random_mdp):
    mdp = make_random_mdp(53, horizon=4, discount=0.5, absorbing=[5])
    states = np.array([[0, 1, 5, 5], [2, 2, 3, 4]])
    actions = np.array([[1, 2, 0, 0], [0, 0, 1, 2]])
    mask = np.array([[1, 1, 1, 0], [1, 1, 1, 1]], bool)  # step (0, 2) sits in absorbing 5
    demos = irl.check_demonstrations(mdp, _demos(states, actions, mask=mask))
    want = np.zeros((6, 3))
    for n in range(2):
        for t in range(4):
            if mask[n, t]:
                want[states[n, t], actions[n, t]] += 0.5**t / 2
    np.testing.assert_allclose(irl.demonstration_occupancy(mdp, demos), want, atol=1e-15)
    features = np.random.default_rng(53).normal(size=(6, 3, 2))
    live = features * (np.arange(6) != 5)[:, None, None]
    np.testing.assert_allclose(
        irl.demonstration_feature_expectation(mdp, features, demos),
        np.einsum("sa,saf->f", want, live),
        atol=1e-14,
    )


def test_sampled_demonstrations_match_the_exact_occupancy(make_random_mdp):
    mdp = make_random_mdp(54, horizon=5, absorbing=[4])
    rng = np.random.default_rng(54)
    policy = rng.dirichlet(np.ones(3), size=(5, 6))
    policy[:, :, 2] = 0.0  # action 2 is never taken
    policy /= policy.sum(-1, keepdims=True)
    demos = irl.sample_demonstrations(mdp, policy, 20_000, np.random.default_rng(0))
    assert demos.states.shape == (20_000, 5) and demos.mask.dtype == np.bool_
    assert not (demos.actions[demos.mask] == 2).any()
    np.testing.assert_array_equal(demos.mask, demos.states != 4)
    empirical = irl.demonstration_occupancy(mdp, irl.check_demonstrations(mdp, demos))
    exact = irl.occupancy_measures(mdp, policy).state_action * (np.arange(6) != 4)[:, None]
    np.testing.assert_allclose(empirical, exact, atol=0.03)
    again = irl.sample_demonstrations(mdp, policy, 20_000, np.random.default_rng(0))
    np.testing.assert_array_equal(again.states, demos.states)
    sparse = irl.sample_demonstrations(mdp.to_sparse(), policy, 20_000, np.random.default_rng(1))
    sparse_empirical = irl.demonstration_occupancy(mdp, irl.check_demonstrations(mdp, sparse))
    np.testing.assert_allclose(sparse_empirical, exact, atol=0.03)


def test_sampling_checks_its_arguments(make_random_mdp):
    mdp = make_random_mdp(55, horizon=None, discount=0.9)
    policy = np.full((6, 3), 1 / 3)
    with pytest.raises(TypeError, match=r"rng must be a numpy\.random\.Generator"):
        irl.sample_demonstrations(mdp, policy, 3, 0)
    with pytest.raises(ValueError, match=r"length must be given for a discounted MDP"):
        irl.sample_demonstrations(mdp, policy, 3, np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"policy rows must be finite, non-negative and sum to 1"):
        irl.sample_demonstrations(mdp, policy * 2, 3, np.random.default_rng(0), length=4)
    short = irl.sample_demonstrations(mdp, policy, 3, np.random.default_rng(0), length=4)
    assert short.states.shape == (3, 4)


# ------------------------------------------------------------------------------------ loaders


def test_from_trajectories_pads_ragged_pairs_mappings_and_objects():
    class Trajectory:  # imitation's layout: one more observation than actions
        def __init__(self, obs, acts):
            self.obs, self.acts = np.asarray(obs), np.asarray(acts)

    demos = irl.Demonstrations.from_trajectories(
        [
            ([0, 1, 2], [1, 1, 0]),
            {"observations": np.array([[3], [4]]), "actions": [2, 0]},
            Trajectory([5, 4, 3, 2], [0, 1, 2]),
            (np.eye(6)[[1]], np.array([1.0])),  # one-hot states, integral float actions
        ]
    )
    np.testing.assert_array_equal(demos.states, [[0, 1, 2], [3, 4, 0], [5, 4, 3], [1, 0, 0]])
    np.testing.assert_array_equal(demos.actions, [[1, 1, 0], [2, 0, 0], [0, 1, 2], [1, 0, 0]])
    np.testing.assert_array_equal(demos.mask.sum(1), [3, 2, 3, 1])


@pytest.mark.parametrize(
    ("trajectories", "error", "match"),
    [
        ("abc", TypeError, r"trajectories must be a sequence"),
        ([{"states": [0]}], TypeError, r"trajectory 0 must be a \(states, actions\) pair"),
        ([([0, 1, 2], [0])], ValueError, r"trajectory 0: states and actions must have one entry"),
        ([([0.5, 1.0], [0, 1])], ValueError, r"trajectory 0 states must be discrete"),
    ],
)
def test_from_trajectories_rejects_malformed_entries(trajectories, error, match):
    with pytest.raises(error, match=match):
        irl.Demonstrations.from_trajectories(trajectories)


def test_from_rollouts_splits_gymnasium_and_sb3_layouts():
    observations = np.array([[0, 5], [1, 4], [2, 3], [3, 2], [4, 1]])  # (T, n_envs)
    actions = observations % 3
    dones = np.array([[0, 0], [1, 0], [0, 0], [0, 1], [0, 0]], bool)
    by_dones = irl.Demonstrations.from_rollouts(observations, actions, dones=dones)
    # env 0: [0, 1] done, [2, 3, 4] cut; env 1: [5, 4, 3, 2] done, [1] cut.
    np.testing.assert_array_equal(by_dones.states, [[0, 1, 0, 0], [5, 4, 3, 2]])
    kept = irl.Demonstrations.from_rollouts(
        observations, actions, dones=dones, keep_incomplete=True
    )
    assert kept.states.shape == (4, 4)
    starts = np.array([[1, 1], [0, 0], [1, 0], [0, 0], [0, 1]], bool)
    by_starts = irl.Demonstrations.from_rollouts(
        observations[..., None].astype(np.float32), actions, episode_starts=starts
    )  # SB3 stores Discrete observations as (T, n_envs, 1) floats
    np.testing.assert_array_equal(by_starts.mask.sum(1), [2, 3, 4, 1])
    with pytest.raises(ValueError, match=r"exactly one of episode_starts and dones"):
        irl.Demonstrations.from_rollouts(observations, actions)
    with pytest.raises(ValueError, match=r"no complete episode"):
        irl.Demonstrations.from_rollouts(observations, actions, dones=np.zeros((5, 2), bool))


def test_from_minari_reads_a_locally_built_dataset(tmp_path, monkeypatch):
    import gymnasium as gym
    import minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    env = minari.DataCollector(gym.make("FrozenLake-v1", is_slippery=False))
    rng = np.random.default_rng(0)
    expected = []
    for episode in range(3):
        observation, _ = env.reset(seed=episode)
        states, actions = [], []
        for _ in range(6):
            action = int(rng.integers(4))
            states.append(int(observation))
            actions.append(action)
            observation, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        expected.append((states, actions))
    dataset = env.create_dataset(dataset_id="irltest/frozenlake-v0", algorithm_name="random")
    env.close()
    demos = irl.Demonstrations.from_minari(dataset)
    again = irl.Demonstrations.from_minari("irltest/frozenlake-v0")
    for row, (states, actions) in enumerate(expected):
        n = len(actions)
        np.testing.assert_array_equal(demos.states[row, :n], states)
        np.testing.assert_array_equal(demos.actions[row, :n], actions)
        assert demos.mask[row].sum() == n
    np.testing.assert_array_equal(again.states, demos.states)
    with pytest.raises(ValueError, match=r"not in the local datasets path"):
        irl.Demonstrations.from_minari("irltest/absent-v0")
    mdp = irl.TabularMDP.from_env(gym.make("FrozenLake-v1", is_slippery=False), horizon=6)
    assert int(irl.check_demonstrations(mdp, demos).mask.sum()) == sum(len(a) for _, a in expected)
