"""The benchmark suites' smoke mode: ``pytest benchmarks --benchmark-disable``, or with the
tests in one session, ``pytest tests benchmarks --benchmark-disable`` (the README's test command).

With timing off, pytest-benchmark runs each benchmarked function once: the suites become
smoke tests that the benchmarks still run (CI runs them so, in the README's test command). In
that mode ``CARESSER_BENCHMARK_SMOKE=1`` is set before the suites are imported, so that the
ones that take minutes shrink their sizes (seeds, budgets, cells; see ``SMOKE`` in each), and
the parametrizations listed in ``SMOKE_DESELECTED`` are left out: each runs the same code as a
case that stays in (of its test, or of another suite), or as the irl tests, at a size or with a
set-up that takes long.
The smoke mode runs on every core, as the tests do (pyproject's ``-n auto --dist loadfile``),
and compiles as they do: one temporary compilation cache shared by its processes and removed
at its end, most of XLA's optimisations off, the sweep workers' thread settings in every
process (``tests/caresser_gym/jax_cache.py``): nothing is timed, and most of a smoke run is
starting processes and compiling. A smoke run so compiles as on a fresh machine (CI) and
never writes these unoptimised programs into the user's cache. A real benchmark run
(``--benchmark-only``) is unchanged: one process, optimised programs.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from jax_cache import share_compilation_cache

SMOKE_ENV = "CARESSER_BENCHMARK_SMOKE"
SMOKE_DESELECTED = {
    # test_bench_irl.py: the 2,000-state cliff (NumPy references take seconds per iteration);
    # the same functions run on the 90-state cliff.
    "test_bench_irl.py::test_one_iteration[cliff2000-numpy]": "cliff90 runs",
    "test_bench_irl.py::test_one_iteration[cliff2000-jax]": "cliff90 runs",
    "test_bench_irl.py::test_full_solve[cliff2000-numpy]": "cliff90 runs",
    "test_bench_irl.py::test_full_solve[cliff2000-jax]": "cliff90 runs",
    "test_bench_irl.py::test_full_solve_cliff2000_to_convergence": "full solves run on cliff90",
    "test_bench_irl.py::test_one_iteration_one_hot_state_features[100x20-imitation]": "7x4 runs",
    "test_bench_irl.py::test_one_iteration_one_hot_state_features[100x20-numpy]": "7x4 runs",
    "test_bench_irl.py::test_one_iteration_one_hot_state_features[100x20-jax-one-hot]": "7x4 runs",
    "test_bench_irl.py::test_one_iteration_one_hot_state_features[100x20-jax-tabular]": "7x4 runs",
    "test_bench_irl.py::test_one_iteration_one_hot_state_features[100x20-jax-in-loop]": "7x4 runs",
    "test_bench_irl.py::test_one_iteration_one_hot_state_features[100x20-jax-in-loop-tabular]": (
        "7x4 runs"
    ),
    # Discounted value iteration to convergence takes minutes at this size; the Newton solve
    # of the same problem runs, and tests/irl covers value iteration.
    "test_bench_irl.py::test_discounted_cliff90_full_solve[value_iteration]": "newton runs",
    # The batch in one thread: tests/irl checks it against the threaded default.
    "test_bench_irl.py::test_batch_of_1000_with_tolerances[batch-1-thread-lbfgs]": "batch runs",
    "test_bench_irl.py::test_batch_of_1000_with_tolerances[batch-1-thread-adam]": "batch runs",
    # test_bench_sweep.py: one cell-cost case runs the benchmark's code (a fresh worker, two
    # seeds); the same benchmark-cell kind runs with q_learning-1000, smoke.toml's sweep runs
    # both kinds (mce_irl at budget 10, a study replication) in workers, and
    # test_bench_irl_vs_rl.py runs PPO, A2C and DQN at 1,000 steps.
    "test_bench_sweep.py::test_cell_cost[study-replication]": "test_smoke_throughput runs it",
    "test_bench_sweep.py::test_cell_cost[mce_irl-10]": "test_smoke_throughput runs it",
    "test_bench_sweep.py::test_cell_cost[ppo-1000]": "q_learning-1000, irl_vs_rl's ppo",
    "test_bench_sweep.py::test_cell_cost[a2c-1000]": "q_learning-1000, irl_vs_rl's a2c",
    "test_bench_sweep.py::test_cell_cost[dqn-1000]": "q_learning-1000, irl_vs_rl's dqn",
    # Ray with two workers: the same engine as ray-1 (only Ray's CPU count differs), and each
    # case starts and stops a local Ray instance.
    "test_bench_sweep.py::test_selftest_throughput[ray-2]": "ray-1 runs",
    # A third `caresser learn` process that compiles everything: tests/caresser_gym/test_jax.py
    # runs `caresser --no-jax-cache learn` against a filled cache and checks that it compiles
    # every program again and writes nothing, this benchmark's check.
    "test_bench_cli.py::test_learn_process_without_cache": "test_jax.py runs it",
}


@pytest.hookimpl(tryfirst=True)  # before pytest-xdist and pytest-benchmark read the options
def pytest_configure(config) -> None:
    if not config.getoption("benchmark_disable", default=False):
        # A timing is only meaningful alone on the machine (pytest-benchmark refuses to time
        # under xdist): a real run stays in one process, whatever pyproject's -n says.
        config.option.dist = "no"
        return
    # The smoke mode keeps pyproject's workers: on two cores it took 49-63 s with two workers
    # against 70 s in one process (December 2026). Every worker runs this hook; the variables
    # set by the first process (the controller) reach its workers.
    os.environ[SMOKE_ENV] = "1"  # read by the suites when they are imported, after this
    share_compilation_cache()


def pytest_collection_modifyitems(config, items) -> None:
    if os.environ.get(SMOKE_ENV) != "1":
        return
    here = Path(__file__).parent
    kept, dropped = [], []
    for item in items:  # the tests' items too when both run in one session: only ours are named
        name = f"{item.path.name}::{item.name}"
        ours = item.path.parent == here
        (dropped if ours and name in SMOKE_DESELECTED else kept).append(item)
    if dropped:
        config.hook.pytest_deselected(items=dropped)
        items[:] = kept
