"""Engines: where the cells run. Both take cells and yield each one's outcome as it finishes.

* :class:`LocalEngine` (the default): a pool of ``workers`` processes on this machine
  (``concurrent.futures.ProcessPoolExecutor`` with the *spawn* start method: JAX is not
  fork-safe, and a fresh interpreter per worker imports only what its cells need).
* :class:`RayEngine`: Ray tasks of one CPU each, on a local Ray instance of ``workers`` CPUs,
  or on an existing cluster when given its ``address`` (``ray start --head`` prints it). Ray is
  the optional extra ``distributed``; it is imported only here, only when asked for.

Both engines give the workers the same environment, :data:`WORKER_ENVIRONMENT` (one thread for
BLAS and for XLA's Eigen kernels per worker: cells run side by side, so threads inside a cell
only oversubscribe the cores, and a fixed thread count keeps floating-point results the same on
every engine). At most ``2 x workers`` cells are in flight; the rest wait in the driver, so a
large grid costs no memory up front and an interrupt cancels it at once.
"""

from __future__ import annotations

import concurrent.futures as futures
import contextlib
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Iterable, Iterator
from typing import Any

from caresser_gym.sweep.kinds import execute_cell
from caresser_gym.sweep.spec import Cell

ENGINES = ("local", "ray")
RAY_INSTALL_HINT = 'pip install "caresser-gym[distributed]"'

WORKER_ENVIRONMENT = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false",
}
"""Environment variables of every worker (a variable the user has set is kept as set).

XLA's Eigen kernels run on one thread with ``--xla_cpu_multi_thread_eigen=false``. XLA aborts
at an unknown ``--`` flag but ignores a word without the dashes: TensorFlow's
``intra_op_parallelism_threads=1``, once written here, set nothing."""

Outcome = dict[str, Any]


def worker_environment() -> dict[str, str]:
    """:data:`WORKER_ENVIRONMENT` with the caller's own settings of those variables kept."""
    return {name: os.environ.get(name, value) for name, value in WORKER_ENVIRONMENT.items()}


