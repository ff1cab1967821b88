"""The built-in job kinds, and the sweep's only link to the rest of caresser_gym.

Every import of another caresser_gym module by the sweep runner is in this file: the adapters
of the two real job kinds, and the two utilities the runner borrows (atomic writes and the
Markdown table writer). When modules move or a job is redefined, this is the file to repoint.

Kinds (``caresser sweep --kinds`` lists their parameters and defaults):

* ``selftest``: pure arithmetic on ``x``, ``y`` and the seed, with options to sleep, to spend a
  fixed CPU cost (``work`` rounds of SHA-256), to fail or to kill its worker; for tests and
  throughput benchmarks.
* ``study-replication``: one replication of the cohort study in simulation
  (:func:`caresser_gym.loop.cohort.run_cohort`), the seed being the replication's seed. Its
  parameters are the group sizes (``mci``, ``mild_dementia``) and every scalar field of
  :class:`~caresser_gym.loop.caresser.CaresserConfig`, :class:`~caresser_gym.sim.goal.GoalConfig` and
  :class:`~caresser_gym.learning.policy.LearningConfig` under its own name (derived from the dataclasses,
  so a new setting there is a new parameter here). One row per replication: the measures of
  :func:`~caresser_gym.loop.cohort.cohort_table` under snake-case names
  (``mean_attempts_therapist_sessions``, ``per_patient_sd_of_attempts_robot``,
  ``therapist_rating_s1``, ``share_of_lev_0_robot``...), ``n_patients``, and the mean
  between-patient policy agreement of Fig. 12 (``therapist_match``, ``robot_match``; lower is
  more personalised). The cohort's files go to a temporary directory that is deleted. JAX runs
  in float32, as ``caresser cohort`` does (``float64 = true`` to change it).
* ``benchmark-cell``: one cell (method x seed x budget) of the IRL-versus-RL comparison of
  :mod:`caresser_gym.baselines`; its row has the columns of
  :data:`~caresser_gym.baselines.RESULT_COLUMNS` (``wall_clock_s`` in ``timings.csv``).
  ``budget`` is the number of demonstrations for ``mce_irl``, the environment steps for an RL
  method (one training run of that budget: where a method's schedule depends on its budget,
  e.g. Q-learning's epsilon, it differs from :func:`~caresser_gym.baselines.compare`'s
  checkpoint at that step count within a longer run), and 0 for the references (``optimal``, ``expert``, ``random``). The comparison's setup (true
  reward, expert, JAX compilation) is built once per worker process and reused. JAX runs in
  float64, as the README's comparison (``examples/irl_vs_rl.py``) does.

Each cell sets JAX's precision for itself (``float64``), so a worker's earlier cells never
change a later cell's numbers.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import os
import re
import tempfile
import time
from typing import Any

import numpy as np

from caresser_gym import __version__
from caresser_gym.baselines import (
    IRL_METHOD,
    REFERENCE_METHODS,
    RL_METHODS,
    ComparisonConfig,
)
from caresser_gym.learning.policy import LearningConfig
from caresser_gym.loop.caresser import CaresserConfig
from caresser_gym.records.io import atomic_path, markdown_table
from caresser_gym.sim.goal import GoalConfig
from caresser_gym.sweep.kinds import JobKind, Parameter, register

PACKAGE_VERSION = __version__
"""The version written into a sweep directory's marker."""

__all__ = [
    "BENCHMARK_CELL",
    "PACKAGE_VERSION",
    "SELFTEST",
    "STUDY_REPLICATION",
    "atomic_path",
    "markdown_table",
]


# --- selftest -----------------------------------------------------------------------------------


def _selftest(params: dict[str, Any], seed: int) -> dict[str, Any]:
    if params["sleep"] > 0:
        time.sleep(params["sleep"])
    digest = f"{params['x']!r},{params['y']},{seed}".encode()
    for _ in range(params["work"]):  # a fixed CPU cost, the same on every engine
        digest = hashlib.sha256(digest).digest()
    if params["crash"]:
        os._exit(3)  # a worker that dies mid-cell (killed, out of memory)
    if params["fail"]:
        raise RuntimeError(
            f"selftest cell failed on purpose (x={params['x']!r}, y={params['y']}, seed={seed})"
        )
    return {
        "value": params["x"] * params["y"] + seed,
        "draw": float(np.random.default_rng(seed).normal()),
        "digest": "h" + digest.hex()[:16],
    }


def _check_selftest(params: dict[str, Any]) -> None:
    if params["sleep"] < 0:
        raise ValueError(f"sleep must be >= 0 seconds, got {params['sleep']!r}")
    if params["work"] < 0:
        raise ValueError(f"work must be >= 0 rounds, got {params['work']!r}")


