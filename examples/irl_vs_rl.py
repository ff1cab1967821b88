"""IRL versus RL on Caresser-v0 at a small budget: the comparison protocol, end to end.

An expert (soft-optimal under the env's reward, rationality 10) gives N demonstrations;
MCE-IRL learns a reward from them and plans a greedy policy; PPO, A2C, DQN (stable-baselines3)
and tabular Q-learning train on the true reward for a budget of environment steps. Every
return is exact (policy evaluation on the env's model). Prints the mean and 95% CI over seeds
and writes results.csv / results.json / summary.csv to runs/irl_vs_rl/.

Needs the rl extra for the SB3 methods (pip install "caresser-gym[rl]"); without it only
Q-learning runs. About a minute on two CPU cores; --small (or CARESSER_EXAMPLE_BUDGET=small,
how CI runs it) takes one seed, 10 demonstrations and 1,000 environment steps.

Run: python examples/irl_vs_rl.py [--small]
"""

import importlib.util
import os
import sys

import jax

jax.config.update("jax_enable_x64", True)  # float64 MCE-IRL

from caresser_gym import baselines  # noqa: E402

methods = baselines.RL_METHODS
if importlib.util.find_spec("stable_baselines3") is None:
    print(f"stable-baselines3 is missing ({baselines.INSTALL_HINT}): running Q-learning only")
    methods = ("q_learning",)

small = "--small" in sys.argv or os.environ.get("CARESSER_EXAMPLE_BUDGET") == "small"
config = baselines.ComparisonConfig(
    seeds=(0,) if small else (0, 1, 2),
    n_demonstrations=(10,) if small else (10, 100),
    env_steps=(1_000,) if small else (2_000, 20_000),
    methods=methods,
)
results = baselines.compare(config, progress=True)
summary = baselines.summarise(results)

print(
    f"optimal return {results.attrs['optimal_return']:.3f}, expert {results.attrs['expert_return']:.3f}, "
    f"random {results.attrs['random_return']:.3f} (exact, default patient)\n"
)
print(f"{'method':<12}{'budget':>24}{'return':>18}{'normalised':>12}{'match':>8}{'seconds':>10}")
for _, row in summary.iterrows():
    if row["kind"] == "rl":
        budget = f"{row['budget']:,} steps"
    elif row["kind"] == "irl":
        budget = f"{row['budget']} demos ({row['demo_transitions']:.0f} moves)"
    else:
        budget = "exact model"
    ci = row["return_ci95"]
    value = f"{row['return_mean']:.3f} ± {ci:.3f}"
    print(
        f"{row['method']:<12}{budget:>24}{value:>18}{row['normalised_return_mean']:>12.3f}"
        f"{row['action_match_mean']:>8.2f}{row['wall_clock_s_mean']:>10.2f}"
    )

for path in baselines.write_results(results, "runs/irl_vs_rl"):
    print(path)
