"""Tests for irl.mce: reward recovery, batching, optimisers, stopping rules and bad input."""

from __future__ import annotations

import concurrent.futures
import os
import threading
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import irl

pytestmark = pytest.mark.usefixtures("float64")

N_DEMOS = 20_000


def _recovery_problem(make_random_mdp, *, horizon, discount, seed):
    """A random MDP with a known linear state-action reward and sampled expert trajectories.

    The canonical shape (tests/irl/conftest.py) with 2 features: the solver programs these
    tests compile serve the batch tests below (it was 8 states, 4 features and horizon 10, a
    shape of its own)."""
    mdp = make_random_mdp(seed, horizon=horizon, discount=discount)
    rng = np.random.default_rng(seed)
    features = rng.normal(size=(6, 3, 2))
    theta_true = np.array([1.0, -0.5])
    reward = features @ theta_true
    expert = irl.soft_value_iteration(mdp, reward).policy
    length = horizon if horizon is not None else 150  # 0.9 ** 150 < 1e-6
    demos = irl.sample_demonstrations(mdp, expert, N_DEMOS, rng, length=length)
    return mdp, features, reward, expert, demos


@pytest.mark.parametrize(("horizon", "discount"), [(5, 1.0), (None, 0.9)])
def test_learned_reward_recovers_99_percent_of_the_expert_return(
    make_random_mdp, horizon, discount
):
    mdp, features, reward, expert, demos = _recovery_problem(
        make_random_mdp, horizon=horizon, discount=discount, seed=60
    )
    result = irl.mce_irl(mdp, features, demos)
    assert bool(result.converged) and bool(result.planner_converged)
    assert result.theta.shape == (2,) and result.reward.shape == (6, 3)
    assert result.gap_history.shape == (int(result.iterations) + 1,)
    assert float(result.gap_history[-1]) <= 1e-3
    learned = irl.soft_value_iteration(mdp, result.reward).policy
    uniform = jnp.full(expert.shape, 1 / 3, expert.dtype)  # not weakly typed: no new program
    expert_return = float(irl.expected_return(mdp, expert, reward))
    learned_return = float(irl.expected_return(mdp, learned, reward))
    uniform_return = float(irl.expected_return(mdp, uniform, reward))
    assert expert_return > 0 and expert_return - uniform_return > 1.0
    assert learned_return >= 0.99 * expert_return
    assert learned_return - uniform_return >= 0.99 * (expert_return - uniform_return)


def test_lbfgs_reaches_the_same_optimum_in_fewer_iterations(make_random_mdp):
    mdp, features, _, _, demos = _recovery_problem(
        make_random_mdp, horizon=5, discount=1.0, seed=61
    )
    adam = irl.mce_irl(
        mdp,
        features,
        demos,
        optimizer="adam",
        l2=0,
        grad_tol=1e-7,
        gap_tol=None,
        max_iterations=3000,
    )
    lbfgs = irl.mce_irl(mdp, features, demos, l2=0, grad_tol=1e-7, gap_tol=None)
    assert bool(adam.converged) and bool(lbfgs.converged)
    assert int(lbfgs.iterations) < int(adam.iterations)
    np.testing.assert_allclose(lbfgs.theta, adam.theta, atol=1e-5)
    custom = irl.mce_irl(mdp, features, demos, optimizer=optax.sgd(0.05), max_iterations=5)
    assert int(custom.iterations) == 5 and not bool(custom.converged)


