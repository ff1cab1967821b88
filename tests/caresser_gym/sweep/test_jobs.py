"""Tests of the job kinds: the registry, one tiny real cell of each kind checked against the
library run by itself (``run_replication`` as ``caresser study`` runs it, ``baselines.run_benchmark_cell``),
and the Ray engine against the local one on selftest cells and a real JAX cell."""

from __future__ import annotations

import csv
import dataclasses
import json
import warnings

import jax
import numpy as np
import pytest

import irl
from caresser_gym import baselines
from caresser_gym.baselines import HISTORY_COLUMN, RESULT_COLUMNS
from caresser_gym.learning.policy import LearningConfig
from caresser_gym.loop.caresser import CaresserConfig
from caresser_gym.sim.goal import GoalConfig
from caresser_gym.studies.replication import replication_row, run_replication
from caresser_gym.sweep import get_kind, job_kinds, load_results, run_sweep
from caresser_gym.sweep.kinds import Parameter, execute_cell

# The Ray test's spec: the selftest cells (one of which fails) and one real JAX cell, enough to
# show that Ray's workers write the local engine's results file, at a fraction of TINY_SPEC's
# cost (its study replication and other kinds are checked against the library below).
RAY_SPEC = """
seeds = [0]

[[grid]]
kind = "selftest"
fail = [false, true]
seeds = [0, 1]

[[grid]]
kind = "benchmark-cell"
method = ["mce_irl"]
regime = ["demo-model"]
budget = [5]
"""

# One tiny cell of each real kind (and two more benchmark methods), and selftest cells of which
# one fails: run on the local pool by a fixture.
TINY_SPEC = (
    RAY_SPEC
    + """
[[grid]]
kind = "study-replication"
[grid.params]
world = "legacy"
variants = "caresser,frozen"
mci = 2
mild_dementia = 0
sessions = 3
epochs = 1
runs = 10
max_iterations = 100

[[grid]]
kind = "benchmark-cell"
task = ["frozenlake"]
method = ["q_learning"]
budget = [1000]

[[grid]]
kind = "benchmark-cell"
method = ["optimal"]
budget = [0]
"""
)

BUILT_IN = {"selftest", "study-replication", "benchmark-cell", "therapist-arm"}


def test_the_registry_has_the_built_in_kinds_with_valid_defaults():
    kinds = job_kinds()
    assert BUILT_IN <= set(kinds)
    for kind in kinds.values():
        assert kind.description
        for name, parameter in kind.parameters.items():
            assert isinstance(parameter, Parameter), name
            if not parameter.required and parameter.default is not None:
                assert parameter.coerce(parameter.default, name) == parameter.default


def test_each_built_in_kind_comes_from_the_module_its_name_points_to():
    from caresser_gym.sweep.kinds import BUILTIN_KINDS

    assert set(BUILTIN_KINDS) == BUILT_IN
    for name, module in BUILTIN_KINDS.items():
        assert get_kind(name).run.__module__ == module, name


def test_a_misnamed_built_in_kind_says_which_module_failed_to_register_it(monkeypatch):
    from caresser_gym.sweep import kinds

    monkeypatch.setitem(kinds.BUILTIN_KINDS, "no-such-kind", "caresser_gym.sweep.selftest")
    with pytest.raises(RuntimeError, match=r"caresser_gym\.sweep\.selftest did not register"):
        get_kind("no-such-kind")


def test_every_scalar_setting_of_the_loop_is_a_study_parameter():
    parameters = get_kind("study-replication").parameters
    for config, skip in (
        # CaresserConfig.adaptation is a settings object, not a scalar: the study's adapt
        # variants set it (caresser_gym.studies.replication.VARIANTS)
        (CaresserConfig, {"goal", "learning", "adaptation"}),
        # GoalConfig.timing is a rule, not a scalar: the study's timing variant sets it
        (GoalConfig, {"mode", "timing"}),
        (LearningConfig, set()),
    ):
        for field in dataclasses.fields(config):
            if field.name not in skip:
                assert field.name in parameters, f"{config.__name__}.{field.name}"
                assert parameters[field.name].default == getattr(config(), field.name)


def test_a_selftest_cell_is_arithmetic_on_its_parameters_and_seed():
    outcome = execute_cell(
        "selftest", {"x": 1.5, "y": 4, "sleep": 0.0, "work": 3, "fail": False, "crash": False}, 2
    )
    assert outcome["status"] == "ok"
    assert outcome["result"]["value"] == 1.5 * 4 + 2
    assert outcome["result"]["draw"] == np.random.default_rng(2).normal()
    assert outcome["seconds"] >= 0 and outcome["cpu_seconds"] >= 0
    assert outcome["worker_peak_rss_mb"] > 0


def test_a_failing_cell_reports_the_errors_type_and_message_and_does_not_raise():
    outcome = execute_cell(
        "selftest", {"x": 1.0, "y": 1, "sleep": 0.0, "work": 0, "fail": True, "crash": False}, 0
    )
    assert (outcome["status"], outcome["error_type"]) == ("error", "RuntimeError")
    assert outcome["error_message"] == "selftest cell failed on purpose (x=1.0, y=1, seed=0)"
    assert "Traceback" in outcome["traceback"]


def test_a_cell_that_returns_arrays_fails_saying_how_to_flatten_them(monkeypatch):
    from caresser_gym.sweep import kinds, selftest

    broken = dataclasses.replace(selftest.SELFTEST, run=lambda params, seed: {"v": np.arange(2)})
    monkeypatch.setitem(kinds._REGISTRY, "selftest", broken)
    outcome = execute_cell("selftest", {}, 0)
    assert outcome["error_type"] == "TypeError"
    assert "result column 'v' is a ndarray" in outcome["error_message"]


