"""``caresser study``: the replicated study in simulation, run by the sweep runner.

:func:`run_replicated_study` makes one ``study-replication`` cell per replication (seeds ``0..N-1``, each a
pure function of its seed, the world and the variants), runs them on the local process pool or
Ray (:func:`caresser_gym.sweep.runner.run_sweep`: resumable, a progress bar) and then writes::

    DIR/study.json          measures (mean, 95% CI over replications, the paper's value),
                            the paper's tests per hypothesis (computed from the two tables
                            below: :func:`retest_study` recomputes them), every variant (schema:
                            caresser_gym/data/study.schema.json)
    DIR/sessions.csv        replication x variant x patient x robot session
    DIR/therapist.csv       replication x patient x therapist session
    DIR/policies.npz        (R, P, N, S) greedy levels and expected visits: Fig. 12's policies
    DIR/figures/*.png       Figs. 8, 9a, 9b, 11 and 12
    DIR/sweep/              the sweep directory (results.csv: one row per replication)
    DIR/sweep/replications/ each replication's raw tables, as its cell wrote them
    DIR/study-folder.json   the marker: DIR is a study directory (format caresser-study/1)

A study directory is owned the way a run directory is (:mod:`caresser_gym.records.folders`):
``caresser study`` writes only into a new or empty directory or one with its marker, resumes
one whose sweep has the same spec, and ``--fresh`` deletes only the entries above (a user's
other files stay). The spec names the raw tables' folder relative to the sweep directory
(``tables = "replications"``), so a study directory that is moved, copied or restored from a
backup resumes where it is.

Studies of earlier versions (no marker, the raw tables in ``DIR/replications`` and their
absolute path in the sweep's spec) are taken over once, when ``caresser study`` is run on them
with their settings: the marker is written, ``DIR/replications`` moved to
``DIR/sweep/replications`` and the sweep's recorded spec made relative
(:func:`adopt_earlier_study`). Nothing else changes: every finished replication is kept.

The cells' kind is :mod:`caresser_gym.studies.kinds`'s; the sweep core runs them without
knowing what they compute.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from caresser_gym.loop.caresser import CaresserConfig
from caresser_gym.patients.virtual import STUDY_SIZE
from caresser_gym.patients.world import world_factory
from caresser_gym.records.folders import FolderKind, claim
from caresser_gym.records.io import (
    atomic_path,
    check_output_dir,
    parse_json,
    read_csv_strings,
    read_json,
    read_text,
    write_json_atomic,
)
from caresser_gym.records.lock import acquire
from caresser_gym.studies.kinds import (
    _GOAL_FIELDS,
    _LEARNING_FIELDS,
    _LOOP_FIELDS,
    replication_folder,
)
from caresser_gym.studies.replication import (
    DEFAULT_VARIANTS,
    DEFAULT_WORLD,
    retest,
    study_result,
    variants_named,
)
from caresser_gym.sweep.engines import available_cpus
from caresser_gym.sweep.results import FORMAT as SWEEP_FORMAT
from caresser_gym.sweep.results import MARKER, check_directory, load_results
from caresser_gym.sweep.runner import run_sweep
from caresser_gym.sweep.spec import parse_spec

if TYPE_CHECKING:
    from caresser_gym.figures import FigureOutput

STUDY_FORMAT = "caresser-study/1"
SWEEP_DIR = "sweep"
TABLES = "replications"
"""The raw tables' folder, relative to the sweep directory (the spec's ``tables``)."""
STUDY_DIRECTORY = FolderKind(
    what="study directory",
    marker="study-folder.json",
    format=STUDY_FORMAT,
    schema="study-folder",
    owned=(
        "study-folder.json",
        "study.json",
        "sessions.csv",
        "therapist.csv",
        "policies.npz",
        "figures",
        SWEEP_DIR,
        TABLES,  # an earlier version's raw tables, beside the sweep
    ),
    command="caresser study",
)
"""What makes a directory a study directory, and what ``--fresh`` may delete there."""

QUICK_SIZE = {"mci": 4, "mild_dementia": 4}
"""``--quick``: a reduced cohort for smoke runs (every session and test still runs)."""
DEFAULT_REPLICATIONS = 20
"""``caresser study``'s replications when none are given."""
QUICK_REPLICATIONS = 3
"""``--quick``'s replications when none are given: the fewest whose CIs print at all."""