@pytest.mark.slow
def test_batched_solves_equal_one_by_one_solves(make_random_mdp):
    # Three canonical MDPs (a finite horizon, discount 0.95) in groups of 2 on one thread (a
    # group padded by repetition), a list of MDPs and (N, M, T) demonstrations. The one shard
    # of 3 members has the shape of a 3-thread shard in the test below: one compiled round.
    small = []
    for seed in (62, 63, 64):
        mdp = make_random_mdp(seed, discount=0.95)
        rng = np.random.default_rng(seed)
        features = rng.normal(size=(6, 3, 2))
        expert = irl.soft_value_iteration(mdp, features @ np.array([1.0, -0.5])).policy
        small.append((mdp, features, irl.sample_demonstrations(mdp, expert, 300, rng)))
    options = {"max_iterations": 400}
    batch = irl.mce_irl_batch(
        [mdp for mdp, _, _ in small],
        np.stack([features for _, features, _ in small]),
        irl.Demonstrations(*(np.stack([demo[i] for _, _, demo in small]) for i in range(3))),
        group_size=2,
        round_iterations=3,
        workers=1,
        **options,
    )
    assert batch.theta.shape == (3, 2) and batch.policy.shape == (3, 5, 6, 3)
    assert batch.gap_history.shape == (3, 401)
    for index, (mdp, features, demos) in enumerate(small):
        single = irl.mce_irl(mdp, features, demos, **options)
        assert int(batch.iterations[index]) == int(single.iterations)
        assert bool(batch.converged[index]) == bool(single.converged)
        np.testing.assert_allclose(batch.theta[index], single.theta, rtol=0, atol=1e-9)
        np.testing.assert_allclose(batch.policy[index], single.policy, rtol=0, atol=1e-9)
        count = int(single.iterations) + 1
        np.testing.assert_allclose(batch.gap_history[index, :count], single.gap_history, atol=1e-9)
        assert bool(np.all(np.isnan(batch.gap_history[index, count:])))


@pytest.mark.slow
@pytest.mark.parametrize(
    ("optimizer", "workers"),
    # Each number of threads compiles a round for its shard size; Adam's state goes through the
    # same sharding, padding and regrouping as L-BFGS's, so it is checked on 2 threads only.
    [("lbfgs", (1, 2, 3, None)), ("adam", (2,))],
    ids=["lbfgs", "adam"],
)
def test_batches_split_over_threads_and_groups_equal_one_by_one_solves(
    make_random_mdp, optimizer, workers
):
    # 7 members in groups of 2 over 1-3 host threads: shards of unequal size (padding), groups
    # padded by repetition, members leaving mid-shard after rounds of 3 iterations. Runs under
    # the module's float64 fixture (jax.enable_x64, a thread-local setting): the worker threads
    # must compute in the caller's precision.
    rng = np.random.default_rng(80)
    mdps = [make_random_mdp(80 + i, 6, 3, horizon=5, absorbing=[5]) for i in range(7)]
    features = rng.normal(size=(7, 6, 3, 2))
    targets = np.stack(
        [
            np.einsum(
                "sa,saf->f",
                irl.occupancy_measures(
                    mdp, irl.soft_value_iteration(mdp, f @ rng.normal(size=2)).policy
                ).state_action,
                f,
            )
            for mdp, f in zip(mdps, features, strict=True)
        ]
    )
    options = {"optimizer": optimizer, "max_iterations": 300}
    batches = [
        irl.mce_irl_batch(
            irl.stack_mdps(mdps),
            features,
            targets,
            group_size=2,
            round_iterations=3,
            workers=count,
            **options,
        )
        for count in workers  # None: the default, a thread per core
    ]
    iterations = np.asarray(batches[0].iterations)
    assert len(set(iterations.tolist())) > 1  # members leave at different rounds
    for batch in batches:
        assert batch.theta.dtype == jnp.float64
        for field in ("theta", "policy", "gap_history", "grad_norm_history", "iterations"):
            np.testing.assert_array_equal(getattr(batch, field), getattr(batches[0], field))
    for index, mdp in enumerate(mdps):
        single = irl.mce_irl(mdp, features[index], targets[index], **options)
        assert int(iterations[index]) == int(single.iterations)
        np.testing.assert_allclose(batches[-1].theta[index], single.theta, rtol=0, atol=1e-9)
        count = int(single.iterations) + 1
        np.testing.assert_allclose(
            batches[-1].grad_norm_history[index, :count], single.grad_norm_history, atol=1e-9
        )


