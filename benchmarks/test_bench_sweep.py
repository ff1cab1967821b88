"""Throughput of the sweep runner, and what one cell of each real kind costs (issue 12).

Group ``sweep-throughput``: cells per second of ``run_sweep`` (engine start-up included) for
1 and 2 workers on the local pool and on a local Ray,

* ``test_selftest_throughput[<engine>-<workers>]``: ``SELFTEST_CELLS`` selftest cells of a
  fixed CPU cost (``WORK`` rounds of SHA-256 each), against the same cells run one after the
  other in this process (``serial_s``, measured in the same test): ``speedup_vs_serial``;
* ``test_smoke_throughput[<engine>-<workers>]``: ``examples/sweeps/smoke.toml`` (both real
  kinds at tiny budgets; each worker pays its imports and JAX compilation once).

Group ``sweep-cell-cost``, ``test_cell_cost[<cell>]``: full-size cells of each real kind (a
study replication at the paper's defaults; benchmark cells at the grid's largest budgets), two
seeds in one fresh worker: the first cell pays the worker's imports and JAX compilation, the
second is the steady cost. Wall and CPU seconds of each, and the worker's peak resident memory:
what a cluster node needs per worker. (CPU seconds hold on a shared machine; wall seconds do
not.)

Throughput counts the whole call (engine start-up included) and the steady state (from the
first cell's end to the last's); ``load_average_1min`` says how busy the machine was.

Run::

    mkdir -p bench-results
    python -m pytest benchmarks/test_bench_sweep.py --benchmark-only \
        --benchmark-json=bench-results/sweep.json
"""

from __future__ import annotations

import importlib.util
import os
import time
from pathlib import Path

import pandas as pd
import pytest

from caresser_gym.sweep import load_results, parse_spec, run_sweep
from caresser_gym.sweep.kinds import execute_cell

SMOKE_RUN = os.environ.get("CARESSER_BENCHMARK_SMOKE") == "1"  # benchmarks/conftest.py
SMOKE = Path(__file__).resolve().parents[1] / "examples" / "sweeps" / "smoke.toml"
SELFTEST_CELLS = 4 if SMOKE_RUN else 40
WORK = 200_000  # SHA-256 rounds: about 0.1 s of one core per cell here
if SMOKE_RUN:  # nothing is timed: the same cells, a tenth of the cost (serially and in the sweep)
    WORK = 20_000
ENGINES = [
    pytest.param("local", 1, id="local-1"),
    pytest.param("local", 2, id="local-2"),
    pytest.param("ray", 1, id="ray-1", marks=pytest.mark.skipif(
        importlib.util.find_spec("ray") is None, reason="Ray is not installed"
    )),
    pytest.param("ray", 2, id="ray-2", marks=pytest.mark.skipif(
        importlib.util.find_spec("ray") is None, reason="Ray is not installed"
    )),
]  # fmt: skip


def _selftest_spec():
    return parse_spec(
        {"kind": "selftest", "replications": SELFTEST_CELLS, "params": {"work": WORK}}
    )


def _sweep(spec, out: Path, engine: str, workers: int):
    """Run a sweep once into a fresh directory; returns (report, timings table)."""
    report = run_sweep(spec, out, engine=engine, workers=workers, fresh=True, progress=False)
    assert report.failed == 0
    return report, load_results(out, timings=True)


def _throughput(benchmark, report, timings: pd.DataFrame, **extra) -> None:
    """Record cells per second over the whole call and in steady state (from the first cell's
    end to the last's: engine start-up and each worker's warm-up left out)."""
    finished = timings["finished_at"].sort_values().to_numpy()
    benchmark.extra_info.update(
        engine=report.engine,
        workers=report.workers,
        cells=report.ran,
        wall_s=round(report.seconds, 2),
        cells_per_s=round(report.cells_per_second, 3),
        first_cell_after_s=round(report.seconds - (finished[-1] - finished[0]), 2),
        steady_cells_per_s=round((len(finished) - 1) / (finished[-1] - finished[0]), 3),
        mean_cell_s=round(float(timings["seconds"].mean()), 3),
        mean_cell_cpu_s=round(float(timings["cpu_seconds"].mean()), 3),
        worker_peak_rss_mb=round(float(timings["worker_peak_rss_mb"].max()), 1),
        load_average_1min=round(os.getloadavg()[0], 2),
        **extra,
    )


