"""IRL versus RL on Caresser-v0 at a small budget (issue 6; protocol in the README).

Group ``irl-vs-rl``, one benchmark per method, each timing one round over all seeds:

* ``test_value_iteration_upper_bound``: the optimal policy by value iteration on the exact model
  (with the expert and the uniform random policy as the other references);
* ``test_mce_irl_from_demonstrations``: MCE-IRL from N expert demonstrations (N in
  ``N_DEMONSTRATIONS``), then the greedy planned policy; JAX's compilation is done beforehand;
* ``test_rl_baseline[<method>]``: PPO, A2C and DQN (stable-baselines3) and tabular Q-learning,
  each one training run per seed evaluated at the ``ENV_STEPS`` checkpoints.

Every return is exact (finite-horizon policy evaluation on the model). ``extra_info`` holds the
tidy result rows (``rows``: method, seed, env_steps, n_demonstrations, return, normalised
return, action match, wall-clock), the curve means and 95% CIs (``curve``) and the final-budget
summary; ``benchmarks/report.py`` renders them. Run everything with::

    mkdir -p bench-results  # pytest-benchmark does not create the folder
    python -m pytest benchmarks --benchmark-only --benchmark-json=bench-results/benchmarks.json
    python benchmarks/report.py --json bench-results/benchmarks.json --out bench-results
"""

from __future__ import annotations

import os

import jax

jax.config.update("jax_enable_x64", True)  # float64 IRL, as benchmarks/test_bench_irl.py

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from caresser_gym import baselines  # noqa: E402
from caresser_gym.learning.evaluation import optimal_policy  # noqa: E402

SMOKE = os.environ.get("CARESSER_BENCHMARK_SMOKE") == "1"  # benchmarks/conftest.py
SEEDS = (0,) if SMOKE else (0, 1, 2)
N_DEMONSTRATIONS = (3, 10) if SMOKE else (3, 10, 30, 100, 300)
ENV_STEPS = (1_000, 2_000) if SMOKE else (1_000, 2_000, 5_000, 10_000, 20_000, 50_000)
CONFIG = baselines.ComparisonConfig(
    seeds=SEEDS, n_demonstrations=N_DEMONSTRATIONS, env_steps=ENV_STEPS
)
SUITE = "irl-vs-rl"


@pytest.fixture(scope="module")
def setup():
    setup = baselines.make_setup(CONFIG)
    baselines.warm_up_irl(setup, CONFIG)
    return setup


def record(benchmark, setup, method: str, rows: list[dict]) -> None:
    """Store the rows, ``method``'s curve (mean and 95% CI per budget) and its final summary."""
    summary = baselines.summarise(_frame(rows))
    summary = summary[summary["method"] == method]
    final = summary.iloc[-1]  # the largest budget
    benchmark.extra_info.update(
        suite=SUITE,
        method=method,
        kind=str(final["kind"]),
        seeds=list(SEEDS),
        rows=baselines.to_records(_frame(rows)),
        curve={
            "budget": "env_steps" if final["kind"] == "rl" else "n_demonstrations",
            "x": [int(v) for v in summary["budget"]],
            "return_mean": summary["return_mean"].tolist(),
            "return_ci95": [None if np.isnan(v) else v for v in summary["return_ci95"]],
        },
        final_return_mean=round(float(final["return_mean"]), 4),
        final_normalised_return=round(float(final["normalised_return_mean"]), 4),
        final_action_match=round(float(final["action_match_mean"]), 4),
        env_steps_used=round(float(final["env_steps"])),
        demo_transitions=round(float(final["demo_transitions"]), 1),
        train_s_per_seed=round(float(final["wall_clock_s_mean"]), 3),
        optimal_return=round(setup.optimal.value, 4),
        expert_return=round(setup.expert_return, 4),
        random_return=round(setup.random_return, 4),
    )


def _frame(rows: list[dict]) -> pd.DataFrame:
    return pd.DataFrame(rows, columns=baselines.RESULT_COLUMNS)


@pytest.mark.benchmark(group=SUITE)
def test_value_iteration_upper_bound(benchmark, setup):
    plan = benchmark.pedantic(
        optimal_policy, args=(setup.mdp, setup.reward), rounds=20, warmup_rounds=1
    )
    rows = [row for seed in SEEDS for row in baselines.run_references(setup, seed)]
    record(benchmark, setup, "optimal", rows)
    assert np.isclose(plan.value, setup.optimal.value)


@pytest.mark.benchmark(group=SUITE)
def test_mce_irl_from_demonstrations(benchmark, setup):
    def run():
        return [row for seed in SEEDS for row in baselines.run_irl(setup, seed, CONFIG)]

    rows = benchmark.pedantic(run, rounds=1, iterations=1)
    record(benchmark, setup, baselines.IRL_METHOD, rows)


@pytest.mark.benchmark(group=SUITE)
@pytest.mark.parametrize("method", baselines.RL_METHODS)
def test_rl_baseline(benchmark, setup, method):
    if method in baselines.SB3_METHODS:
        pytest.importorskip("stable_baselines3")

    def run():
        return [row for seed in SEEDS for row in baselines.run_rl(setup, method, seed, CONFIG)]

    rows = benchmark.pedantic(run, rounds=1, iterations=1)
    record(benchmark, setup, method, rows)