def _long_two_shard_batch(make_random_mdp, monkeypatch, fail_in=None):
    """Patches the batch's host bookkeeping to count each thread's rounds (and, with
    ``fail_in``, to raise in that member's shard from its second round on); returns the counts
    and a call of 4 members on 2 shards that would run 2 x 300 rounds each."""
    mdps = irl.stack_mdps([make_random_mdp(70 + i, 5, 2, horizon=4) for i in range(4)])
    features = np.random.default_rng(70).normal(size=(4, 5, 2, 2))
    targets = np.random.default_rng(71).normal(size=(4, 2))
    rounds: dict[int, int] = {}
    record = irl.mce._Histories.record
    # The failing shard waits until the other shard has run a round: otherwise, on a busy
    # machine, it can fail before the other thread starts, and nothing would test that a
    # running shard is stopped. Member i runs in shard i % 2, so a group's members say whose
    # shard it is (the failing shard also runs groups without the failing member).
    other_ran = threading.Event()

    def counting_record(self, members, report):
        thread = threading.get_ident()
        rounds[thread] = rounds.get(thread, 0) + 1
        failing_shard = fail_in is not None and int(members[0]) % 2 == fail_in % 2
        if not failing_shard:
            other_ran.set()
        elif fail_in in members and rounds[thread] > 1:
            other_ran.wait(timeout=60)
            raise RuntimeError(f"the shard of member {fail_in} failed")
        return record(self, members, report)

    monkeypatch.setattr(irl.mce._Histories, "record", counting_record)
    options = {"optimizer": "adam", "grad_tol": None, "gap_tol": None, "max_iterations": 300}
    options |= {"group_size": 1, "round_iterations": 1, "workers": 2}
    return rounds, lambda: irl.mce_irl_batch(mdps, features, targets, **options)


def test_a_failing_shard_stops_the_others_and_its_error_reaches_the_caller(
    make_random_mdp, monkeypatch
):
    rounds, solve = _long_two_shard_batch(make_random_mdp, monkeypatch, fail_in=0)
    with pytest.raises(RuntimeError, match="the shard of member 0 failed"):
        solve()
    assert len(rounds) == 2
    assert max(rounds.values()) < 100  # both shards stopped long before their 600 rounds


def test_ctrl_c_while_shards_run_stops_them_before_their_next_round(make_random_mdp, monkeypatch):
    # The caller's thread waits on the shards' futures: a KeyboardInterrupt there (as Ctrl-C
    # raises it) must stop both shards.
    rounds, solve = _long_two_shard_batch(make_random_mdp, monkeypatch)

    def interrupted(self, timeout=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(concurrent.futures.Future, "result", interrupted)
    with pytest.raises(KeyboardInterrupt):
        solve()
    assert sum(rounds.values()) < 100


def test_available_cores_counts_the_cores_this_process_may_use(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 3, 5}, raising=False)
    assert irl.available_cores() == 3
    monkeypatch.setattr(jax, "default_backend", lambda: "gpu")
    assert irl.available_cores() == 1  # an accelerator runs one shard


def test_bad_batch_settings_raise_value_errors(make_random_mdp):
    mdps = irl.stack_mdps([make_random_mdp(90 + i, 4, 2, horizon=3) for i in range(2)])
    features = np.ones((2, 4, 2, 1))
    targets = np.ones((2, 1))
    for name in ("workers", "group_size", "round_iterations"):
        with pytest.raises(ValueError, match=rf"{name} must be >= 1, got 0"):
            irl.mce_irl_batch(mdps, features, targets, **{name: 0})


@pytest.mark.slow
def test_batched_discounted_sparse_solves_equal_one_by_one_solves(make_random_mdp):
    mdps = [
        make_random_mdp(
            seed, 8, 3, horizon=None, discount=0.9, n_successors=3, absorbing=[7]
        ).to_sparse()
        for seed in (71, 72)
    ]
    rng = np.random.default_rng(71)
    features = rng.normal(size=(2, 8, 3, 4))
    occupancies = np.stack(
        [
            irl.occupancy_measures(
                mdp, irl.soft_value_iteration(mdp, f @ np.ones(4)).policy
            ).state_action
            for mdp, f in zip(mdps, features, strict=True)
        ]
    )
    batch = irl.mce_irl_batch(irl.stack_mdps(mdps), features, occupancies, max_iterations=500)
    assert bool(jnp.all(batch.converged)) and batch.policy.shape == (2, 8, 3)
    for index, mdp in enumerate(mdps):
        single = irl.mce_irl(mdp, features[index], occupancies[index], max_iterations=500)
        assert int(batch.iterations[index]) == int(single.iterations)
        np.testing.assert_allclose(batch.theta[index], single.theta, rtol=0, atol=1e-9)


