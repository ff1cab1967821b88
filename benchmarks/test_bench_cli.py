"""Start-up of the ``caresser`` command: a second ``caresser learn`` process against the first
(issue 14: JAX's persistent compilation cache, :mod:`caresser_gym._jax`).

Group ``cli-learn``, the same command (MCE-IRL + value iteration on 50 GOAL episodes of the
bundled patient), each round a new process:

* ``test_first_learn_process``: with an empty compilation cache (a fresh directory each
  round), so it compiles every XLA program, as the first ``caresser learn`` on a machine does;
* ``test_second_learn_process``: with the cache the first process filled (target: at most 40%
  of the first's wall time); ``extra_info["ratio_vs_first"]`` is the ratio of the medians,
  measured in the same run;
* ``test_learn_process_without_cache``: ``caresser --no-jax-cache learn``, for reference (it
  compiles everything, and does not write the cache).

``extra_info`` also holds the processes' median CPU seconds (user + system, from
``getrusage``), which a busy machine inflates less than wall time.

Run::

    python -m pytest benchmarks/test_bench_cli.py --benchmark-only
"""

from __future__ import annotations

import os
import resource
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TARGET_RATIO = 0.40
EPISODES = 50
_RESULTS: dict[str, float] = {}
_CPU: dict[str, list[float]] = {}
SMOKE = os.environ.get("CARESSER_BENCHMARK_SMOKE") == "1"  # benchmarks/conftest.py
_SMOKE_FIRST_CACHE: list[Path] = []
"""In a smoke run, the cache that test_first_learn_process filled (kept for warm_cache)."""


def cli_env(cache: Path) -> dict[str, str]:
    """The environment of a `caresser` process: this checkout first, the cache in ``cache``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    env.pop("CARESSER_JAX_CACHE", None)
    env["CARESSER_JAX_CACHE_DIR"] = str(cache)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    return env


def caresser(args: list[str], cwd: Path, cache: Path, cpu: list[float] | None = None) -> None:
    """Run ``python -m caresser_gym.cli ARGS`` to completion; append its CPU seconds."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    done = subprocess.run(
        [sys.executable, "-m", "caresser_gym.cli", *args],
        cwd=cwd,
        env=cli_env(cache),
        capture_output=True,
        text=True,
        timeout=600,
    )
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    assert done.returncode == 0, done.stderr[-3000:]
    if cpu is not None:
        cpu.append(
            after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime,
        )


LEARN = ["learn", "--episodes", "episodes.csv", "--out", "learned"]


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """A directory with GOAL episodes of the bundled patient (simulating compiles nothing)."""
    folder = tmp_path_factory.mktemp("cli")
    simulate = ["simulate", "--episodes", str(EPISODES), "--out", "episodes.csv"]
    caresser(simulate, folder, folder / "unused-cache")
    return folder


@pytest.fixture(scope="module")
def warm_cache(workdir):
    """A cache directory filled by one `caresser learn` process.

    In a smoke run it is the cache that test_first_learn_process's one process filled, when
    that test ran: the same command with an empty cache, so a second one would only repeat it.
    """
    if _SMOKE_FIRST_CACHE:
        return _SMOKE_FIRST_CACHE[0]
    cache = workdir / "warm-cache"
    caresser(LEARN, workdir, cache)
    assert any(cache.iterdir())
    return cache


def median(values: list[float]) -> float:
    ordered = sorted(values)
    middle = len(ordered) // 2
    return ordered[middle] if len(ordered) % 2 else (ordered[middle - 1] + ordered[middle]) / 2


def record(benchmark, name: str) -> None:
    info = {"episodes": EPISODES, "median_cpu_s": round(median(_CPU[name]), 2)}
    if benchmark.stats is not None:  # None under --benchmark-disable (a smoke run)
        _RESULTS[name] = float(benchmark.stats["median"])
        info["median_wall_s"] = round(_RESULTS[name], 2)
    benchmark.extra_info.update(info)


@pytest.mark.benchmark(group="cli-learn")
def test_first_learn_process(benchmark, workdir):
    caches: list[Path] = []

    def fresh_cache():
        caches.append(Path(tempfile.mkdtemp(prefix="cold-cache-", dir=workdir)))
        return (caches[-1],), {}

    cpu = _CPU.setdefault("first", [])
    benchmark.pedantic(
        lambda cache: caresser(LEARN, workdir, cache, cpu),
        setup=fresh_cache,
        rounds=3,
        iterations=1,
    )
    record(benchmark, "first")
    assert all(any(cache.iterdir()) for cache in caches)  # each one wrote its programs
    if SMOKE:  # one round: its cache is the warm cache of the next tests
        _SMOKE_FIRST_CACHE[:] = caches
        return
    for cache in caches:
        shutil.rmtree(cache)


@pytest.mark.benchmark(group="cli-learn")
def test_second_learn_process(benchmark, workdir, warm_cache):
    cpu = _CPU.setdefault("second", [])
    benchmark.pedantic(lambda: caresser(LEARN, workdir, warm_cache, cpu), rounds=5, iterations=1)
    record(benchmark, "second")
    if "first" in _CPU:
        benchmark.extra_info["cpu_ratio_vs_first"] = round(
            median(_CPU["second"]) / median(_CPU["first"]), 3
        )
    if "first" in _RESULTS and "second" in _RESULTS:
        ratio = _RESULTS["second"] / _RESULTS["first"]
        benchmark.extra_info.update(
            ratio_vs_first=round(ratio, 3),
            target_ratio=TARGET_RATIO,
            meets_target=ratio <= TARGET_RATIO,
        )


@pytest.mark.benchmark(group="cli-learn")
def test_learn_process_without_cache(benchmark, workdir, warm_cache):
    cpu = _CPU.setdefault("no-cache", [])
    entries = sorted(p.name for p in warm_cache.iterdir())
    benchmark.pedantic(
        lambda: caresser(["--no-jax-cache", *LEARN], workdir, warm_cache, cpu),
        rounds=3,
        iterations=1,
    )
    record(benchmark, "no-cache")
    assert sorted(p.name for p in warm_cache.iterdir()) == entries  # nothing written
