"""Tests of the learner protocol (caresser_gym.baselines.learners), ``evaluate``, the comparison
table (caresser_gym.baselines.evaluation), the benchmark version, and ``caresser benchmark
--learner`` with the example learner defined outside the package (examples/custom_learner.py)."""

from __future__ import annotations

import json
import sys

import numpy as np
import pandas as pd
import pytest
from processes import ROOT
from scipy import stats

from caresser_gym import baselines
from caresser_gym.baselines import benchmark, evaluation, learners, protocol, regimes
from caresser_gym.cli import main

pytestmark = pytest.mark.usefixtures("float64")
EXAMPLE = "examples.custom_learner:make_learner"


@pytest.fixture(scope="module")
def example():
    """The example module, imported as the sweep workers import it (from the checkout root)."""
    sys.path.insert(0, str(ROOT)) if str(ROOT) not in sys.path else None
    from examples import custom_learner

    return custom_learner


class Stepper:
    """A learner that takes ``steps`` environment steps (single env or a vector of one) and
    plays uniformly; it counts its steps itself, the reference of the harness's count."""

    regimes = ("env-steps",)

    def __init__(self, steps: int, vector: bool, name: str = "stepper") -> None:
        self.steps, self.vector, self.name = steps, vector, name

    def learn(self, regime, given, budget, seed):
        view = given.view
        if self.vector:
            # regimes.explore takes exactly n real transitions with one sub-env.
            seen = regimes.explore(given.environment, self.steps, seed, num_envs=1)
            assert len(seen) == self.steps
        else:
            env = given.environment.env_id()
            env.reset(seed=seed)
            for _ in range(self.steps):
                _, _, terminated, truncated, _ = env.step(env.action_space.sample())
                if terminated or truncated:
                    env.reset()
        return np.full((view.n_states, view.n_actions), 1.0 / view.n_actions)


@pytest.mark.parametrize("vector", [False, True])
def test_the_harness_counts_a_learners_environment_steps_and_refuses_more_than_its_budget(vector):
    row = protocol.run_benchmark_cell(
        "frozenlake", Stepper(250, vector), 300, 0, regime="env-steps"
    )
    assert row["env_steps"] == 250 and row["method"] == "stepper"
    assert row["normalised_return"] == pytest.approx(0.0, abs=1e-12)  # uniform is random's
    with pytest.raises(ValueError, match="learner 'stepper' took 301 environment steps, over"):
        protocol.run_benchmark_cell("frozenlake", Stepper(301, vector), 300, 0, regime="env-steps")


class Returns:
    """A demonstrations learner returning ``value`` as it is."""

    name, regimes = "returns", ("demonstrations",)

    def __init__(self, value):
        self.value = value

    def learn(self, regime, given, budget, seed):
        return self.value


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (np.ones((3, 4)), r"a policy of shape \(3, 4\); it must be \(16, 4\)"),
        (np.ones((16, 4)), "rows do not sum to 1"),
        (np.full((16, 4), np.nan), "negative or non-finite"),
        ("policy", "must return a Learnt"),
        (regimes.Learnt(np.full((16, 4), 0.25), reward=np.ones(16)), r"reward of shape \(16,\)"),
    ],
)
def test_a_learner_that_returns_something_else_fails_with_one_clear_error(value, message):
    with pytest.raises(ValueError, match=message):
        protocol.run_benchmark_cell("frozenlake", Returns(value), 3, 0)


def test_a_learnt_reward_gets_the_reward_distances_and_a_bare_policy_none():
    task = baselines.make_task("frozenlake")
    optimal = regimes.Learnt(task.optimal_policy[0], reward=task.reward)
    row = protocol.run_benchmark_cell("frozenlake", Returns(optimal), 3, 0)
    assert row["epic"] == pytest.approx(0, abs=1e-9) and row["starc"] == pytest.approx(0, abs=1e-9)
    bare = protocol.run_benchmark_cell("frozenlake", Returns(task.optimal_policy[0]), 3, 0)
    assert bare["epic"] is None and bare["starc"] is None
    assert bare["train_seconds"] > 0 and bare["demonstrations"] == 3


class Bad:
    def __init__(self, **attributes):
        self.__dict__.update(attributes)

    def learn(self, regime, given, budget, seed):
        raise AssertionError("never called")


@pytest.mark.parametrize(
    ("learner", "error", "message"),
    [
        (object(), TypeError, r"must have a learn\(regime, given, budget, seed\) method"),
        (Bad(name=3, regimes=("env-steps",)), TypeError, "name must be a str, got int"),
        (Bad(name="", regimes=("env-steps",)), ValueError, "non-empty name"),
        (Bad(name="bc", regimes=("env-steps",)), ValueError, "'bc' is a built-in method's"),
        (Bad(name="x", regimes="env-steps"), TypeError, "regimes must be a tuple of str"),
        (Bad(name="x", regimes=("reference",)), ValueError, r"regimes must be one or more of"),
    ],
)
def test_a_learner_that_does_not_follow_the_protocol_is_refused(learner, error, message):
    with pytest.raises(error, match=message):
        learners.check_learner(learner)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("no_such_module_here:f", "module 'no_such_module_here' does not import"),
        ("examples.custom_learner:nothing", "has no callable 'nothing'"),
        ("examples.custom_learner:CountSoftQ.name", "has no callable"),
        (":f", "learner must be MODULE:FACTORY"),
    ],
)
def test_a_learner_spec_that_does_not_load_is_one_clear_error(example, spec, message):
    with pytest.raises(ValueError, match=message):
        learners.load_learner(spec)