def test_precomputed_occupancy_and_feature_expectations_give_the_same_result(make_random_mdp):
    mdp = make_random_mdp(65, absorbing=[5])
    rng = np.random.default_rng(65)
    features = rng.normal(size=(6, 3, 2))
    expert = irl.soft_value_iteration(mdp, features @ np.array([0.5, -1.0])).policy
    demos = irl.sample_demonstrations(mdp, expert, 500, rng)
    # Padding after the absorbing state holds garbage indices: they must be ignored.
    garbage = irl.Demonstrations(
        np.where(demos.mask, demos.states, -1), np.where(demos.mask, demos.actions, 99), demos.mask
    )
    checked = irl.check_demonstrations(mdp, demos)
    occupancy = irl.demonstration_occupancy(mdp, checked)
    expectation = irl.demonstration_feature_expectation(mdp, features, checked)
    kwargs = {"max_iterations": 60, "grad_tol": None, "gap_tol": None}
    results = [
        irl.mce_irl(mdp, features, target, **kwargs)
        for target in (demos, garbage, occupancy, expectation)
    ]
    for other in results[1:]:
        np.testing.assert_allclose(other.theta, results[0].theta, atol=1e-12)
    np.testing.assert_allclose(results[0].demo_features, expectation, atol=1e-12)


def test_the_iteration_cap_and_l2_are_respected(make_random_mdp):
    mdp, features, _, _, demos = _recovery_problem(
        make_random_mdp, horizon=5, discount=1.0, seed=66
    )
    capped = irl.mce_irl(mdp, features, demos, max_iterations=3)
    assert int(capped.iterations) == 3 and not bool(capped.converged)
    assert capped.gap_history.shape == (4,) and capped.grad_norm_history.shape == (4,)
    regularised = irl.mce_irl(
        mdp, features, demos, l2=1.0, optimizer="lbfgs", grad_tol=1e-8, gap_tol=None
    )
    assert bool(regularised.converged)
    # At the optimum the feature gap balances the penalty: f_theta - f_D = -l2 theta.
    np.testing.assert_allclose(regularised.feature_gap, -regularised.theta, atol=1e-7)
    plain = irl.mce_irl(mdp, features, demos, optimizer="lbfgs", grad_tol=1e-8, gap_tol=None)
    assert float(jnp.linalg.norm(regularised.theta)) < float(jnp.linalg.norm(plain.theta))


def test_mce_gradient_is_the_occupancy_gap_of_eq_12(make_random_mdp):
    mdp = make_random_mdp(67)
    rng = np.random.default_rng(67)
    features = rng.normal(size=(6, 3, 2))
    theta = rng.normal(size=2)
    demo_features = rng.normal(size=2)
    evaluation = irl.mce_gradient(mdp, features, demo_features, theta, 0.1)
    policy = irl.soft_value_iteration(mdp, features @ theta).policy
    model = np.einsum("sa,saf->f", irl.occupancy_measures(mdp, policy).state_action, features)
    np.testing.assert_allclose(evaluation.feature_gap, model - demo_features, atol=1e-12)
    np.testing.assert_allclose(evaluation.grad, model - demo_features + 0.1 * theta, atol=1e-12)
    # The dual by its definition and its gradient by autodiff, in one compiled program.
    want, autodiff = jax.jit(
        jax.value_and_grad(
            lambda th: irl.log_partition(mdp, features @ th) - th @ demo_features + 0.05 * th @ th
        )
    )(theta)
    assert float(evaluation.loss) == pytest.approx(float(want), abs=1e-12)
    np.testing.assert_allclose(evaluation.grad, autodiff, atol=1e-10)


