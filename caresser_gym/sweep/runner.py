"""Run a sweep: check the spec and the directory, run the unfinished cells, summarise.

:func:`run_sweep` is what ``caresser sweep`` calls, and what other commands call with a spec
they build (``parse_spec({...})``). The order of events:

1. the spec is validated (every cell's parameters checked by its job kind), and the engine's
   requirements (Ray installed) before the directory is touched;
2. the directory is locked, checked against the spec's hash (a changed spec is refused;
   ``fresh`` clears a directory a sweep created), and its finished cells are loaded;
3. the other cells run on the engine, each row saved atomically as its cell finishes;
4. the summary (mean and 95% CI per group) is written to ``summary.csv`` and ``summary.md``.

An interrupt (Ctrl-C) stops the workers and propagates as ``KeyboardInterrupt``; every
finished cell is saved, and the same call resumes.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import sys
import time
from pathlib import Path
from typing import Any

import pandas as pd

from caresser_gym.records.io import atomic_path, check_output_dir
from caresser_gym.records.lock import acquire
from caresser_gym.sweep.engines import make_engine
from caresser_gym.sweep.results import (
    RESULTS,
    SUMMARY_CSV,
    SUMMARY_MD,
    SweepStore,
    check_directory,
    load_results,
)
from caresser_gym.sweep.spec import SweepSpec, read_spec
from caresser_gym.sweep.summary import summarise_results, summary_markdown


@dataclasses.dataclass(frozen=True)
class SweepReport:
    """What a call of :func:`run_sweep` did.

    Attributes:
      folder: the sweep directory.
      spec: the spec.
      cells: cells in the sweep.
      skipped: cells finished by an earlier run.
      ran: cells run by this call.
      failed: cells whose row records an error (after this call).
      seconds: wall-clock time of this call's cells.
      engine, workers: where they ran.
      summary: the summary table (also in ``summary.csv``).
    """

    folder: Path
    spec: SweepSpec
    cells: int
    skipped: int
    ran: int
    failed: int
    seconds: float
    engine: str
    workers: int
    summary: pd.DataFrame

    @property
    def cells_per_second(self) -> float:
        return self.ran / self.seconds if self.seconds > 0 else float("nan")


def run_sweep(
    spec: SweepSpec | str | os.PathLike,
    out: str | os.PathLike,
    *,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
    fresh: bool = False,
    progress: bool = True,
    ray_init_kwargs: dict[str, Any] | None = None,
) -> SweepReport:
    """Run (or resume) a sweep into ``out``.

    Args:
      spec: a :class:`SweepSpec` or the path of a TOML spec.
      out: the sweep directory (created if missing).
      engine: ``"local"`` (a process pool) or ``"ray"``.
      workers: processes (local), CPUs of the local Ray instance, or cells in flight on a
        cluster; default: the CPUs available (the cluster's CPUs with ``address``).
      address: a Ray cluster to join (``engine="ray"`` only).
      fresh: delete the directory's earlier results first (only in a sweep directory).
      progress: show a progress bar on stderr.
      ray_init_kwargs: more ``ray.init`` arguments.

    Returns:
      A :class:`SweepReport`.

    Raises:
      ValueError: a bad spec, engine, directory or worker count; a changed spec; Ray missing
        for ``engine="ray"``.
      caresser_gym.records.lock.LockHeld: another process (named) is writing the directory.
      KeyboardInterrupt: interrupted; finished cells are saved.
    """
    from tqdm import tqdm

    spec_text = None
    if not isinstance(spec, SweepSpec):
        spec, spec_text = read_spec(spec)
    runner = make_engine(engine, workers, address, ray_init_kwargs)  # checks Ray is there
    folder = check_output_dir(out, "--out")  # '' is refused, not the current directory
    check_directory(folder, fresh=fresh)
    folder.mkdir(parents=True, exist_ok=True)
    with acquire(folder):
        store = SweepStore(folder, spec)
        store.open(fresh=fresh, spec_text=spec_text)
        cells = spec.cells()
        done = store.finished
        # Relative path parameters resolved against this directory, wherever it now lives.
        pending = [cell.in_folder(folder) for cell in cells if cell.id not in done]
        began = time.perf_counter()
        with (
            tqdm(
                total=len(cells),
                initial=len(cells) - len(pending),
                desc=f"sweep {' + '.join(spec.kinds)}",
                unit="cell",
                disable=not progress,
                file=sys.stderr,
                dynamic_ncols=True,
            ) as bar,
            runner if pending else contextlib.nullcontext(),
        ):
            failed_now = 0
            for cell, outcome in runner.run(pending) if pending else ():
                if store.record(cell, outcome, runner.name)["status"] != "ok":
                    failed_now += 1
                    bar.set_postfix(failed=failed_now, refresh=False)
                bar.update(1)
        seconds = time.perf_counter() - began
        summary = write_summary(folder, spec)
        failed = sum(row.get("status") != "ok" for row in store.rows.values())
    return SweepReport(
        folder=folder,
        spec=spec,
        cells=len(cells),
        skipped=len(cells) - len(pending),
        ran=len(pending),
        failed=failed,
        seconds=seconds,
        engine=runner.name,
        workers=int(runner.workers or 0),
        summary=summary,
    )


def write_summary(folder: str | os.PathLike, spec: SweepSpec) -> pd.DataFrame:
    """Summarise ``results.csv`` into ``summary.csv`` and ``summary.md``; returns the table."""
    folder = Path(folder)
    if (folder / RESULTS).is_file():
        # Blocks that differ only in a fixed parameter are different settings: separate groups
        # (group_by pools over grid parameters only; a fixed one to pool over goes in the grid).
        split = spec.block_names
        results = load_results(folder, parameters=bool(split))
        # with parameters, every one a cell received is a column too, never a metric
        given = {n for b in spec.blocks for n in b.job.defaults() | b.params} if split else set()
        group_by = [*(["job"] if len(spec.kinds) > 1 else []), *spec.group_by, *split]
        summary = summarise_results(
            results, group_by, parameters=[*spec.grid_names, *given], metrics=spec.metrics
        )
    else:
        summary = summarise_results(
            pd.DataFrame({"status": []}), [], parameters=spec.grid_names, metrics=spec.metrics
        )
    with atomic_path(folder / SUMMARY_CSV) as tmp:
        summary.to_csv(tmp, index=False)
    title = f"Sweep summary: {spec.title}"
    with atomic_path(folder / SUMMARY_MD) as tmp:
        tmp.write_text(summary_markdown(summary, title), encoding="utf-8")
    return summary


__all__ = ["SweepReport", "run_sweep", "write_summary"]