def test_a_regime_the_learner_does_not_run_in_is_refused(example):
    with pytest.raises(ValueError, match=r"regime must be one of \['env-steps', 'demonstr"):
        protocol.run_benchmark_cell("frozenlake", EXAMPLE, 3, 0, regime="exact-model")


@pytest.mark.parametrize(
    ("method", "budget", "regime"),
    [("bc", 10, "demonstrations"), ("q_learning", 300, "env-steps"), ("mce_irl", 3, "demo-model")],
)
def test_the_built_in_learners_on_the_protocol_give_the_benchmark_cells_rows(
    method, budget, regime
):
    cell = protocol.run_benchmark_cell("frozenlake", method, budget, 1, regime=regime)
    learner = learners.builtin_learner(method, protocol.CellSettings())
    row = protocol.run_benchmark_cell("frozenlake", learner, budget, 1, regime=regime)
    for key in ("train_seconds", protocol.HISTORY_COLUMN):
        cell.pop(key, None), row.pop(key, None)
    assert row == cell


def test_the_example_plans_by_soft_value_iteration(example):
    # An independent slow loop: V_h(s) = tau log sum_a exp(Q_h(s, a) / tau), Q = r + P V.
    rng = np.random.default_rng(3)
    n_states, n_actions, horizon = 4, 3, 5
    transition = rng.dirichlet(np.ones(n_states), size=(n_states, n_actions)) * 0.9
    reward = rng.normal(size=(n_states, n_actions))
    for tau in (1.0, 0.05):
        value = [0.0] * n_states
        for _ in range(horizon):
            q = [
                [
                    reward[s, a] + sum(transition[s, a, t] * value[t] for t in range(n_states))
                    for a in range(n_actions)
                ]
                for s in range(n_states)
            ]
            value = [tau * np.log(sum(np.exp(x / tau) for x in row)) for row in q]
        got = example.soft_q_iteration(transition, reward, horizon=horizon, temperature=tau)
        np.testing.assert_allclose(got, np.array(q), rtol=1e-12, atol=1e-12)


@pytest.mark.slow
def test_caresser_benchmark_runs_a_learner_defined_outside_the_package(tmp_path, example, capsys):
    """The issue's Done-when: examples/ holds a learner run through ``caresser benchmark
    --learner``; its rows are evaluate()'s, and merge with the built-in learners' for one
    table.

    The command runs in this process (``example`` put the checkout root on its path, as
    PYTHONPATH puts it on a user's); the cells run in the sweep's worker, a process of its own
    that imports the learner by its name."""
    out = tmp_path / "custom"
    cli = [
        "benchmark",
        "--learner",
        EXAMPLE,
        "--settings",
        "frozenlake:env:soft-optimal",
        "--seeds",
        "2",
        "--demonstrations",
        "10",
        "--env-steps",
        "300",
        "--workers",
        "1",
        "--quiet",
        "--out",
        str(out),
    ]
    assert main(cli) == 0
    printed = capsys.readouterr().out
    assert f"benchmark -> {out}: 10 cells (10 run now, 0 done before, 0 failed)" in printed
    results = evaluation.read_results(out / "results.csv")
    assert list(results.columns) == protocol.RESULT_COLUMNS
    mine = results[results["method"] == "count_soft_q"]
    assert sorted(mine["regime"].unique()) == ["demonstrations", "env-steps"]
    assert (mine.loc[mine["regime"] == "env-steps", "env_steps"] == 300).all()
    assert (results[protocol.VERSION_COLUMN] == protocol.BENCHMARK_VERSION).all()
    assert EXAMPLE in (out / "sweep" / "sweep.json").read_text()  # the workers' identity
    marker = json.loads((out / "benchmark.json").read_text())
    assert marker["benchmark_version"] == protocol.BENCHMARK_VERSION
    assert "Benchmark version: 1.0.0" in (out / "summary.md").read_text()
    # The same cells in this process.
    again = baselines.evaluate(
        example.make_learner(),
        tasks=["frozenlake"],
        seeds=2,
        budgets={"env-steps": [300], "demonstrations": [10]},
    )
    keys = ["regime", "budget", "seed"]
    pd.testing.assert_frame_equal(
        mine.sort_values(keys)[["normalised_return", "env_steps", "action_match"]].reset_index(
            drop=True
        ),
        again.sort_values(keys)[["normalised_return", "env_steps", "action_match"]].reset_index(
            drop=True
        ),
        check_dtype=False,
    )
    # Beside built-in learners' rows, one comparison table.
    builtin = pd.DataFrame(
        [
            protocol.run_benchmark_cell("frozenlake", "bc", 10, seed, regime="demonstrations")
            for seed in (0, 1)
        ]
    )
    table = evaluation.comparison_table(evaluation.merge_results(builtin, results), reps=200)
    assert {"bc", "count_soft_q"} <= set(table["method"])
    markdown = evaluation.comparison_markdown(table)
    assert (
        "| count_soft_q | env-steps | 300 |" in markdown
        and "| BC | demonstrations | 10 |" in markdown
    )
    assert main(["benchmark", "--compare", str(out / "results.csv")]) == 0
    assert "| count_soft_q | env-steps | 300 |" in capsys.readouterr().out