@pytest.mark.slow
def test_jit_and_no_jit_training_agree(make_random_mdp):
    mdp = make_random_mdp(68)
    features = np.random.default_rng(68).normal(size=(6, 3, 2))
    demos = irl.Demonstrations(np.array([[0, 1, 2, 3, 4]]), np.array([[1, 0, 1, 2, 0]]))
    options = {"max_iterations": 3, "optimizer": "adam"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", irl.ConvergenceWarning)
        jitted = irl.mce_irl(mdp, features, demos, **options)
        with jax.disable_jit():
            eager = irl.mce_irl(mdp, features, demos, **options)
    np.testing.assert_allclose(eager.theta, jitted.theta, atol=1e-12)


# ------------------------------------------------------------------------------- bad input


@pytest.fixture
def small_problem(make_random_mdp):
    mdp = make_random_mdp(69)
    features = np.random.default_rng(69).normal(size=(6, 3, 2))
    demos = irl.Demonstrations(np.zeros((2, 4), int), np.zeros((2, 4), int))
    return mdp, features, demos


def test_non_finite_features_raise(small_problem):
    mdp, features, demos = small_problem
    features = features.copy()
    features[2, 1, 0] = np.nan
    with pytest.raises(ValueError, match=r"features must be finite; got nan at index \(2, 1, 0\)"):
        irl.mce_irl(mdp, features, demos)
    features[2, 1, 0] = np.inf
    with pytest.raises(ValueError, match=r"features must be finite; got inf"):
        irl.mce_irl(mdp, features, demos)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (
            {"demonstrations": irl.Demonstrations(np.array([[0, 1, 6, 2]]), np.zeros((1, 4), int))},
            r"demonstrations\.states\[0, 2\] = 6 is out of range \[0, 6\)",
        ),
        (
            {"demonstrations": np.zeros((5, 3))},
            r"occupancy must have shape \(S, A\) = \(6, 3\), got \(5, 3\)",
        ),
        (
            {"demonstrations": np.zeros(3)},
            r"feature expectation must have shape \(F,\) = \(2,\), got \(3,\)",
        ),
        ({"demonstrations": np.full((6, 3), -1.0)}, r"occupancy must be non-negative"),
        ({"features": np.zeros((6, 4, 2))}, r"features must have shape .* got \(6, 4, 2\)"),
        ({"theta0": np.zeros(3)}, r"theta0 must have shape \(2,\), got \(3,\)"),
        ({"l2": -1.0}, r"l2 must be a finite number >= 0, got -1\.0"),
        ({"grad_tol": -1.0}, r"grad_tol must be a finite number >= 0"),
        ({"max_iterations": 0}, r"max_iterations must be >= 1, got 0"),
        ({"optimizer": "newton"}, r"optimizer must be 'adam', 'lbfgs'"),
    ],
)
def test_bad_arguments_raise_value_errors(small_problem, change, match):
    mdp, features, demos = small_problem
    arguments = {"features": features, "demonstrations": demos, **change}
    features, demos = arguments.pop("features"), arguments.pop("demonstrations")
    with pytest.raises(ValueError, match=match):
        irl.mce_irl(mdp, features, demos, **arguments)


def test_wrong_kinds_of_arguments_raise_type_errors(small_problem, make_random_mdp):
    mdp, features, demos = small_problem
    with pytest.raises(TypeError, match=r"optimizer must be None, 'adam', 'lbfgs' or an optax"):
        irl.mce_irl(mdp, features, demos, optimizer=42)
    with pytest.raises(TypeError, match=r"mdp must be a TabularMDP"):
        irl.mce_irl(np.zeros((6, 3, 6)), features, demos)
    stacked = irl.stack_mdps([mdp, make_random_mdp(70)])
    with pytest.raises(ValueError, match=r"use mce_irl_batch"):
        irl.mce_irl(stacked, features, demos)
    with pytest.raises(ValueError, match=r"features must have a leading batch axis of size N = 2"):
        irl.mce_irl_batch(stacked, features, demos)
    with pytest.raises(ValueError, match=r"mdps must be stacked"):
        irl.mce_irl_batch(mdp, features, demos)