def available_cpus() -> int:
    """The CPUs this process may use (its affinity mask where the system has one)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def check_workers(workers: Any) -> int | None:
    """``workers`` as a positive int (None stays None: the engine's default).

    Raises:
      ValueError: not a positive integer.
    """
    if workers is None:
        return None
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"--workers must be a positive integer, got {workers!r}")
    return workers


class WorkerDied(RuntimeError):
    """A local worker process died (killed, or out of memory) while running cells."""


# --- local ------------------------------------------------------------------------------------


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)  # the driver died (e.g. kill -9): stop at once rather than finish a cell


def _init_local_worker(parent: int) -> None:
    # Ctrl-C in a terminal reaches the whole process group; only the driver handles it (and
    # then stops the workers), so workers print no tracebacks.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


@contextlib.contextmanager
def _environment(values: dict[str, str]) -> Iterator[None]:
    """Set environment variables for the body (spawned children inherit them)."""
    saved = {name: os.environ.get(name) for name in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


class LocalEngine:
    """A process pool on this machine.

    Args:
      workers: processes (default: the CPUs available).
    """

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = check_workers(workers) or available_cpus()
        self._pool: futures.ProcessPoolExecutor | None = None
        self._env = contextlib.ExitStack()

    def __enter__(self) -> LocalEngine:
        # Workers are spawned on the first submissions and read the environment then, so it
        # stays set until the engine closes.
        self._env.enter_context(_environment(worker_environment()))
        self._pool = futures.ProcessPoolExecutor(
            self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_local_worker,
            initargs=(os.getpid(),),
        )
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        pool, self._pool = self._pool, None
        try:
            if pool is not None and exc_type is not None:
                # Interrupted or failed: stop the cells in flight now instead of waiting.
                for process in list(getattr(pool, "_processes", {}).values()):
                    process.terminate()
                pool.shutdown(wait=True, cancel_futures=True)
            elif pool is not None:
                pool.shutdown(wait=True)
        finally:
            self._env.close()

    def run(self, cells: Iterable[Cell]) -> Iterator[tuple[Cell, Outcome]]:
        """Run the cells; yield ``(cell, outcome)`` as each finishes (any order).

        Raises:
          WorkerDied: a worker process died; the cells in flight are named.
        """
        if self._pool is None:
            raise RuntimeError("use the engine in a with statement")
        queue, running = iter(cells), {}

        def fill() -> None:
            while len(running) < 2 * self.workers:
                cell = next(queue, None)
                if cell is None:
                    return
                running[self._pool.submit(execute_cell, cell.kind, cell.params, cell.seed)] = cell

        try:
            fill()
            while running:
                done, _ = futures.wait(running, return_when=futures.FIRST_COMPLETED)
                for future in sorted(done, key=lambda f: running[f].id):
                    outcome = future.result()
                    yield running.pop(future), outcome
                fill()
        except futures.process.BrokenProcessPool:
            ids = sorted(c.id for c in running.values())
            raise WorkerDied(
                f"a worker process died (killed, or out of memory?) while cells {ids} were in "
                "flight; finished cells are saved: rerun the same command to resume"
            ) from None


# --- Ray --------------------------------------------------------------------------------------


def import_ray():
    """The ``ray`` module, or a one-line ``ValueError`` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ValueError(
            f"--engine ray needs Ray, which is not installed: {RAY_INSTALL_HINT}"
        ) from None
    return ray


def _one_line(err: BaseException, limit: int = 500) -> str:
    text = " ".join(str(err).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


class RayEngine:
    """Ray tasks of one CPU each.

    Args:
      workers: without ``address``, the CPUs of the local Ray instance (default: the CPUs
        available); with one, the most cells in flight (default: the cluster's CPUs).
      address: an existing cluster (``"auto"``, ``"10.0.0.1:6379"``, ``"ray://host:10001"``);
        None starts a local instance for the sweep and stops it at the end. A Ray already
        initialised in this process is used as it is.
      init_kwargs: more ``ray.init`` arguments (e.g. ``runtime_env={"py_modules": [...]}``
        to ship a source checkout to a cluster); a ``runtime_env``'s ``env_vars`` are added to
        :data:`WORKER_ENVIRONMENT`.
    """

    name = "ray"

    def __init__(
        self,
        workers: int | None = None,
        address: str | None = None,
        init_kwargs: dict[str, Any] | None = None,
    ) -> None:
        self._ray = import_ray()
        self.workers = check_workers(workers)
        self.address = address
        self.init_kwargs = dict(init_kwargs or {})
        self._started = False
        self._remote = None
        self._running: dict[Any, Cell] = {}

    def __enter__(self) -> RayEngine:
        ray = self._ray
        if not ray.is_initialized():
            extra = dict(self.init_kwargs)
            runtime_env = dict(extra.pop("runtime_env", None) or {})
            runtime_env["env_vars"] = worker_environment() | runtime_env.get("env_vars", {})
            kwargs: dict[str, Any] = {
                "include_dashboard": False,
                "logging_level": "ERROR",
                "runtime_env": runtime_env,
            }
            if self.address is None:
                kwargs |= {"address": "local", "num_cpus": self.workers or available_cpus()}
            else:
                kwargs["address"] = self.address
            ray.init(**(kwargs | extra))
            self._started = True
        if self.workers is None:
            self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._remote = ray.remote(num_cpus=1)(execute_cell)
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        ray = self._ray
        try:
            if exc_type is not None:
                for ref in self._running:
                    with contextlib.suppress(Exception):
                        ray.cancel(ref, force=True)
        finally:
            self._running = {}
            if self._started:
                ray.shutdown()
                self._started = False

    def run(self, cells: Iterable[Cell]) -> Iterator[tuple[Cell, Outcome]]:
        """Run the cells; yield ``(cell, outcome)`` as each finishes (any order). A task that
        Ray itself could not run (its worker died after Ray's retries) is a failed cell."""
        if self._remote is None:
            raise RuntimeError("use the engine in a with statement")
        ray, queue, running = self._ray, iter(cells), self._running

        def fill() -> None:
            while len(running) < 2 * self.workers:
                cell = next(queue, None)
                if cell is None:
                    return
                running[self._remote.remote(cell.kind, cell.params, cell.seed)] = cell

        fill()
        while running:
            done, _ = ray.wait(list(running), num_returns=1)
            for ref in done:
                cell = running.pop(ref)
                try:
                    outcome = ray.get(ref)
                except (ray.exceptions.RayError, OSError) as err:
                    outcome = {
                        "status": "error",
                        "error_type": type(err).__name__,
                        "error_message": _one_line(err),
                        "traceback": str(err),
                        "seconds": 0.0,
                        "cpu_seconds": None,
                        "worker_peak_rss_mb": 0.0,
                    }
                yield cell, outcome
            fill()


def make_engine(
    engine: str,
    workers: int | None = None,
    address: str | None = None,
    ray_init_kwargs: dict[str, Any] | None = None,
):
    """The engine called ``engine`` ("local" or "ray").

    Raises:
      ValueError: an unknown engine, ``address`` without Ray, or Ray not installed.
    """
    if engine not in ENGINES:
        raise ValueError(f"--engine must be one of {list(ENGINES)}, got {engine!r}")
    if engine == "local":
        if address is not None:
            raise ValueError(f"--address {address!r} needs --engine ray")
        return LocalEngine(workers)
    return RayEngine(workers, address, ray_init_kwargs)


__all__ = [
    "ENGINES",
    "RAY_INSTALL_HINT",
    "WORKER_ENVIRONMENT",
    "LocalEngine",
    "RayEngine",
    "WorkerDied",
    "available_cpus",
    "import_ray",
    "make_engine",
]