def test_the_comparison_table_is_the_iqm_over_seeds_per_setting_and_pooled():
    rng = np.random.default_rng(0)
    rows = []
    for task, n in (("a", 7), ("b", 5)):
        for seed in range(n):
            rows.append(
                {"task": task, "ground_truth": "env", "expert": "soft-optimal", "method": "m"}
                | {"regime": "env-steps", "budget": 10, "seed": seed}
                | {"normalised_return": rng.normal()}
            )
    results = pd.DataFrame(rows)
    table = evaluation.comparison_table(results, reps=500)
    for task in ("a", "b"):
        runs = results.loc[results["task"] == task, "normalised_return"]
        entry = table[table["task"] == task].iloc[0]
        assert entry["iqm"] == pytest.approx(stats.trim_mean(runs, 0.25), abs=1e-12)
        assert entry["iqm_low"] <= entry["iqm"] <= entry["iqm_high"]
    pooled = table[table["task"] == "all"].iloc[0]
    assert pooled["iqm"] == pytest.approx(stats.trim_mean(results["normalised_return"], 0.25))
    assert pooled["runs"] == 12


def test_merging_keeps_a_cell_once_and_refuses_other_versions_and_clashes():
    row = {"task": "t", "ground_truth": "env", "expert": "e", "method": "optimal"}
    row |= {"regime": "reference", "budget": 0, "seed": 0, "normalised_return": 1.0}
    old = pd.DataFrame([row])  # written before rows had a version: 1.0.0's
    new = pd.DataFrame([row | {protocol.VERSION_COLUMN: "1.0.0"}])
    merged = evaluation.merge_results(old, new)
    assert len(merged) == 1 and merged[protocol.VERSION_COLUMN].tolist() == ["1.0.0"]
    with pytest.raises(ValueError, match=r"benchmark versions \['1.0.0', '2.0.0'\]"):
        evaluation.merge_results(old, new.assign(**{protocol.VERSION_COLUMN: "2.0.0"}))
    with pytest.raises(ValueError, match="different rows in two tables"):
        evaluation.merge_results(old, new.assign(normalised_return=0.5))


def test_results_without_a_version_read_as_the_version_they_were(tmp_path):
    columns = [c for c in protocol.RESULT_COLUMNS if c != protocol.VERSION_COLUMN]
    path = tmp_path / "results.csv"
    pd.DataFrame([dict.fromkeys(columns, 0)]).to_csv(path, index=False)
    assert evaluation.read_results(path)[protocol.VERSION_COLUMN].tolist() == [protocol.UNVERSIONED]
    mixed = pd.DataFrame({protocol.VERSION_COLUMN: [None, "1.0.0"]})
    assert protocol.with_version(mixed)[protocol.VERSION_COLUMN].tolist() == ["1.0.0", "1.0.0"]
    pd.DataFrame({"task": [1]}).to_csv(path, index=False)
    with pytest.raises(ValueError, match=r"is no benchmark results\.csv: it lacks"):
        evaluation.read_results(path)


def test_a_grid_of_learners_of_your_own_records_them_in_its_cells(example):
    grid = benchmark.Grid(
        settings=(("frozenlake", "env", "soft-optimal"),),
        demonstrations=(3,),
        env_steps=(100, 200),
        seeds=1,
    ).with_options(learners=[EXAMPLE])
    from caresser_gym.sweep import parse_spec

    cells = parse_spec(benchmark.grid_spec(grid)).cells()
    mine = [c.params for c in cells if c.params["learner"]]
    assert sorted((p["regime"], p["budget"]) for p in mine) == [
        ("demonstrations", 3),
        ("env-steps", 100),
        ("env-steps", 200),
    ]
    assert {p["method"] for p in mine} == {"count_soft_q"}
    assert sorted(c.params["method"] for c in cells if not c.params["learner"]) == [
        "expert",
        "optimal",
        "random",
    ]
    assert "in place of the built-in ones" in grid.name


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--learner", "nomodule"], "a learner must be MODULE:FACTORY, got 'nomodule'"),
        (["--learner", "no_such_module_here:f"], "module 'no_such_module_here' does not import"),
        (["--learner", EXAMPLE, "--rl-methods", "dqn"], "--rl-methods picks built-in learners"),
        (["--compare", "missing.csv"], "--compare: missing.csv is not a file"),
    ],
)
def test_bad_learner_options_are_one_line_errors(argv, message, example, tmp_path, capsys):
    try:
        code = main(["benchmark", "--out", str(tmp_path / "out"), *argv])
    except SystemExit as exit_info:  # argparse's own errors
        code = exit_info.code
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists()