# ---------------------------------------------------------------- terminal states and defaults


def _episode_ends_expert(transition, reward, horizon, absorbing):
    """The soft expert of an episode-ends MDP, written independently of irl: (H, S, A)."""
    n_states, n_actions = reward.shape
    live = [s for s in range(n_states) if s not in absorbing]
    values = np.zeros(n_states)
    policy = np.full((horizon, n_states, n_actions), 1.0 / n_actions)
    for t in reversed(range(horizon)):
        new = np.zeros(n_states)
        for s in live:
            q = reward[s] + transition[s][:, live] @ values[live]
            new[s] = np.log(np.exp(q - q.max()).sum()) + q.max()
            policy[t, s] = np.exp(q - new[s])
        values = new
    return policy


@pytest.mark.slow
def test_an_episode_ends_expert_is_recovered_without_a_live_state_constant(make_random_mdp):
    mdp = make_random_mdp(73, absorbing=[4, 5])
    rng = np.random.default_rng(73)
    features = rng.normal(size=(6, 3, 2))  # no constant feature on live states
    reward = features @ np.array([0.7, -0.5])
    expert = _episode_ends_expert(np.asarray(mdp.transition), reward, 5, (4, 5))
    occupancy = irl.occupancy_measures(mdp, expert).state_action
    result = irl.mce_irl(mdp, features, occupancy, l2=0, grad_tol=1e-10, gap_tol=None)
    assert bool(result.converged)
    live = np.arange(4)
    np.testing.assert_allclose(result.policy[:, live], expert[:, live], atol=1e-6)
    # Under the old semantics (absorbing states earn entropy) the same fit misses the expert.
    old = irl.mce_irl(
        mdp.replace(terminal="loop"), features, occupancy, l2=0, grad_tol=1e-10, gap_tol=None
    )
    assert float(np.max(np.abs(np.asarray(old.policy)[:, live] - expert[:, live]))) > 0.01


def _first_greedy_actions(mdp, reward):
    """The first step's greedy actions of an episode-ends MDP by NumPy backward induction (the
    plan value iteration makes; its own 20-step program would be compiled for this test alone).
    """
    transition, absorbing = np.asarray(mdp.transition), np.asarray(mdp.absorbing)
    values = np.zeros(mdp.n_states)
    for _ in range(mdp.horizon):
        q = reward + transition @ np.where(absorbing, 0.0, values)
        values = np.where(absorbing, 0.0, q.max(-1))
    return q.argmax(-1)


@pytest.mark.slow
def test_defaults_converge_on_goal_demonstrations_of_the_bundled_patient():
    data = np.load(Path(__file__).with_name("data") / "caresser_default.npz")
    mdp = irl.TabularMDP(
        data["transition"],
        data["initial"],
        horizon=int(data["horizon"]),
        absorbing=[int(data["terminal"])],
    )
    demos = irl.Demonstrations(data["states"], data["actions"], data["mask"])
    with warnings.catch_warnings():
        warnings.simplefilter("error", irl.ConvergenceWarning)
        result = irl.mce_irl(mdp, data["features"], demos)
    assert bool(result.converged) and int(result.iterations) < 1000
    greedy = _first_greedy_actions(mdp, np.asarray(result.reward))
    visited = np.unique(data["states"][data["mask"]])
    assert np.mean(greedy[visited] == data["therapist"][visited]) >= 0.95
    # Without the penalty, the deterministic therapist's dual has no finite optimum: it warns.
    with pytest.warns(irl.ConvergenceWarning, match=r"did not converge .* give l2 > 0"):
        irl.mce_irl(mdp, data["features"], demos, l2=0, max_iterations=50)


