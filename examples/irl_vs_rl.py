"""IRL versus RL at a small budget: the benchmark's quick grid, end to end.

Runs ``caresser benchmark --quick`` from Python (caresser_gym.baselines.benchmark): on the
bundled patient (Caresser-v0, its own reward, a soft-optimal expert) and on FrozenLake-v1,
MCE-IRL learns a reward from N demonstrations with the exact model (exact-model), with a model
estimated from the demonstrations alone (demo-model) and with a model from K exploration steps
(explored-model); behaviour cloning imitates the demonstrations; PPO, A2C, DQN
(stable-baselines3) and tabular Q-learning train on the true reward for K environment steps.
Every return is exact (policy evaluation on the true model). A progress bar counts the cells;
then the table of the bundled patient is printed, and everything is in runs/irl_vs_rl/
(results.csv, summary.md, plots/). A rerun resumes (and finishes at once).

Needs the rl extra for the SB3 methods (pip install "caresser-gym[rl]"); without it only
Q-learning runs. About three minutes on two CPU cores; --small (or
CARESSER_EXAMPLE_BUDGET=small, how CI runs it) takes one task (the bundled patient), one seed,
10 demonstrations and 1,000 environment steps, in one worker process.

Run: python examples/irl_vs_rl.py [--small]
"""

import dataclasses
import importlib.util
import os
import sys

from caresser_gym.baselines import benchmark
from caresser_gym.baselines.report import setting_table
from caresser_gym.records.io import markdown_table


def main() -> None:
    # The cells run in spawned worker processes, which import this file: hence the guard.
    grid = benchmark.QUICK
    if importlib.util.find_spec("stable_baselines3") is None:
        print(
            'stable-baselines3 is missing (pip install "caresser-gym[rl]"): running Q-learning only'
        )
        grid = dataclasses.replace(grid, rl_methods=("q_learning",))

    small = "--small" in sys.argv or os.environ.get("CARESSER_EXAMPLE_BUDGET") == "small"
    if small:
        grid = grid.with_options(
            seeds=1, settings=grid.settings[:1], demonstrations=(10,), env_steps=(1_000,)
        )
    print(
        f"{grid.name}: {len(grid.settings)} settings x every method and regime x {grid.seeds} seeds"
    )
    report = benchmark.run_benchmark(
        "runs/irl_vs_rl_small" if small else "runs/irl_vs_rl",
        grid=grid,
        command=f"python examples/irl_vs_rl.py{' --small' if small else ''}",
        workers=1 if small else None,  # a dozen quick cells: one worker's start-up, not one per CPU
    )
    print(
        f"{report.cells} cells ({report.ran} run now) in {report.seconds:.0f} s, "
        f"{report.cpu_seconds / 60:.1f} CPU-minutes\n"
    )
    default = report.summary[report.summary["task"] == "caresser-default"]
    print("caresser-default (env reward, soft-optimal expert), mean ± 95% CI:")
    print(markdown_table(setting_table(default)))
    print("files:", ", ".join(str(path) for path in report.files))


if __name__ == "__main__":
    main()
