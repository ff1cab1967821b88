"""Tests of caresser_gym.baselines (RL baselines, exact evaluation, the IRL-vs-RL protocol) and
caresser_gym.benchreport (the benchmark report).

Budgets are small: SB3 trains about 1.5k-8k steps/s here. Tests that need stable-baselines3
skip without it (CI installs the ``rl`` extra, so they run there).
"""

from __future__ import annotations

import json
import random
import sys

import jax
import numpy as np
import pandas as pd
import pytest

from caresser_gym import baselines, benchreport
from caresser_gym.env import build_mdp
from caresser_gym.patients import load_profile

# One SB3 budget for the trainer tests: two checkpoints in one short run.
SMALL_STEPS = (1_000, 2_000)


@pytest.fixture(scope="module", autouse=True)
def float64_jax():
    """Run this module's JAX code in float64 and restore the caller's setting afterwards."""
    previous = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", True)
    yield
    jax.config.update("jax_enable_x64", previous)


@pytest.fixture(scope="module")
def mdp():
    return build_mdp(load_profile("default"))


@pytest.fixture(scope="module")
def setup():
    return baselines.make_setup(baselines.ComparisonConfig())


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


# --- exact evaluation ---------------------------------------------------------------------------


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
    values = baselines.policy_evaluation(transition, reward, policy, horizon=2)
    # V_1(0) = 0.5 * 1 + 0.5 * 2 = 1.5; V_0(0) = 1.5 + 0.5 * (0.5 * 1.5) = 1.875.
    np.testing.assert_allclose(values[:, 0], [1.875, 1.5, 0.0])
    np.testing.assert_allclose(values[:, 1], 0.0)
    assert values.shape == (3, 2)


def test_policy_evaluation_accepts_a_time_indexed_policy():
    transition = np.array([[[0.5, 0.5], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]])
    reward = np.array([[1.0, 2.0], [0.0, 0.0]])
    # t = 0: action 0; t = 1: action 1 -> 1 + 0.5 * 2 = 2.
    policy = np.array([[[1.0, 0.0], [1.0, 0.0]], [[0.0, 1.0], [1.0, 0.0]]])
    values = baselines.policy_evaluation(transition, reward, policy, horizon=2)
    assert values[0, 0] == pytest.approx(2.0)


def test_expected_return_of_the_optimal_policy_equals_value_iterations_value(mdp):
    plan = baselines.optimal_policy(mdp)
    assert plan.policy.shape == (mdp.n_states, mdp.n_actions)
    assert plan.q.shape == (mdp.n_states, mdp.n_actions)
    assert baselines.expected_return(mdp, plan.policy) == pytest.approx(plan.value, abs=1e-9)
    assert plan.value == pytest.approx(bellman_optimum(mdp, mdp.reward_matrix), abs=1e-9)


def test_optimal_value_agrees_with_irls_value_iteration(mdp):
    import irl
    from caresser_gym.policy import irl_mdp

    result = irl.value_iteration(irl_mdp(mdp), mdp.reward_matrix)
    assert float(np.asarray(result.v)[0, mdp.layout.initial]) == pytest.approx(
        baselines.optimal_policy(mdp).value, abs=1e-9
    )


def test_no_policy_beats_the_optimal_value(mdp):
    rng = np.random.default_rng(0)
    best = baselines.optimal_policy(mdp).value
    for _ in range(20):
        policy = rng.dirichlet(np.ones(mdp.n_actions), size=mdp.n_states)
        assert baselines.expected_return(mdp, policy) <= best + 1e-9


@pytest.mark.parametrize("which", ["uniform", "optimal"])
def test_exact_evaluation_equals_monte_carlo_within_statistical_error(mdp, which):
    policy = uniform(mdp) if which == "uniform" else baselines.optimal_policy(mdp).policy
    exact = baselines.expected_return(mdp, policy)
    estimate = baselines.monte_carlo_return(policy, 40_000, np.random.default_rng(1))
    assert estimate.n_episodes == 40_000
    assert abs(estimate.mean - exact) < 4 * estimate.stderr