VARIANT_CPU_SECONDS = {
    "caresser": 3.90,
    "frozen": 1.92,
    "literal": 3.79,
    "dirichlet": 3.87,
    "acting": 4.91,
    "corrections": 3.30,
    "hybrid": 3.71,
    "timing": 6.44,
}
"""Seconds of one replication of each variant for the study's 22 patients, as measured by the
20-replication study of the calibrated world (``docs/study/worlds/calibrated/study.json``,
``timing``: a 2-core AMD EPYC, 2 workers, nothing else running). ``timing`` was measured on
the same machine in the calibrated world's timing study (``docs/study/timing/calibrated/
study.json``: 7.02 s against caresser's 4.25 s in the same cells, with another study ending
beside it) and scaled by caresser's seconds here. For :func:`expected_seconds` only: another
machine, world or load takes other times."""
THERAPIST_PHASE_SECONDS = 1.06
"""The same study's seconds per replication outside the variants (cohort, therapist phase)."""
STARTUP_SECONDS = 15.0
"""A worker's imports and JAX's first compilations (a cold cache takes longer)."""


def expected_seconds(
    replications: int, variants: Sequence[str], size: dict[str, int], workers: int
) -> float:
    """A rough expected wall time of a study: the replications in rounds of ``workers``, each
    replication the measured seconds of its variants (:data:`VARIANT_CPU_SECONDS`; an unknown
    variant as the slowest) scaled by its patients, plus :data:`STARTUP_SECONDS`. What it does
    not guarantee: the constants are one machine's, in one world; a busy machine, a slower
    world (``MODULE:FACTORY``) or a cold compilation cache take longer."""
    slowest = max(VARIANT_CPU_SECONDS.values())
    per_patient = (
        THERAPIST_PHASE_SECONDS + sum(VARIANT_CPU_SECONDS.get(v, slowest) for v in variants)
    ) / sum(STUDY_SIZE.values())
    rounds = -(-replications // max(1, min(workers, replications)))
    return STARTUP_SECONDS + rounds * per_patient * sum(size.values())


@dataclasses.dataclass(frozen=True)
class StudyReport:
    """What :func:`run_replicated_study` did.

    Attributes:
        folder: the study directory; study: ``study.json``'s content.
        ran, skipped, failed: replications run now, finished before, failed.
        seconds: wall-clock seconds of this call's replications.
    """

    folder: Path
    study: dict[str, Any]
    ran: int
    skipped: int
    failed: int
    seconds: float


def _config_params(config: CaresserConfig) -> dict[str, Any]:
    """The fields of ``config`` that differ from the defaults, as study-replication
    parameters."""
    values = {
        **{k: getattr(config, k) for k in _LOOP_FIELDS},
        **{k: getattr(config.goal, k) for k in _GOAL_FIELDS},
        **{k: getattr(config.learning, k) for k in _LEARNING_FIELDS},
    }
    defaults = {**_LOOP_FIELDS, **_GOAL_FIELDS, **_LEARNING_FIELDS}
    return {k: v for k, v in values.items() if v != defaults[k].default}


def study_spec(
    replications: int,
    *,
    world: str,
    variants: Sequence[str],
    size: dict[str, int],
    config: CaresserConfig,
    tables: str = TABLES,
):
    """The sweep spec of a study: one ``study-replication`` cell per replication, its raw
    tables in ``tables`` (relative to the sweep directory)."""
    if not isinstance(replications, int) or isinstance(replications, bool) or replications < 2:
        raise ValueError(
            f"replications must be an int >= 2 (a confidence interval needs two), got "
            f"{replications!r}"
        )
    names = list(variants_named(variants))
    params = {
        "world": world,
        "variants": ",".join(names),
        "mci": size["mci"],
        "mild_dementia": size["mild_dementia"],
        "tables": tables,
        **_config_params(config),
    }
    metrics = [f"{v}.{m}" for v in names for m in ("robot_sd", "agreement_change", "rating_change")]
    return parse_spec(
        {
            "kind": "study-replication",
            "description": f"caresser study: {replications} replications, {world} world",
            "replications": replications,
            "params": params,
            "summary": {"metrics": metrics},
        },
        source="caresser study",
    )


def _gather(tables: Path, seeds: Sequence[int]) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """Every replication's raw tables, with a ``replication`` column, and the stacked
    policies (R, P, N, S)."""
    therapist, sessions, policies = [], [], {}
    missing = [
        seed
        for seed in seeds
        if not all(
            (replication_folder(tables, seed) / name).is_file()
            for name in ("therapist.csv", "sessions.csv", "policies.npz")
        )
    ]
    if missing:
        raise ValueError(
            f"the raw tables of replication(s) {missing[:10]} are missing from {str(tables)!r} "
            "(their rows in the sweep are kept): restore that folder, or pass --fresh to run "
            "the study again"
        )
    for seed in seeds:
        folder = replication_folder(tables, seed)
        therapist.append(pd.read_csv(folder / "therapist.csv").assign(replication=seed))
        sessions.append(pd.read_csv(folder / "sessions.csv").assign(replication=seed))
        with np.load(folder / "policies.npz") as arrays:
            for name in arrays.files:
                policies.setdefault(name, []).append(arrays[name])

    def first(frame: pd.DataFrame) -> pd.DataFrame:
        return frame[["replication", *[c for c in frame.columns if c != "replication"]]]

    return (
        first(pd.concat(therapist, ignore_index=True)),
        first(pd.concat(sessions, ignore_index=True)),
        {name: np.stack(arrays) for name, arrays in policies.items()},
    )


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"


def run_replicated_study(
    out: str | os.PathLike,
    *,
    replications: int,
    world: str = DEFAULT_WORLD,
    variants: Sequence[str] = DEFAULT_VARIANTS,
    quick: bool = False,
    size: dict[str, int] | None = None,
    config: CaresserConfig = CaresserConfig(),
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
    fresh: bool = False,
    progress: bool = True,
    plots: bool = True,
    command: str | None = None,
    figures: FigureOutput | None = None,
) -> StudyReport:
    """Run (or resume) a replicated study into ``out`` (see the module docstring).

    Args:
        out: the study directory.
        replications: N >= 2; replication r has seed r.
        world: the virtual world: a name (:data:`caresser_gym.patients.world.WORLDS`) or
            ``MODULE:FACTORY`` (:func:`caresser_gym.patients.world.world_factory`; the module
            must import in the worker processes too: put its folder on ``PYTHONPATH``).
        variants: the variants, all played on the same people.
        quick: 4 MCI + 4 mild-dementia patients instead of 10 + 12.
        size: patients per group (``{"mci": ..., "mild_dementia": ...}``), over ``quick``.
        config: the base loop settings.
        engine, workers, address, fresh, progress: as :func:`caresser_gym.sweep.run_sweep`.
        plots: write the figures.
        command: the command line, recorded in ``study.json``.
        figures: the figures' format and resolution (a
            :class:`caresser_gym.figures.FigureOutput`; default PNG at 100 dpi).

    Raises:
        ValueError: bad settings (named), a changed study in ``out`` (``fresh`` discards it),
            or replications that failed (their errors are in ``out/sweep/results.csv``).
    """
    world_factory(world)  # a known name, or a MODULE:FACTORY that imports
    size = dict(size) if size is not None else QUICK_SIZE if quick else STUDY_SIZE
    spec = study_spec(replications, world=world, variants=variants, size=size, config=config)
    check_output_dir(out, "--out")  # '' is refused, not the current directory
    if progress and engine == "local":
        cores = workers or available_cpus()
        estimate = expected_seconds(replications, variants, size, cores)
        print(
            f"caresser study: {replications} replications x {len(variants)} variants of "
            f"{sum(size.values())} patients on {min(cores, replications)} worker(s): expected "
            f"about {_duration(estimate)} (less for replications done before; measured on a "
            "quiet 2-core machine: a busy or slower one takes longer)",
            file=sys.stderr,
        )
    folder = Path(out)
    if not fresh:
        adopt_earlier_study(folder, spec)
    # The sweep inside is the sweep's to vouch for (its own marker), before anything is cleared.
    check_directory(folder / SWEEP_DIR, fresh=fresh)
    with claim(folder, STUDY_DIRECTORY, {"format": STUDY_FORMAT}, fresh=fresh, name="--out"):
        sweep_dir = folder / SWEEP_DIR
        began = time.perf_counter()
        report = run_sweep(
            spec, sweep_dir, engine=engine, workers=workers, address=address, progress=progress
        )
        rows = load_results(sweep_dir, timings=True)
        failed = rows[rows["status"] != "ok"]
        if len(failed):
            first = failed.iloc[0]
            raise ValueError(
                f"{len(failed)} of {len(rows)} replications failed (first: seed {first['seed']}, "
                f"{first['error_type']}: {first['error_message']}); see {sweep_dir} and "
                "rerun the same command to retry them"
            )
        names = list(variants_named(variants))
        seconds = {name: float(rows[f"seconds_{name}"].mean()) for name in names}
        study = study_result(
            rows,
            variants=names,
            world=world,
            config=config,
            n_mci=size["mci"],
            n_mild_dementia=size["mild_dementia"],
            extra={
                "command": command,
                "quick": quick,
                "timing": {
                    "wall_seconds_this_call": time.perf_counter() - began,
                    "replications_run_this_call": report.ran,
                    "engine": report.engine,
                    "workers": report.workers,
                    "cell_seconds_mean": float(rows["seconds"].mean()),
                    "cell_cpu_seconds_mean": float(rows["cpu_seconds"].mean()),
                    "variant_seconds_per_replication": seconds,
                },
            },
        )
        therapist, sessions, policies = _gather(
            sweep_dir / TABLES, rows["seed"].astype(int).tolist()
        )
        # The tests come from the per-patient tables with this version's statistics, not from
        # the rows' stored results, which a resumed study may have from an earlier version.
        study = retest(study, therapist, sessions)
        with atomic_path(folder / "therapist.csv") as tmp:
            therapist.to_csv(tmp, index=False)
        with atomic_path(folder / "sessions.csv") as tmp:
            sessions.to_csv(tmp, index=False)
        with atomic_path(folder / "policies.npz") as tmp, open(tmp, "wb") as handle:
            np.savez_compressed(handle, **policies)
        write_json_atomic(folder / "study.json", study)
        if plots:
            from caresser_gym.figures import FigureOutput
            from caresser_gym.studies.plots import plot_study

            output = figures or FigureOutput()
            plot_study(study, therapist, sessions, policies, folder / "figures", output=output)
        return StudyReport(folder, study, report.ran, report.skipped, report.failed, report.seconds)


def adopt_earlier_study(folder: str | os.PathLike, spec) -> bool:
    """Take over a study directory of an earlier version, once (the module docstring).

    An earlier ``caresser study`` wrote no marker and recorded the raw tables' absolute path
    (``.../DIR/replications``) in its sweep's spec, so that a moved copy never resumed. A
    directory is taken over only if it has no marker and its sweep was made by ``caresser
    study`` with exactly ``spec`` but for that path: then its raw tables move into the sweep
    directory, the sweep's marker records ``spec``, and the study marker is written. Anything
    else is left as it is (and :func:`run_replicated_study` refuses it as usual).

    Args:
        folder: the study directory.
        spec: the study's spec (:func:`study_spec`).

    Returns:
        Whether the directory was taken over.
    """
    folder = Path(folder)
    sweep_dir, marker_path = folder / SWEEP_DIR, folder / STUDY_DIRECTORY.marker
    if marker_path.exists() or not (sweep_dir / MARKER).is_file():
        return False
    try:
        marker = parse_json(read_text(sweep_dir / MARKER, MARKER), MARKER)
        old = marker["identity"]
        tables = [block["params"]["tables"] for block in old["blocks"]]
    except (ValueError, KeyError, TypeError):
        return False
    if any(not isinstance(t, str) or not os.path.isabs(t) for t in tables):
        return False
    identity = spec.identity()
    # The spec as the earlier version recorded it: the same, but the absolute path.
    earlier = json.loads(json.dumps(identity))
    for block, path in zip(earlier["blocks"], tables, strict=False):
        block["params"]["tables"] = path
    if marker.get("format") != SWEEP_FORMAT or earlier != old:
        return False
    with acquire(folder), acquire(sweep_dir):
        old_tables, new_tables = folder / TABLES, sweep_dir / TABLES
        if old_tables.is_dir() and not new_tables.exists():
            old_tables.rename(new_tables)
        marker |= {"identity": identity, "spec_sha256": spec.sha256(), "spec": spec.to_dict()}
        write_json_atomic(sweep_dir / MARKER, marker)
        write_json_atomic(marker_path, {"format": STUDY_FORMAT})
    return True


_RETEST_COLUMNS = {
    "therapist": {"replication", "patient", "session", "attempts"},
    "sessions": {"replication", "variant", "patient", "session", "attempts", "rating", "goal_mean"},
}
"""The columns the tests of a study need (:func:`retest_study`)."""


def retest_study(out: str | os.PathLike, command: str | None = None) -> dict[str, Any]:
    """Recompute the tests of the finished study in ``out`` from its per-patient tables
    (:func:`caresser_gym.studies.replication.retest`) and write ``study.json`` again
    (atomically; the tables and the measures are unchanged). ``command`` is recorded in its
    ``tests_recomputed``.

    Raises:
        ValueError: ``out`` lacks ``study.json``, ``therapist.csv`` or ``sessions.csv``, or they
            are malformed or do not match (the file is named).
    """
    folder = Path(out)
    study = read_json(folder / "study.json", "study", schema="study")
    tables = {}
    for name, needed in _RETEST_COLUMNS.items():
        path = folder / f"{name}.csv"
        source = f"{name} table {str(path)!r}"
        missing = sorted(needed - set(read_csv_strings(path, source).columns))
        if missing:
            raise ValueError(f"{source} lacks the column(s) {missing}")
        tables[name] = pd.read_csv(path)
    result = retest(study, tables["therapist"], tables["sessions"])
    result["tests_recomputed"]["command"] = command
    write_json_atomic(folder / "study.json", result)
    return result


__all__ = [
    "DEFAULT_REPLICATIONS",
    "QUICK_REPLICATIONS",
    "QUICK_SIZE",
    "STARTUP_SECONDS",
    "STUDY_DIRECTORY",
    "THERAPIST_PHASE_SECONDS",
    "VARIANT_CPU_SECONDS",
    "StudyReport",
    "adopt_earlier_study",
    "expected_seconds",
    "retest_study",
    "run_replicated_study",
    "study_spec",
]
