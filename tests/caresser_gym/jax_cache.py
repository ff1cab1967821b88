"""One JAX compilation cache for a whole pytest run: every worker and every process they start.

Used by the tests (``tests/conftest.py``) and by the benchmarks' smoke mode
(``benchmarks/conftest.py``), which the README's test command runs in one session (``pytest
tests benchmarks --benchmark-disable``), so that the smoke benchmarks read what the tests
compiled. Both run many processes (the
pytest-xdist workers, and the commands, examples, app servers and sweep workers that the tests
start) that compile the same small programs; with one cache, each program is compiled once.

:func:`share_compilation_cache` points JAX at the directory through its upper-case environment
variables, which JAX reads when it is imported and which every process started from this one
inherits, so it must run before anything imports JAX (if a plugin did, it updates
``jax.config`` as well). It keeps every program: ours compile in well under JAX's default
minimum of a second. A cache that JAX was given takes precedence over caresser_gym's own
(``caresser_gym/_jax.py``), and ``CARESSER_JAX_CACHE_DIR`` is set too, so the package's code
uses the same directory.

The directory is ``$CARESSER_TEST_JAX_CACHE_DIR`` when that is set: pytest's first process (the
xdist controller) creates a temporary one, sets the variable for its workers and removes the
directory when it exits; a developer may set it to a directory of their own to keep the
compiled programs from one run to the next (it is then never removed).

Every process runs with the sweep workers' thread settings (one thread for BLAS and for XLA's
Eigen kernels, ``caresser_gym.sweep.engines.WORKER_ENVIRONMENT``; a variable already set is
kept). XLA_FLAGS are part of a compiled program's cache key: with one setting for all, a
program compiled by a test is read from the cache by the sweep and study workers, the commands
and the examples that the tests start, and the other way round (in the benchmarks' smoke mode,
test_bench_sweep.py's workers read what test_bench_irl_vs_rl.py compiled: 52.8 s of CPU to
32.9 s for the two files). With as many test processes as cores, one thread each is also what
the cores can run.

XLA compiles with most of its optimisations off (``jax_disable_most_optimizations``;
``CARESSER_TEST_JAX_OPTIMIZE=1`` turns them back on): these runs spend most of their JAX time
compiling small programs that then run for milliseconds, and XLA's optimisation passes (LLVM's
above all) are most of each compilation. The optimisations change how fast a program runs and,
in the last bits, what it computes: a float32 result may differ by an ulp between the two
(seen in one test, 1.9e-7 relative), so tests compare floats to tolerances, not bit for bit,
unless both sides run the same program. Timed benchmark runs (``pytest benchmarks --benchmark-only``) do not call
this: they run the optimised programs.
"""

from __future__ import annotations

import atexit
import os
import shutil
import sys
import tempfile

CACHE_DIR_ENV = "CARESSER_TEST_JAX_CACHE_DIR"
OPTIMIZE_ENV = "CARESSER_TEST_JAX_OPTIMIZE"
_KEEP_EVERY_PROGRAM = {
    "jax_persistent_cache_min_compile_time_secs": 0.0,
    "jax_persistent_cache_min_entry_size_bytes": -1,
}


def shared_cache_dir() -> str:
    """The run's cache directory: inherited (or the developer's), else a new temporary one
    that this process removes when it exits."""
    inherited = os.environ.get(CACHE_DIR_ENV, "").strip()
    if inherited:
        os.makedirs(inherited, exist_ok=True)
        return inherited
    directory = tempfile.mkdtemp(prefix="caresser-test-jax-cache-")
    os.environ[CACHE_DIR_ENV] = directory
    atexit.register(shutil.rmtree, directory, ignore_errors=True)
    return directory


def share_compilation_cache() -> str:
    """Point JAX, in this process and every process it starts, at :func:`shared_cache_dir`,
    keeping every program, compiling quickly, with the sweep workers' threads (see the module's
    docstring); the directory."""
    directory = shared_cache_dir()
    options = {
        "jax_compilation_cache_dir": directory,
        **_KEEP_EVERY_PROGRAM,
        "jax_disable_most_optimizations": os.environ.get(OPTIMIZE_ENV, "").strip() != "1",
    }
    os.environ["CARESSER_JAX_CACHE_DIR"] = directory
    for option, value in options.items():
        os.environ[option.upper()] = str(value)
    from caresser_gym.sweep.engines import worker_environment  # imports no JAX

    for name, value in worker_environment().items():
        os.environ.setdefault(name, value)
    if "jax" in sys.modules:  # a plugin imported JAX first: it has read its variables already
        for option, value in options.items():
            sys.modules["jax"].config.update(option, value)
    return directory