@pytest.fixture(scope="module")
def tiny_real_sweep(tmp_path_factory):
    """The tiny real spec through the local engine: (results table, sweep directory).

    One worker process: another would import the package and load the JAX programs again (that
    the worker count leaves the results as they are is test_runner.py's and test_replicated.py's).
    """
    folder = tmp_path_factory.mktemp("tiny")
    (folder / "tiny.toml").write_text(TINY_SPEC)
    out = folder / "sweep"
    report = run_sweep(folder / "tiny.toml", out, workers=1, progress=False)
    table = load_results(out, files=True)  # irl_history is stored beside results.csv
    assert HISTORY_COLUMN not in (out / "results.csv").read_text()
    assert report.failed == 2, table[["job", "error_message"]]  # the selftest cells that fail
    return table, out


@pytest.mark.slow
def test_a_study_replication_is_the_row_of_the_replication_run_by_itself(tiny_real_sweep):
    table, out = tiny_real_sweep
    row = table[table["job"] == "study-replication"].iloc[0]
    # The replication run here, in the test's own process (JAX in float64, as in the cell).
    config = CaresserConfig(
        goal=GoalConfig(epochs=1, runs=10), learning=LearningConfig(max_iterations=100), sessions=3
    )
    with jax.enable_x64(True), warnings.catch_warnings():
        warnings.simplefilter("ignore", irl.ConvergenceWarning)
        tables = run_replication(
            0,
            world="legacy",
            variants=["caresser", "frozen"],
            config=config,
            n_mci=2,
            n_mild_dementia=0,
        )
    expected = replication_row(tables)
    assert row["n_patients"] == 2
    for column, value in expected.items():
        if isinstance(value, float) and np.isnan(value):
            assert np.isnan(row[column]), column
        elif isinstance(value, str) and isinstance(row[column], (int, float)):
            # a JSON field holding one number ("2", H1's df) reads back as that number
            assert json.loads(value) == row[column], column
        else:
            assert row[column] == value, column
    timings = load_results(out, timings=True).set_index("cell_id")
    assert timings.loc[row["cell_id"], ["seconds_caresser", "seconds_frozen"]].notna().all()


@pytest.mark.slow
def test_benchmark_cells_are_the_rows_of_the_benchmark_protocol(tiny_real_sweep):
    table, out = tiny_real_sweep
    cells = table[table["job"] == "benchmark-cell"].set_index("method")
    # The protocol run by itself, in float64 as caresser benchmark runs it.
    with jax.enable_x64(True):
        expected = {
            "mce_irl": baselines.run_benchmark_cell(
                "caresser-default", "mce_irl", 5, 0, regime="demo-model"
            ),
            "q_learning": baselines.run_benchmark_cell("frozenlake", "q_learning", 1000, 0),
            "optimal": baselines.run_benchmark_cell("caresser-default", "optimal", 0, 0),
        }
    for method, row in expected.items():
        for column in [*RESULT_COLUMNS, HISTORY_COLUMN]:
            if column in ("method", "train_seconds", "seed") or column not in row:
                continue
            value, wanted = cells.loc[method, column], row[column]
            if wanted is None:
                assert np.isnan(value), (method, column)
            else:
                assert value == wanted, (method, column)
    timings = load_results(out, timings=True).set_index("cell_id")
    assert timings.loc[cells["cell_id"], "train_seconds"].notna().all()


def result_rows(folder) -> dict[str, dict[str, str]]:
    """``folder/results.csv``'s rows by cell id, each the fields its cell filled."""
    with open(folder / "results.csv", newline="", encoding="utf-8") as f:
        rows = csv.DictReader(f)
        return {row["cell_id"]: {k: v for k, v in row.items() if v != ""} for row in rows}


@pytest.mark.slow
@pytest.mark.ray
def test_the_ray_engine_gives_the_same_results_file_as_the_local_one(
    tiny_real_sweep, tmp_path, cli, write_spec
):
    # The local engine's rows are the tiny real sweep's: RAY_SPEC is its first blocks, so its
    # cells have the same ids and parameters there (a local sweep of RAY_SPEC alone would
    # start a worker to compute them again). A results file is its rows, each the fields its
    # cell filled, in cell order: the Ray sweep's rows are those rows, field for field.
    _, local = tiny_real_sweep
    spec = write_spec(RAY_SPEC)
    result = cli.run(
        "sweep", spec, "--out", tmp_path / "ray", "--engine", "ray", "--workers", "2", "--quiet"
    )
    assert result.returncode == 1, result.stderr  # two selftest cells fail on purpose
    assert "on ray (2 workers)" in result.stdout
    rows = result_rows(tmp_path / "ray")
    assert list(rows) == [str(i) for i in range(len(rows))] and len(rows) == 5
    local_rows = result_rows(local)
    assert rows == {cell_id: local_rows[cell_id] for cell_id in rows}
    assert sorted(row["status"] for row in rows.values()) == ["error"] * 2 + ["ok"] * 3
    stored = sorted(p.relative_to(tmp_path / "ray") for p in (tmp_path / "ray").rglob("cell-*.txt"))
    assert stored  # the mce_irl cell's irl_history, beside results.csv
    for path in stored:
        if path.parts[0] != "errors":  # tracebacks differ by the worker that ran the cell
            assert (tmp_path / "ray" / path).read_bytes() == (local / path).read_bytes(), path
    engines = load_results(tmp_path / "ray", timings=True)["engine"]
    assert set(engines) == {"ray"}