def test_exact_evaluation_equals_monte_carlo_under_a_reward_table(mdp):
    reward = baselines.random_linear_reward(mdp, 3)
    policy = np.random.default_rng(2).dirichlet(np.ones(mdp.n_actions), size=mdp.n_states)
    exact = baselines.expected_return(mdp, policy, reward)
    estimate = baselines.monte_carlo_return(
        policy, 20_000, np.random.default_rng(3), batch_size=5_000, reward=reward
    )
    assert abs(estimate.mean - exact) < 4 * estimate.stderr


def test_expected_return_ignores_the_terminal_states_reward(mdp):
    reward = np.array(mdp.reward_matrix)
    shifted = reward.copy()
    shifted[mdp.layout.terminal] = 100.0
    policy = uniform(mdp)
    assert baselines.expected_return(mdp, policy, shifted) == baselines.expected_return(
        mdp, policy, reward
    )


def test_random_linear_reward_is_scaled_to_unit_maximum_and_zero_at_the_terminal(mdp):
    reward = baselines.random_linear_reward(mdp, 0)
    assert reward.shape == (mdp.n_states, mdp.n_actions)
    assert np.abs(reward).max() == pytest.approx(1.0)
    assert np.all(reward[mdp.layout.terminal] == 0.0)
    np.testing.assert_array_equal(reward, baselines.random_linear_reward(mdp, 0))
    assert not np.array_equal(reward, baselines.random_linear_reward(mdp, 1))


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda m: baselines.expected_return(m, np.ones((3, 7)) / 7), r"policy must have shape"),
        (
            lambda m: baselines.expected_return(m, np.ones((61, 7))),
            r"\(t, s\) = \(0, 0\) sums to 7",
        ),
        (lambda m: baselines.expected_return(m, -np.ones((61, 7))), r"non-negative"),
        (
            lambda m: baselines.expected_return(m, np.ones((61, 7)) / 7, np.zeros((61, 6))),
            r"reward must have shape \(S, A\) = \(61, 7\), got \(61, 6\)",
        ),
        (
            lambda m: baselines.policy_evaluation(
                m.transition_matrix, m.reward_matrix, np.ones((61, 7)) / 7, horizon=0
            ),
            r"horizon must be a positive int, got 0",
        ),
        (
            lambda m: baselines.monte_carlo_return(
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
        baselines.monte_carlo_return(np.ones((61, 7)) / 7, 10, 0)


# --- configs ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: baselines.PPOConfig(n_envs=0), r"n_envs must be a positive int, got 0"),
        (lambda: baselines.PPOConfig(learning_rate=0.0), r"learning_rate must be a number > 0"),
        (lambda: baselines.PPOConfig(gamma=1.5), r"gamma must be in \(0, 1\], got 1.5"),
        (lambda: baselines.PPOConfig(batch_size=2048), r"batch_size must be <= n_envs \* n_steps"),
        (lambda: baselines.PPOConfig(net_arch=[64]), r"net_arch must be a non-empty tuple"),
        (lambda: baselines.PPOConfig(ent_coef=-0.1), r"ent_coef must be >= 0, got -0.1"),
        (lambda: baselines.A2CConfig(n_steps=0), r"n_steps must be a positive int, got 0"),
        (lambda: baselines.A2CConfig(gae_lambda=2.0), r"gae_lambda must be in \[0, 1\], got 2.0"),
        (lambda: baselines.DQNConfig(learning_starts=-1), r"learning_starts must be an int >= 0"),
        (
            lambda: baselines.DQNConfig(exploration_final_eps=1.5),
            r"exploration_final_eps must be in \[0, 1\], got 1.5",
        ),
        (
            lambda: baselines.QLearningConfig(learning_rate_power=0.4),
            r"learning_rate_power must be in \(0.5, 1\], got 0.4",
        ),
        (
            lambda: baselines.QLearningConfig(epsilon_start=0.1, epsilon_end=0.2),
            r"epsilon_end must be <= epsilon_start = 0.1, got 0.2",
        ),
        (lambda: baselines.QLearningConfig(num_envs=True), r"num_envs must be a positive int"),
        (lambda: baselines.ComparisonConfig(seeds=()), r"seeds must be a non-empty tuple"),
        (lambda: baselines.ComparisonConfig(seeds=(1, 1)), r"seeds must be distinct"),
        (lambda: baselines.ComparisonConfig(seeds=(-1,)), r"seed must be an int >= 0, got -1"),
        (
            lambda: baselines.ComparisonConfig(n_demonstrations=(0,)),
            r"n_demonstrations must be a positive int, got 0",
        ),
        (
            lambda: baselines.ComparisonConfig(env_steps=(2_000, 1_000)),
            r"env_steps must be strictly increasing, got \[2000, 1000\]",
        ),
        (lambda: baselines.ComparisonConfig(env_steps=[1_000]), r"env_steps must be a tuple"),
        (lambda: baselines.ComparisonConfig(methods=("sac",)), r"methods must be a tuple from"),
        (
            lambda: baselines.ComparisonConfig(ground_truth="learnt"),
            r"ground_truth must be one of \['env', 'random-linear'\], got 'learnt'",
        ),
        (lambda: baselines.ComparisonConfig(rationality=0), r"rationality must be a number > 0"),
        (
            lambda: baselines.ComparisonConfig(irl=baselines.LearningConfig(deterministic=False)),
            r"irl must plan greedily",
        ),
        (
            lambda: baselines.ComparisonConfig(rl_configs=(("ppo", baselines.DQNConfig()),)),
            r"rl_configs\['ppo'\] must be a PPOConfig, got DQNConfig",
        ),
    ],
)
def test_bad_configs_raise_value_errors_naming_the_field_and_value(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_configs_are_frozen():
    config = baselines.PPOConfig()
    with pytest.raises(AttributeError):
        config.n_envs = 2


def test_sb3_kwargs_carry_every_hyperparameter_but_n_envs():
    kwargs = baselines.DQNConfig().kwargs()
    assert "n_envs" not in kwargs and "net_arch" not in kwargs
    assert kwargs["policy_kwargs"] == {"net_arch": [64, 64]}
    assert kwargs["gamma"] == 1.0 and kwargs["learning_starts"] == 1_000


def test_rl_config_overrides_replace_the_defaults():
    custom = baselines.PPOConfig(n_envs=2)
    config = baselines.ComparisonConfig(rl_configs=(("ppo", custom),))
    assert config.rl_config("ppo") is custom
    assert config.rl_config("a2c") == baselines.A2CConfig()


# --- trainers -----------------------------------------------------------------------------------


@pytest.mark.parametrize("method", baselines.SB3_METHODS)
def test_each_sb3_baseline_trains_and_evaluates_on_caresser(mdp, method):
    pytest.importorskip("stable_baselines3")
    run = baselines.train_sb3(method, SMALL_STEPS, seed=0)
    assert [point.budget for point in run.checkpoints] == list(SMALL_STEPS)
    assert [point.env_steps for point in run.checkpoints] == list(SMALL_STEPS)
    assert run.model.num_timesteps == SMALL_STEPS[-1]
    seconds = [point.seconds for point in run.checkpoints]
    assert 0 < seconds[0] <= seconds[1]
    best = baselines.optimal_policy(mdp).value
    for point in run.checkpoints:
        assert point.policy.shape == (mdp.n_states, mdp.n_actions)
        np.testing.assert_allclose(point.policy.sum(axis=1), 1.0)
        assert -10 < baselines.expected_return(mdp, point.policy) <= best + 1e-9


def test_q_learning_trains_and_evaluates_on_caresser(mdp):
    run = baselines.train_q_learning((1_000, 50_000), seed=0)
    assert run.model.shape == (mdp.n_states, mdp.n_actions)
    assert [point.budget for point in run.checkpoints] == [1_000, 50_000]
    for point, budget in zip(run.checkpoints, (1_000, 50_000), strict=True):
        assert budget <= point.env_steps < budget + baselines.QLearningConfig().num_envs
    best = baselines.optimal_policy(mdp).value
    random_return = baselines.expected_return(mdp, uniform(mdp))
    final = baselines.expected_return(mdp, run.checkpoints[-1].policy)
    assert final <= best + 1e-9
    assert (final - random_return) / (best - random_return) > 0.5  # well above random


def test_sb3_policy_table_answers_like_predict_on_each_state(mdp):
    pytest.importorskip("stable_baselines3")
    run = baselines.train_sb3("ppo", 1_024, seed=1)
    table = baselines.sb3_policy_table(run.model, mdp.n_states)
    for state in (0, 5, 17, 40):
        action, _ = run.model.predict(state, deterministic=True)
        assert table[state].argmax() == int(action)
    stochastic = baselines.sb3_policy_table(run.model, mdp.n_states, deterministic=False)
    np.testing.assert_allclose(stochastic.sum(axis=1), 1.0)
    assert np.all(stochastic > 0)


def test_dqn_stochastic_table_is_epsilon_greedy(mdp):
    pytest.importorskip("stable_baselines3")
    run = baselines.train_sb3("dqn", 1_000, seed=0)
    table = baselines.sb3_policy_table(run.model, mdp.n_states, deterministic=False)
    epsilon = run.model.exploration_rate
    np.testing.assert_allclose(table.max(axis=1), 1 - epsilon + epsilon / mdp.n_actions)


@pytest.mark.parametrize("method", ["ppo", "dqn"])
def test_fixed_seeds_reproduce_sb3_results_exactly(method):
    pytest.importorskip("stable_baselines3")
    first = baselines.train_sb3(method, 1_500, seed=3, deterministic=False)
    second = baselines.train_sb3(method, 1_500, seed=3, deterministic=False)
    other = baselines.train_sb3(method, 1_500, seed=4, deterministic=False)
    np.testing.assert_array_equal(first.checkpoints[-1].policy, second.checkpoints[-1].policy)
    assert not np.array_equal(first.checkpoints[-1].policy, other.checkpoints[-1].policy)


def test_fixed_seeds_reproduce_q_learning_exactly():
    first = baselines.train_q_learning(3_000, seed=5)
    second = baselines.train_q_learning(3_000, seed=5)
    np.testing.assert_array_equal(first.model, second.model)
    assert first.checkpoints[-1].env_steps == second.checkpoints[-1].env_steps
    assert not np.array_equal(first.model, baselines.train_q_learning(3_000, seed=6).model)


def test_sb3_training_leaves_the_global_random_state_and_threads_untouched():
    pytest.importorskip("stable_baselines3")
    import torch

    random.seed(11)
    np.random.seed(11)  # noqa: NPY002 (the legacy global state is what SB3 overwrites)
    torch.manual_seed(11)
    threads = torch.get_num_threads()
    expected = (random.random(), np.random.random(), torch.rand(1).item())  # noqa: NPY002
    random.seed(11)
    np.random.seed(11)  # noqa: NPY002
    torch.manual_seed(11)
    baselines.train_sb3("a2c", 512, seed=0)
    assert (random.random(), np.random.random(), torch.rand(1).item()) == expected  # noqa: NPY002
    assert torch.get_num_threads() == threads


def test_missing_sb3_names_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    with pytest.raises(ImportError, match=r'pip install "caresser-gym\[rl\]"'):
        baselines.train_sb3("ppo", 1_000, seed=0)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (
            lambda: baselines.train("sac", 1_000, 0),
            r"method must be one of \['ppo', 'a2c', 'dqn', 'q_learning'\]",
        ),
        (
            lambda: baselines.train_sb3("ppo", 1_000, 0, baselines.A2CConfig()),
            r"must be a PPOConfig, got A2CConfig",
        ),
        (lambda: baselines.train_sb3("ppo", (), 0), r"env_steps must give at least one budget"),
        (lambda: baselines.train_sb3("ppo", (0,), 0), r"env_steps must be positive ints, got 0"),
        (lambda: baselines.train_sb3("ppo", 1_000, -3), r"seed must be an int >= 0, got -3"),
        (
            lambda: baselines.train_q_learning(1_000, 0, baselines.PPOConfig()),
            r"config must be a QLearningConfig",
        ),
    ],
)
def test_bad_training_arguments_raise_value_errors(call, match):
    with pytest.raises(ValueError, match=match):
        call()