@pytest.mark.slow
def test_state_features_tabular_rewards_and_one_hot_matrices_agree(make_random_mdp):
    mdp = make_random_mdp(74, 6, 3, horizon=5, absorbing=[2])
    rng = np.random.default_rng(74)
    expert = irl.soft_value_iteration(mdp, rng.normal(size=6)).policy
    demos = irl.sample_demonstrations(mdp, expert, 400, rng)
    options = {"l2": 0.01, "grad_tol": 1e-9, "gap_tol": None}
    state_features = rng.normal(size=(6, 2))
    small = irl.mce_irl(mdp, state_features, demos, **options)
    broadcast = irl.mce_irl(mdp, np.repeat(state_features[:, None], 3, axis=1), demos, **options)
    np.testing.assert_allclose(small.theta, broadcast.theta, atol=1e-8)
    tabular = irl.mce_irl(mdp, "state", demos, **options)
    one_hot = irl.mce_irl(mdp, np.eye(6), demos, **options)
    assert tabular.theta.shape == (6,) and tabular.feature_gap.shape == (6,)
    np.testing.assert_allclose(tabular.theta, one_hot.theta, atol=1e-8)
    # theta is R(s): the reward repeats it over actions (zero in the absorbing state).
    np.testing.assert_allclose(tabular.reward[:, 0], tabular.theta * (np.arange(6) != 2))
    state_action = irl.mce_irl(mdp, "state_action", demos, **options)
    assert state_action.theta.shape == (6, 3)
    dense = irl.mce_irl(mdp, irl.one_hot_features(6, 3), demos, **options)
    np.testing.assert_allclose(state_action.theta.reshape(-1), dense.theta, atol=1e-8)
    # The tabular gradient is the occupancy gap itself.
    demo = irl.demonstration_occupancy(mdp, irl.check_demonstrations(mdp, demos))
    model = irl.occupancy_measures(mdp, state_action.policy).state_action
    live = (np.arange(6) != 2)[:, None]
    np.testing.assert_allclose(
        state_action.feature_gap, (np.asarray(model) - np.asarray(demo)) * live, atol=1e-10
    )


def test_demonstrations_without_a_real_step_are_refused(small_problem):
    mdp, features, _ = small_problem
    empty = irl.Demonstrations(np.zeros((0, 4), int), np.zeros((0, 4), int))
    with pytest.raises(ValueError, match=r"no trajectory \(N = 0\)"):
        irl.mce_irl(mdp, features, empty)
    padding = irl.Demonstrations(np.zeros((3, 4), int), np.zeros((3, 4), int), lengths=[0, 0, 0])
    with pytest.raises(ValueError, match=r"no real step: every step is padding"):
        irl.mce_irl(mdp, features, padding)
    with pytest.raises(ValueError, match=r"no mass on live states"):
        irl.mce_irl(mdp, features, np.zeros((6, 3)))


@pytest.mark.slow
def test_a_list_of_ragged_trajectories_is_accepted(small_problem):
    mdp, features, _ = small_problem
    trajectories = [([0, 1, 2, 3], [1, 0, 2, 1]), ([4, 5], [0, 0])]
    listed = irl.mce_irl(mdp, features, trajectories, max_iterations=20)
    padded = irl.Demonstrations(
        np.array([[0, 1, 2, 3], [4, 5, 0, 0]]),
        np.array([[1, 0, 2, 1], [0, 0, 0, 0]]),
        lengths=[4, 2],
    )
    np.testing.assert_allclose(
        listed.theta, irl.mce_irl(mdp, features, padded, max_iterations=20).theta, atol=1e-12
    )


def test_a_diverging_dual_warns_and_keeps_finite_weights(make_random_mdp):
    mdp = make_random_mdp(75)
    features = np.random.default_rng(75).normal(size=(6, 3, 2)) * 1e150
    demos = irl.Demonstrations(np.zeros((2, 4), int), np.zeros((2, 4), int))
    with pytest.warns(irl.ConvergenceWarning):
        result = irl.mce_irl(mdp, features, demos, optimizer="adam", learning_rate=1e10, l2=0)
    assert bool(jnp.all(jnp.isfinite(result.theta)))