SELFTEST = register(
    JobKind(
        name="selftest",
        run=_selftest,
        parameters={
            "x": Parameter((float,), 0.0, "a number; value = x * y + seed"),
            "y": Parameter((int,), 1, "an integer"),
            "sleep": Parameter((float,), 0.0, "seconds to sleep first"),
            "work": Parameter((int,), 0, "rounds of SHA-256: a fixed CPU cost"),
            "fail": Parameter((bool,), False, "raise RuntimeError instead of returning"),
            "crash": Parameter((bool,), False, "kill the worker process (tests)"),
        },
        description="Pure arithmetic for tests and benchmarks: value = x * y + seed, draw = "
        "a standard normal from the seed, digest = SHA-256 iterated `work` times.",
        check=_check_selftest,
    )
)


# --- study-replication --------------------------------------------------------------------------


# Fields that default to None (annotations are strings under `from __future__ import annotations`).
_OPTIONAL_TYPES = {f"{t.__name__} | None": t for t in (bool, int, float, str)}


def _dataclass_parameters(cls: type, *, skip: tuple[str, ...], prefix: str = "") -> dict:
    """Parameters from the scalar fields of a config dataclass (defaults from an instance)."""
    instance, out = cls(), {}
    for field in dataclasses.fields(cls):
        if field.name in skip:
            continue
        default = getattr(instance, field.name)
        if isinstance(default, bool | int | float | str):
            kinds = (type(default),)
        elif default is None and field.type in _OPTIONAL_TYPES:
            kinds = (_OPTIONAL_TYPES[field.type],)
        else:
            continue
        out[prefix + field.name] = Parameter(kinds, default, f"{cls.__name__}.{field.name}")
    return out


_GOAL_FIELDS = _dataclass_parameters(GoalConfig, skip=("mode",))
_LEARNING_FIELDS = _dataclass_parameters(LearningConfig, skip=())
_LOOP_FIELDS = _dataclass_parameters(CaresserConfig, skip=("goal", "learning"))


def _study_config(params: dict[str, Any]) -> CaresserConfig:
    return CaresserConfig(
        goal=GoalConfig(**{k: params[k] for k in _GOAL_FIELDS}),
        learning=LearningConfig(**{k: params[k] for k in _LEARNING_FIELDS}),
        **{k: params[k] for k in _LOOP_FIELDS},
    )


def _check_study(params: dict[str, Any]) -> None:
    for group in ("mci", "mild_dementia"):
        if params[group] < 0:
            raise ValueError(f"{group} must be >= 0 patients, got {params[group]!r}")
    if params["mci"] + params["mild_dementia"] < 1:
        raise ValueError("the cohort needs at least one patient (mci + mild_dementia >= 1)")
    if params["sessions"] < 2:
        raise ValueError(
            f"sessions must be >= 2 (the per-patient SD needs two), got {params['sessions']!r}"
        )
    _study_config(params)


def _snake(text: str) -> str:
    return re.sub(r"[^0-9a-z]+", "_", text.lower()).strip("_")


def _mean_off_diagonal(matrix: Any) -> float:
    matrix = np.asarray(matrix, dtype=np.float64)
    if len(matrix) < 2:
        return float("nan")
    return float(matrix[~np.eye(len(matrix), dtype=bool)].mean())


def _precision(float64: bool):
    """JAX's float width for one cell, whatever earlier cells in this worker used."""
    import jax

    return jax.enable_x64(float64)


def _study_replication(params: dict[str, Any], seed: int) -> dict[str, Any]:
    from caresser_gym.loop.cohort import cohort_table, run_cohort

    size = {"mci": params["mci"], "mild_dementia": params["mild_dementia"]}
    with (
        _precision(params["float64"]),
        tempfile.TemporaryDirectory(prefix="caresser-sweep-") as folder,
    ):
        results = run_cohort(folder, seed=seed, config=_study_config(params), size=size)
    table = cohort_table(results)
    row: dict[str, Any] = {"n_patients": len(results["patients"])}
    row |= {_snake(m): float(v) for m, v in zip(table["measure"], table["this run"], strict=True)}
    row["therapist_match"] = _mean_off_diagonal(results["therapist_match"])
    row["robot_match"] = _mean_off_diagonal(results["robot_match"])
    return row


STUDY_REPLICATION = register(
    JobKind(
        name="study-replication",
        run=_study_replication,
        parameters={
            "mci": Parameter((int,), 10, "patients with mild cognitive impairment"),
            "mild_dementia": Parameter((int,), 12, "patients with mild dementia"),
            "float64": Parameter((bool,), False, "JAX in float64 (caresser cohort: float32)"),
            **_LOOP_FIELDS,
            **_GOAL_FIELDS,
            **_LEARNING_FIELDS,
        },
        description="One replication of the cohort study in simulation (run_cohort with the "
        "seed); one row of cohort_table's measures.",
        check=_check_study,
    )
)