# --- IRL from a known-reward expert -------------------------------------------------------------


def test_expert_is_between_random_and_optimal(setup):
    assert setup.random_return < setup.expert_return < setup.optimal.value
    assert setup.expert_policy.shape == (setup.mdp.horizon, setup.mdp.n_states, setup.mdp.n_actions)
    np.testing.assert_allclose(setup.expert_policy.sum(axis=-1), 1.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_irl_from_300_demonstrations_reaches_95_percent_of_the_experts_return(setup, seed):
    demos = baselines.sample_expert_demonstrations(setup, 300, seed)
    policy, reward, _ = baselines.fit_irl(setup, demos)
    assert reward.shape == (setup.mdp.n_states, setup.mdp.n_actions)
    value = baselines.expected_return(setup.mdp, policy, setup.reward)
    assert setup.expert_return > 0
    assert value >= 0.95 * setup.expert_return
    assert value <= setup.optimal.value + 1e-9


@pytest.mark.parametrize("reward_seed", [0, 1])
def test_irl_recovers_a_random_linear_reward_to_95_percent_of_the_expert(reward_seed):
    config = baselines.ComparisonConfig(ground_truth="random-linear", reward_seed=reward_seed)
    setup = baselines.make_setup(config)
    assert setup.env_kwargs["reward"] is setup.reward
    policy, _, _ = baselines.fit_irl(setup, baselines.sample_expert_demonstrations(setup, 300, 0))
    value = baselines.expected_return(setup.mdp, policy, setup.reward)
    # Normalised by the random policy, since a random reward's returns can be of either sign.
    gained = (value - setup.random_return) / (setup.expert_return - setup.random_return)
    assert gained >= 0.95
    assert value <= setup.optimal.value + 1e-9


def test_expert_demonstrations_are_reproducible_under_a_seed(setup):
    first = baselines.sample_expert_demonstrations(setup, 20, 7)
    again = baselines.sample_expert_demonstrations(setup, 20, 7)
    other = baselines.sample_expert_demonstrations(setup, 20, 8)
    assert np.asarray(first.states).shape == (20, setup.mdp.horizon)
    for a, b in zip(first[:3], again[:3], strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first.actions, other.actions)


# --- the comparison -----------------------------------------------------------------------------

TINY = baselines.ComparisonConfig(seeds=(0, 1), n_demonstrations=(10, 30), env_steps=SMALL_STEPS)


@pytest.fixture(scope="module")
def tiny_results():
    pytest.importorskip("stable_baselines3")
    return baselines.compare(TINY)


def test_compare_returns_one_tidy_row_per_method_seed_and_budget(tiny_results):
    assert list(tiny_results.columns) == baselines.RESULT_COLUMNS
    counts = tiny_results.groupby("method").size().to_dict()
    assert counts == {
        "optimal": 2,
        "expert": 2,
        "random": 2,
        "mce_irl": 4,
        "ppo": 4,
        "a2c": 4,
        "dqn": 4,
        "q_learning": 4,
    }
    irl_rows = tiny_results[tiny_results["kind"] == "irl"]
    assert (irl_rows["env_steps"] == 0).all() and (irl_rows["demo_transitions"] > 0).all()
    rl_rows = tiny_results[tiny_results["kind"] == "rl"]
    assert (rl_rows["env_steps"] >= rl_rows["budget"]).all()
    assert (rl_rows["n_demonstrations"] == 0).all()
    assert set(rl_rows["budget"]) == set(SMALL_STEPS)


def test_no_learner_beats_the_value_iteration_upper_bound(tiny_results):
    optimal = tiny_results.attrs["optimal_return"]
    assert (tiny_results["return"] <= optimal + 1e-9).all()
    assert (tiny_results["normalised_return"] <= 1 + 1e-9).all()
    reference = tiny_results.set_index("method").loc[["optimal", "random"]]
    np.testing.assert_allclose(reference["normalised_return"].to_numpy(), [1, 1, 0, 0], atol=1e-12)


def test_compare_reproduces_its_results_under_fixed_seeds(tiny_results):
    again = baselines.compare(TINY)
    columns = [c for c in baselines.RESULT_COLUMNS if c != "wall_clock_s"]
    pd.testing.assert_frame_equal(tiny_results[columns], again[columns])


def test_summarise_gives_means_and_t_intervals_over_seeds(tiny_results):
    summary = baselines.summarise(tiny_results)
    row = summary[(summary["method"] == "mce_irl") & (summary["budget"] == 30)].iloc[0]
    values = tiny_results[(tiny_results["method"] == "mce_irl") & (tiny_results["budget"] == 30)][
        "return"
    ].to_numpy()
    assert row["n_seeds"] == 2
    assert row["return_mean"] == pytest.approx(values.mean())
    # Two seeds: t(0.975, 1) = 12.706 (a t-table); half-width = t * sd / sqrt(2).
    assert row["return_ci95"] == pytest.approx(12.706 * values.std(ddof=1) / np.sqrt(2), rel=1e-4)


def test_confidence_interval_matches_a_t_table():
    mean, half = baselines.confidence_interval([1.0, 2.0, 3.0])
    # sd = 1, t(0.975, 2) = 4.303 (a t-table): 4.303 / sqrt(3) = 2.484.
    assert mean == 2.0
    assert half == pytest.approx(2.484, abs=1e-3)
    assert np.isnan(baselines.confidence_interval([5.0])[1])
    with pytest.raises(ValueError, match="values must be a non-empty 1-D sequence"):
        baselines.confidence_interval([])


def test_write_results_writes_csv_json_and_summary(tiny_results, tmp_path):
    paths = baselines.write_results(tiny_results, tmp_path)
    assert [p.name for p in paths] == ["results.csv", "results.json", "summary.csv"]
    assert len(pd.read_csv(paths[0])) == len(tiny_results)
    data = json.loads(paths[1].read_text())
    assert len(data["rows"]) == len(tiny_results)
    assert data["attrs"]["optimal_return"] == pytest.approx(tiny_results.attrs["optimal_return"])
    assert "return_ci95" in pd.read_csv(paths[2]).columns


# --- the benchmark report -----------------------------------------------------------------------


def _speed_entry(group, name, median, **extra):
    return {
        "group": group,
        "name": name,
        "fullname": f"benchmarks/test_bench_x.py::{name}",
        "stats": {"median": median, "rounds": 3, "mean": median},
        "extra_info": extra,
    }


def _irl_vs_rl_entry(name, rows):
    entry = _speed_entry("irl-vs-rl", name, 2.5, suite="irl-vs-rl", method=rows[0]["method"])
    entry["fullname"] = f"benchmarks/test_bench_irl_vs_rl.py::{name}"
    entry["extra_info"]["rows"] = rows
    return entry


def _rows(method, kind, budgets, returns):
    rows = []
    for seed, values in enumerate(returns):
        for budget, value in zip(budgets, values, strict=True):
            rows.append(
                {
                    "method": method,
                    "kind": kind,
                    "seed": seed,
                    "budget": budget,
                    "env_steps": budget if kind == "rl" else 0,
                    "n_demonstrations": budget if kind == "irl" else 0,
                    "demo_transitions": 9 * budget if kind == "irl" else 0,
                    "return": value,
                    "normalised_return": value / 3,
                    "action_match": 0.5,
                    "wall_clock_s": 0.1,
                }
            )
    return rows


HAND_MADE = {
    "machine_info": {"cpu": {"brand_raw": "Test CPU", "count": 2}, "python_version": "3.11"},
    "commit_info": {"id": "abcdef1234567", "dirty": False},
    "datetime": "2026-01-01T00:00:00",
    "version": "5.3.1",
    "benchmarks": [
        _speed_entry(
            "env-vector", "test_native", 0.0015, steps_per_s=3_000_000, ratio_vs_sync=250.0
        ),
        _speed_entry("solve", "test_solve[jax]", 0.012, speedup=12.5, converged=True),
        _irl_vs_rl_entry(
            "test_rl_baseline[ppo]", _rows("ppo", "rl", [100, 1000], [[1.0, 2.0], [1.2, 2.4]])
        ),
        _irl_vs_rl_entry(
            "test_mce_irl", _rows("mce_irl", "irl", [10, 30], [[2.0, 2.7], [2.2, 2.8]])
        ),
        _irl_vs_rl_entry(
            "test_references",
            _rows("optimal", "reference", [0], [[3.0], [3.0]])
            + _rows("random", "reference", [0], [[0.0], [0.0]]),
        ),
    ],
}


def test_render_report_writes_markdown_and_plots_from_a_hand_made_json(tmp_path):
    source = tmp_path / "bench.json"
    source.write_text(json.dumps(HAND_MADE))
    paths = benchreport.render_report(source, tmp_path / "out")
    assert [p.name for p in paths] == ["benchmarks.md", "learning_curves.png", "speed_ratios.png"]
    for png in paths[1:]:
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = paths[0].read_text()
    assert "Test CPU, 2 cores" in text
    # Every benchmark is in the table with its median and scalar extra_info.
    assert (
        "| test_bench_x.py | env-vector | test_native | 1.5 ms | 3 | steps_per_s=3,000,000, ratio_vs_sync=250 |"
        in text
    )
    assert "speedup=12.5, converged=yes" in text
    # PPO at 1,000 steps: mean 2.2 of 2.0 and 2.4; half-width 12.706 * 0.2828 / sqrt(2) = 2.541.
    assert "| PPO | 1,000 env steps | 2.200 ± 2.541 |" in text
    assert "| MCE-IRL | 30 demonstrations | 2.750 ± 0.635 |" in text
    assert "| value iteration (optimal) | exact model | 3.000 ± 0.000 |" in text


def test_report_without_irl_vs_rl_results_still_lists_every_benchmark(tmp_path):
    source = tmp_path / "bench.json"
    source.write_text(json.dumps({"benchmarks": [_speed_entry("goal", "test_goal", 2e-6)]}))
    paths = benchreport.render_report(source, tmp_path)
    assert [p.name for p in paths] == ["benchmarks.md"]
    text = paths[0].read_text()
    assert "No IRL-versus-RL results" in text and "| goal | test_goal | 2 us |" in text


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("{not json", r"benchmark JSON file .* is not valid JSON|JSON"),
        (json.dumps({"results": []}), r"must be pytest-benchmark output"),
        (
            json.dumps({"benchmarks": [{"name": "x", "stats": {}}]}),
            r"benchmark 'x' has no stats.median",
        ),
        (
            json.dumps({"benchmarks": [_irl_vs_rl_entry("t", [{"method": "ppo"}])]}),
            r"benchmark 't': a result row lacks the columns \['kind'",
        ),
    ],
)
def test_malformed_benchmark_json_raises_a_value_error(tmp_path, content, match):
    source = tmp_path / "bench.json"
    source.write_text(content)
    with pytest.raises(ValueError, match=match):
        benchreport.render_report(source, tmp_path)