@pytest.mark.benchmark(group="sweep-throughput")
@pytest.mark.parametrize(("engine", "workers"), ENGINES)
def test_selftest_throughput(benchmark, tmp_path, engine, workers):
    spec = _selftest_spec()
    began = time.perf_counter()
    for cell in spec.cells():  # the reference: the same cells, one after the other, here
        assert execute_cell(cell.kind, cell.params, cell.seed)["status"] == "ok"
    serial = time.perf_counter() - began
    report, timings = benchmark.pedantic(
        _sweep, args=(spec, tmp_path, engine, workers), rounds=1, iterations=1
    )
    _throughput(
        benchmark,
        report,
        timings,
        serial_s=round(serial, 2),
        serial_cells_per_s=round(SELFTEST_CELLS / serial, 3),
        speedup_vs_serial=round(serial / report.seconds, 3),
    )
    benchmark.extra_info["steady_speedup_vs_serial"] = round(
        benchmark.extra_info["steady_cells_per_s"] * serial / SELFTEST_CELLS, 3
    )


@pytest.mark.benchmark(group="sweep-throughput")
@pytest.mark.parametrize(("engine", "workers"), ENGINES[:1] if SMOKE_RUN else ENGINES)
def test_smoke_throughput(benchmark, tmp_path, engine, workers):
    report, timings = benchmark.pedantic(
        _sweep, args=(SMOKE, tmp_path, engine, workers), rounds=1, iterations=1
    )
    per_kind = timings.groupby("job")["seconds"].agg(["mean", "max"]).round(2)
    _throughput(
        benchmark,
        report,
        timings,
        **{f"{job}_cell_s_mean": row["mean"] for job, row in per_kind.iterrows()},
    )


CELLS = {
    "study-replication": {"kind": "study-replication"},
    "mce_irl-300": {"kind": "benchmark-cell", "params": {"method": "mce_irl", "budget": 300}},
    **{
        f"{method}-50000": {
            "kind": "benchmark-cell",
            "params": {"method": method, "budget": 50_000},
        }
        for method in ("q_learning", "ppo", "a2c", "dqn")
    },
}
"""One full-size cell of each kind: the paper's study, the benchmark grid's largest budgets."""
if SMOKE_RUN:
    # The same kinds at smoke.toml's budgets. The benchmark cells play FrozenLake: on the
    # bundled patient a fresh worker's first cell spends seconds loading it (pgmpy's imports,
    # its BIF files), which test_smoke_throughput's cells on that patient already do; the
    # worker, its two seeds and the timings read from them are the same whatever the task.
    CELLS = {
        "study-replication": {
            "kind": "study-replication",
            "params": {"mci": 2, "mild_dementia": 0, "sessions": 3, "epochs": 1, "runs": 20},
        },
        "mce_irl-10": {
            "kind": "benchmark-cell",
            "params": {"task": "frozenlake", "method": "mce_irl", "budget": 10},
        },
        **{
            f"{method}-1000": {
                "kind": "benchmark-cell",
                "params": {"task": "frozenlake", "method": method, "budget": 1_000},
            }
            for method in ("q_learning", "ppo", "a2c", "dqn")
        },
    }


@pytest.mark.benchmark(group="sweep-cell-cost")
@pytest.mark.parametrize("name", list(CELLS))
def test_cell_cost(benchmark, tmp_path, name):
    if name[:3] in ("ppo", "a2c", "dqn") and importlib.util.find_spec("stable_baselines3") is None:
        pytest.skip('stable-baselines3 is not installed (pip install "caresser-gym[rl]")')
    # Two seeds in one fresh worker: the first cell pays the imports and JAX compilation.
    spec = parse_spec(CELLS[name] | {"seeds": [0, 1]})
    report, timings = benchmark.pedantic(
        _sweep, args=(spec, tmp_path, "local", 1), rounds=1, iterations=1
    )
    cold, warm = timings.sort_values("cell_id").to_dict(orient="records")
    benchmark.extra_info.update(
        cell=name,
        first_cell_s=round(cold["seconds"], 2),
        next_cell_s=round(warm["seconds"], 2),
        first_cell_cpu_s=round(cold["cpu_seconds"], 2),
        next_cell_cpu_s=round(warm["cpu_seconds"], 2),
        worker_peak_rss_mb=round(max(cold["worker_peak_rss_mb"], warm["worker_peak_rss_mb"]), 1),
        wall_s_with_worker_start=round(report.seconds, 2),
        load_average_1min=round(os.getloadavg()[0], 2),
    )