# --- benchmark-cell -----------------------------------------------------------------------------

_COMPARISON = ComparisonConfig()
_BENCHMARK_METHODS = (IRL_METHOD, *RL_METHODS, *REFERENCE_METHODS)


def _comparison(params: dict[str, Any], seed: int) -> ComparisonConfig:
    method, budget = params["method"], params["budget"]
    return ComparisonConfig(
        seeds=(seed,),
        n_demonstrations=(budget,) if method == IRL_METHOD else (1,),
        env_steps=(budget,) if method in RL_METHODS else (),
        methods=(method,) if method in RL_METHODS else (),
        ground_truth=params["ground_truth"],
        reward_seed=params["reward_seed"],
        rationality=params["rationality"],
        patient=params["patient"],
        patient_seed=params["patient_seed"],
        deterministic=params["deterministic"],
        irl=LearningConfig(
            max_iterations=params["irl_max_iterations"],
            l2=params["irl_l2"],
            optimizer=params["irl_optimizer"],
        ),
    )


def _check_benchmark(params: dict[str, Any]) -> None:
    method, budget = params["method"], params["budget"]
    if method not in _BENCHMARK_METHODS:
        raise ValueError(f"method must be one of {list(_BENCHMARK_METHODS)}, got {method!r}")
    if method in REFERENCE_METHODS and budget != 0:
        raise ValueError(f"budget must be 0 for the reference method {method!r}, got {budget!r}")
    if method not in REFERENCE_METHODS and budget < 1:
        raise ValueError(f"budget must be >= 1 for method {method!r}, got {budget!r}")
    _comparison(params, 0)


@functools.lru_cache(maxsize=4)
def _setup(config: ComparisonConfig, float64: bool):
    """The comparison's shared setup, built once per process and precision, with MCE-IRL
    compiled."""
    from caresser_gym.baselines import make_setup, warm_up_irl

    setup = make_setup(config)
    warm_up_irl(setup, config)
    return setup


def _benchmark_cell(params: dict[str, Any], seed: int) -> dict[str, Any]:
    from caresser_gym.baselines import run_irl, run_references, run_rl

    config = _comparison(params, seed)
    shared = dataclasses.replace(
        config, seeds=(0,), n_demonstrations=(1,), env_steps=(), methods=()
    )
    method = params["method"]
    with _precision(params["float64"]):
        setup = _setup(shared, params["float64"])
        if method == IRL_METHOD:
            rows = run_irl(setup, seed, config)
        elif method in RL_METHODS:
            rows = run_rl(setup, method, seed, config)
        else:
            rows = [row for row in run_references(setup, seed) if row["method"] == method]
    (row,) = rows  # one method, one budget: one row
    return row


_LEARNING = LearningConfig()
BENCHMARK_CELL = register(
    JobKind(
        name="benchmark-cell",
        run=_benchmark_cell,
        parameters={
            "method": Parameter((str,), help=f"one of {', '.join(_BENCHMARK_METHODS)}"),
            "budget": Parameter(
                (int,), help="demonstrations (mce_irl), env steps (RL), 0 (references)"
            ),
            "ground_truth": Parameter((str,), _COMPARISON.ground_truth, "'env' or 'random-linear'"),
            "reward_seed": Parameter((int,), _COMPARISON.reward_seed, "seed of a random reward"),
            "rationality": Parameter((float,), _COMPARISON.rationality, "the expert's beta"),
            "patient": Parameter((str,), _COMPARISON.patient, "Caresser-v0's patient"),
            "patient_seed": Parameter((int,), _COMPARISON.patient_seed, "of a random patient"),
            "deterministic": Parameter(
                (bool,), _COMPARISON.deterministic, "evaluate SB3's greedy policies"
            ),
            "irl_max_iterations": Parameter(
                (int,), _LEARNING.max_iterations, "cap on MCE-IRL iterations"
            ),
            "irl_l2": Parameter((float,), _LEARNING.l2, "MCE-IRL's L2 penalty"),
            "irl_optimizer": Parameter((str,), _LEARNING.optimizer, "'lbfgs' or 'adam'"),
            "float64": Parameter((bool,), True, "JAX in float64 (as the README's comparison)"),
        },
        description="One cell (method x seed x budget) of the IRL-versus-RL comparison; "
        "a row with the comparison's result columns.",
        check=_check_benchmark,
        timing_columns=("wall_clock_s",),
    )
)