def test_missing_benchmark_json_raises_a_value_error_naming_it(tmp_path):
    with pytest.raises(ValueError, match=r"cannot read benchmark JSON file .*nothing\.json"):
        benchreport.render_report(tmp_path / "nothing.json", tmp_path)


def test_caresser_bench_renders_the_report(tmp_path, capsys):
    from caresser_gym.cli import main

    source = tmp_path / "bench.json"
    source.write_text(json.dumps(HAND_MADE))
    assert main(["bench", "--json", str(source), "--out", str(tmp_path / "report")]) == 0
    assert "benchmarks.md" in capsys.readouterr().out
    assert main(["bench", "--json", str(tmp_path / "missing.json"), "--out", str(tmp_path)]) == 2


def test_report_on_real_comparison_rows(tiny_results, tmp_path):
    rows = baselines.to_records(tiny_results)
    data = {"benchmarks": [_irl_vs_rl_entry("test_all", rows)]}
    source = tmp_path / "bench.json"
    source.write_text(json.dumps(data))
    paths = benchreport.render_report(source, tmp_path)
    text = paths[0].read_text()
    for label in ("PPO", "A2C", "DQN", "Q-learning", "MCE-IRL", "expert", "random"):
        assert f"| {label} |" in text
    assert "| Q-learning | 2,000 env steps |" in text


def test_format_seconds_picks_a_readable_unit():
    assert benchreport.format_seconds(12.345) == "12.3 s"
    assert benchreport.format_seconds(0.0042) == "4.2 ms"
    assert benchreport.format_seconds(3.1e-7) == "0.31 us"
