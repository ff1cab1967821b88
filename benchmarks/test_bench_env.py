"""Environment throughput: steps per second (issue 3, "Benchmarks").

Group ``env-single``: one unwrapped ``CaresserEnv`` stepping uniformly random levels, with
the reset of every finished episode included (target: at least 150,000 steps/s), next to the
same env made by ``gym.make`` (with its wrappers) and gymnasium's ``SyncVectorEnv`` over one
such env.

Group ``env-vector``: the native ``CaresserVectorEnv`` with 1,024 sub-environments
(target: at least 10,000,000 steps/s), next to ``SyncVectorEnv`` over 1,024 ``gym.make`` envs
(``gym.make_vec(..., vectorization_mode="sync")``), which runs fewer steps.

Run with ``python -m pytest benchmarks/test_bench_env.py --benchmark-only``; steps/s and the
ratios are in ``extra_info``.
"""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import pytest

import caresser_gym  # noqa: F401  (registers Caresser-v0)
from caresser_gym.envs.caresser import CaresserEnv
from caresser_gym.envs.vector import CaresserVectorEnv

SINGLE_STEPS = 100_000
SINGLE_SYNC_STEPS = 20_000
NUM_ENVS = 1024
VECTOR_STEPS = 500
VECTOR_SYNC_STEPS = 10
if os.environ.get("CARESSER_BENCHMARK_SMOKE") == "1":  # benchmarks/conftest.py
    # Nothing is timed: a few episodes of each env and a small vector env run the same code
    # (making 1,024 wrapped envs for SyncVectorEnv was most of this file's smoke time).
    SINGLE_STEPS, SINGLE_SYNC_STEPS = 2_000, 500
    NUM_ENVS, VECTOR_STEPS, VECTOR_SYNC_STEPS = 16, 20, 2
TARGET_SINGLE = 150_000
TARGET_VECTOR = 10_000_000
_RESULTS: dict[str, float] = {}


def seconds(benchmark) -> float | None:
    """Median seconds per round of a finished benchmark; None when timing is off
    (``--benchmark-disable``: a smoke run, which runs each function once)."""
    return None if benchmark.stats is None else float(benchmark.stats["median"])


def run_single(env, actions: list[int]) -> int:
    """Step ``env`` through ``actions``, resetting (without a seed) after each episode."""
    env.reset(seed=0)
    step, reset = env.step, env.reset
    for a in actions:
        _, _, terminated, truncated, _ = step(a)
        if terminated or truncated:
            reset()
    return len(actions)


def run_vector(envs, actions: np.ndarray) -> int:
    """Step a vector env through ``actions`` (T, N); autoreset is the env's own."""
    envs.reset(seed=0)
    step = envs.step
    for a in actions:
        step(a)
    return actions.size


def record(
    benchmark, name: str, steps: int, *, target: float | None = None, baseline: str | None = None
) -> None:
    if seconds(benchmark) is None:
        return
    rate = steps / seconds(benchmark)
    _RESULTS[name] = rate
    info = {"steps_per_round": steps, "steps_per_s": round(rate)}
    if target is not None:
        info |= {"target_steps_per_s": target, "meets_target": rate >= target}
    if baseline is not None and baseline in _RESULTS:
        info[f"ratio_vs_{baseline}"] = round(rate / _RESULTS[baseline], 2)
    benchmark.extra_info.update(info)


# --- one environment ------------------------------------------------------------------------


@pytest.mark.benchmark(group="env-single")
def test_sync_vector_env_one_env_steps_per_second(benchmark):
    envs = gym.make_vec("Caresser-v0", num_envs=1, vectorization_mode="sync")
    actions = np.random.default_rng(1).integers(0, 7, (SINGLE_SYNC_STEPS, 1))
    steps = benchmark.pedantic(run_vector, args=(envs, actions), rounds=3, warmup_rounds=1)
    record(benchmark, "sync-1", steps)


@pytest.mark.benchmark(group="env-single")
def test_wrapped_env_steps_per_second(benchmark):
    env = gym.make("Caresser-v0")
    actions = np.random.default_rng(1).integers(0, 7, SINGLE_STEPS // 2).tolist()
    steps = benchmark.pedantic(run_single, args=(env, actions), rounds=3, warmup_rounds=1)
    record(benchmark, "wrapped", steps, baseline="sync-1")


@pytest.mark.benchmark(group="env-single")
def test_unwrapped_env_steps_per_second(benchmark):
    env = CaresserEnv()
    actions = np.random.default_rng(1).integers(0, 7, SINGLE_STEPS).tolist()
    steps = benchmark.pedantic(run_single, args=(env, actions), rounds=5, warmup_rounds=1)
    record(benchmark, "unwrapped", steps, target=TARGET_SINGLE, baseline="sync-1")
    if "wrapped" in _RESULTS and "unwrapped" in _RESULTS:
        benchmark.extra_info["ratio_vs_wrapped"] = round(
            _RESULTS["unwrapped"] / _RESULTS["wrapped"], 2
        )


# --- 1,024 environments ---------------------------------------------------------------------


@pytest.mark.benchmark(group="env-vector")
def test_sync_vector_env_1024_steps_per_second(benchmark):
    envs = gym.make_vec("Caresser-v0", num_envs=NUM_ENVS, vectorization_mode="sync")
    actions = np.random.default_rng(2).integers(0, 7, (VECTOR_SYNC_STEPS, NUM_ENVS))
    steps = benchmark.pedantic(run_vector, args=(envs, actions), rounds=3, warmup_rounds=1)
    record(benchmark, "sync-1024", steps)


@pytest.mark.benchmark(group="env-vector")
def test_native_vector_env_1024_steps_per_second(benchmark):
    envs = gym.make_vec("Caresser-v0", num_envs=NUM_ENVS)
    assert isinstance(envs, CaresserVectorEnv)
    actions = np.random.default_rng(2).integers(0, 7, (VECTOR_STEPS, NUM_ENVS))
    steps = benchmark.pedantic(run_vector, args=(envs, actions), rounds=10, warmup_rounds=1)
    record(benchmark, "native-1024", steps, target=TARGET_VECTOR, baseline="sync-1024")
