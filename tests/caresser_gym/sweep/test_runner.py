"""Tests of running sweeps: worker counts agree, kill and resume, failures, refusals.

They use the ``selftest`` kind (value = x * y + seed), whose cells take milliseconds; the real
kinds, and the Ray engine against the local one, are in ``test_jobs.py``.
"""

from __future__ import annotations

import csv
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from caresser_gym.cli import main
from caresser_gym.records.lock import LockHeld, acquire, read_owner
from caresser_gym.sweep import load_results, parse_spec, run_sweep
from caresser_gym.sweep.engines import WorkerDied, make_engine

# 12 cells: 6 that succeed (value = 3 x + seed) and 6 that fail on purpose.
SELFTEST_SPEC = """
kind = "selftest"
seeds = [0, 1, 2]
[params]
y = 3
[grid]
x = [0.5, 2]
fail = [false, true]
"""

# Cells that finish out of order: uneven sleeps and a fixed CPU cost.
UNEVEN_SPEC = """
kind = "selftest"
seeds = [0, 1, 2]
[params]
work = 2000
[grid]
x = [1.5, -2]
sleep = [0.2, 0.0, 0.1]
"""


def _start(cli, spec, out, **popen):
    """``caresser sweep SPEC --out OUT --workers 2 --quiet`` in the background, once it has
    written its first rows."""
    process = cli.popen("sweep", spec, "--out", out, "--workers", "2", "--quiet", **popen)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if (out / "results.csv").is_file() and len(_rows(out / "results.csv")) > 3:
            return process
        time.sleep(0.05)
    process.kill()
    raise AssertionError("the sweep wrote no rows in 2 minutes")


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.reader(f))


@pytest.fixture(scope="module")
def uneven(tmp_path_factory):
    """UNEVEN_SPEC run once on two workers: (spec file, sweep directory, report). Tests that
    write in the directory copy it first (``copy_of``)."""
    folder = tmp_path_factory.mktemp("uneven")
    spec = folder / "spec.toml"
    spec.write_text(UNEVEN_SPEC, encoding="utf-8")
    report = run_sweep(spec, folder / "out", workers=2, progress=False)
    return spec, folder / "out", report


def copy_of(folder, to):
    shutil.copytree(folder, to)
    return to


def test_results_are_the_hand_computed_values_in_cell_order(uneven):
    _, out, report = uneven
    assert (report.cells, report.ran, report.skipped, report.failed) == (18, 18, 0, 0)
    table = load_results(out)
    assert table["cell_id"].tolist() == list(range(18))
    expected = [x * 1 + seed for x in (1.5, -2.0) for _ in range(3) for seed in (0, 1, 2)]
    assert table["value"].tolist() == expected
    draws = [np.random.default_rng(seed).normal() for seed in table["seed"]]
    assert table["draw"].tolist() == draws


def test_one_and_two_workers_give_the_same_results_file(uneven, tmp_path):
    spec, two, _ = uneven
    run_sweep(spec, tmp_path / "one", workers=1, progress=False)
    assert (tmp_path / "one" / "results.csv").read_bytes() == (two / "results.csv").read_bytes()


def test_a_failing_cell_records_its_error_and_the_others_go_on(tmp_path, write_spec):
    report = run_sweep(write_spec(SELFTEST_SPEC), tmp_path / "out", workers=2, progress=False)
    assert (report.cells, report.failed) == (12, 6)
    table = load_results(tmp_path / "out")
    failed = table[table["fail"]]
    assert set(failed["status"]) == {"error"} and set(failed["error_type"]) == {"RuntimeError"}
    assert failed["error_message"].str.startswith("selftest cell failed on purpose").all()
    assert failed["value"].isna().all()
    done = table[~table["fail"]]
    assert (done["value"] == 3 * done["x"] + done["seed"]).all()
    assert sorted(p.name for p in (tmp_path / "out" / "errors").iterdir()) == sorted(
        f"cell-{i}.txt" for i in failed["cell_id"]
    )
    assert "Traceback" in (tmp_path / "out" / "errors" / "cell-3.txt").read_text()
    # A rerun skips the finished cells and tries the failed ones again.
    again = run_sweep(write_spec(SELFTEST_SPEC), tmp_path / "out", workers=2, progress=False)
    assert (again.ran, again.skipped, again.failed) == (6, 6, 6)


def test_a_rerun_of_a_finished_sweep_runs_nothing_and_summarises_again(uneven, tmp_path):
    spec, finished, _ = uneven
    out = copy_of(finished, tmp_path / "out")
    before = (out / "results.csv").read_bytes()
    (out / "summary.csv").unlink()  # written again by the rerun
    report = run_sweep(spec, out, workers=2, progress=False)
    assert (report.ran, report.skipped) == (0, 18)
    assert (out / "results.csv").read_bytes() == before
    assert (out / "summary.csv").is_file()
    assert report.summary["n"].tolist() == [3] * 12  # 6 settings x (value, draw)


@pytest.mark.slow
def test_a_killed_sweep_resumes_to_the_results_of_an_uninterrupted_one(
    tmp_path, write_spec, cli, capsys
):
    spec = write_spec(
        UNEVEN_SPEC.replace("work = 2000", "work = 2000\nsleep = 0.4").replace(
            "sleep = [0.2, 0.0, 0.1]", "y = [1, 2, 3]"
        )
    )
    out = tmp_path / "killed"
    process = _start(cli, spec, out, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    process.send_signal(signal.SIGKILL)
    process.wait()
    rows = _rows(out / "results.csv")
    assert 3 < len(rows) < 19, "the sweep finished before it could be killed"
    assert len({len(row) for row in rows}) == 1  # a complete file, no torn row
    # A write that a kill interrupted leaves a temporary file; the next run removes it.
    (out / ".results.csv.killed.tmp").write_text("cell_id,job,se")
    workers = set(pd.read_csv(out / "timings.csv")["pid"])
    # The resume is the library's (the kill above is what needs a process of its own).
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    assert f"{len(rows) - 1} done before" in capsys.readouterr().out
    run_sweep(spec, tmp_path / "whole", workers=2, progress=False)
    assert (out / "results.csv").read_bytes() == (tmp_path / "whole" / "results.csv").read_bytes()
    assert list(out.rglob("*.tmp")) == []
    # The killed sweep's workers noticed their driver died and stopped.
    for pid in workers:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def test_ctrl_c_exits_130_saying_how_to_resume_and_stops_the_workers(tmp_path, write_spec, cli):
    spec = write_spec(
        """
        kind = "selftest"
        replications = 12
        [params]
        sleep = 1.0
        """
    )
    out = tmp_path / "out"
    process = _start(cli, spec, out, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130
    assert stderr.strip().splitlines()[-1] == "interrupted; rerun the same command to resume"
    assert "Traceback" not in stderr
    workers = set(pd.read_csv(out / "timings.csv")["pid"])
    for pid in workers:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    with acquire(out):  # released
        pass


def test_a_changed_spec_is_refused_in_one_line_and_fresh_starts_again(
    uneven, tmp_path, write_spec, capsys
):
    out = copy_of(uneven[1], tmp_path / "out")
    changed = write_spec(UNEVEN_SPEC.replace("x = [1.5, -2]", "x = [1.5, -3]"), "changed.toml")
    assert main(["sweep", str(changed), "--out", str(out), "--quiet"]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"caresser sweep: error: '{out}' holds a sweep of another spec (it differs in block 0: "
        "grid.x); use another --out, or --fresh to discard its 18 recorded cells"
    ]
    report = run_sweep(changed, out, workers=2, fresh=True, progress=False)
    assert (report.ran, report.skipped) == (18, 0)
    assert load_results(out)["value"].min() == -3 + 0


def test_fresh_is_refused_on_a_directory_the_project_did_not_create(tmp_path, write_spec, capsys):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("precious")
    spec = write_spec(UNEVEN_SPEC)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "mine"), "--fresh"]) == 2
    err = capsys.readouterr().err
    assert "--fresh clears only a directory that caresser sweep created" in err
    assert len(err.splitlines()) == 1
    assert sorted(p.name for p in (tmp_path / "mine").iterdir()) == ["thesis.tex"]


def test_a_locked_sweep_directory_is_refused_naming_its_holder(tmp_path, write_spec, capsys):
    out = tmp_path / "out"
    spec = write_spec(UNEVEN_SPEC)
    with acquire(out, command="caresser sweep other.toml"):
        with pytest.raises(
            LockHeld, match=rf"is locked by process {os.getpid()} \(caresser sweep other.toml\)"
        ):
            run_sweep(spec, out, workers=1, progress=False)
        # flock locks are per open file: the command in this same process is refused too
        assert main(["sweep", str(spec), "--out", str(out), "--quiet"]) == 1
        assert capsys.readouterr().err.splitlines() == [
            f"caresser sweep: error: directory '{out}' is locked by process {os.getpid()} "
            f"(caresser sweep other.toml) since {read_owner(out).since}; wait for it to finish "
            "or stop it, or use another directory"
        ]
        assert sorted(p.name for p in out.iterdir()) == [".lock"]  # nothing written


def test_a_dead_worker_stops_the_sweep_with_a_clear_error_and_keeps_the_rest(tmp_path):
    spec = parse_spec({"kind": "selftest", "seeds": [0, 1], "grid": {"crash": [False, True]}})
    with pytest.raises(WorkerDied, match=r"a worker process died .* rerun the same command"):
        run_sweep(spec, tmp_path / "out", workers=1, progress=False)
    with acquire(tmp_path / "out"):
        pass


def test_a_spec_built_in_python_runs_without_a_spec_file(tmp_path):
    spec = parse_spec({"kind": "selftest", "grid": {"x": [1.0, 2.0]}})
    report = run_sweep(spec, tmp_path / "out", workers=1, progress=False)
    assert report.failed == 0 and not (tmp_path / "out" / "spec.toml").exists()
    assert load_results(tmp_path / "out")["value"].tolist() == [1.0, 2.0]


@pytest.mark.parametrize(
    ("engine", "workers", "address", "message"),
    [
        ("spark", None, None, r"--engine must be one of \['local', 'ray'\], got 'spark'"),
        ("local", 0, None, r"--workers must be a positive integer, got 0"),
        ("local", None, "auto", r"--address 'auto' needs --engine ray"),
    ],
)
def test_bad_engine_settings_are_refused(engine, workers, address, message):
    with pytest.raises(ValueError, match=message):
        make_engine(engine, workers, address)


def test_the_ray_engine_without_ray_says_how_to_install_it_in_one_line(
    tmp_path, write_spec, monkeypatch, capsys
):
    from caresser_gym.cli import main

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    code = main(
        ["sweep", str(write_spec(UNEVEN_SPEC)), "--out", str(tmp_path / "out"), "--engine", "ray"]
    )
    assert code == 2
    assert capsys.readouterr().err.splitlines() == [
        "caresser sweep: error: --engine ray needs Ray, which is not installed: "
        'pip install "caresser-gym[distributed]"'
    ]
    assert not (tmp_path / "out").exists()


def test_every_worker_xla_flag_is_a_flag_xla_reads():
    # XLA ignores a word without the leading dashes (it once held TensorFlow's
    # intra_op_parallelism_threads=1, which set nothing) and aborts at an unknown --flag, which
    # every JAX process of this suite would hit (tests/caresser_gym/jax_cache.py sets these).
    from caresser_gym.sweep.engines import WORKER_ENVIRONMENT

    for word in WORKER_ENVIRONMENT["XLA_FLAGS"].split():
        assert word.startswith("--xla_") and "=" in word, word


def test_a_local_sweep_never_imports_ray(tmp_path, write_spec, cli):
    code = (
        "import sys\n"
        "from caresser_gym.cli import main\n"
        f"main(['sweep', {str(write_spec(UNEVEN_SPEC))!r}, '--out', {str(tmp_path / 'out')!r},"
        " '--workers', '1', '--quiet'])\n"
        "assert 'ray' not in sys.modules, 'ray was imported'\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], env=cli.env(), capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stderr


BLOCKS_SPEC = """
kind = "selftest"
seeds = [0, 1]

[[grid]]
x = [1.0]
[grid.params]
y = 2

[[grid]]
x = [1.0]
[grid.params]
y = 10
"""


def test_blocks_that_differ_only_in_a_fixed_parameter_are_separate_groups(tmp_path, write_spec):
    spec = parse_spec(
        {"kind": "selftest", "seeds": [0, 1], "grid": [
            {"x": [1.0], "params": {"y": 2}}, {"x": [1.0], "params": {"y": 10}},
        ]}
    )  # fmt: skip
    assert spec.block_names == ("y",)
    report = run_sweep(write_spec(BLOCKS_SPEC), tmp_path / "out", workers=1, progress=False)
    summary = report.summary[report.summary["metric"] == "value"]
    # value = x * y + seed: the blocks' means are 2.5 and 10.5, never their pooled 6.5
    assert summary[["x", "y", "n", "mean"]].values.tolist() == [
        [1.0, 2, 2, 2.5],
        [1.0, 10, 2, 10.5],
    ]
    assert "y" not in set(report.summary["metric"])  # a parameter, never a metric

    # group_by pools over the grid parameters it leaves out, as before
    pooled = 'kind = "selftest"\nseeds = [0, 1]\n[grid]\nx = [1.0]\ny = [2, 10]\n'
    pooled += '[summary]\ngroup_by = ["x"]\n'
    report = run_sweep(write_spec(pooled), tmp_path / "pooled", workers=1, progress=False)
    assert parse_spec({"kind": "selftest", "grid": {"x": [1.0], "y": [2]}}).block_names == ()
    summary = report.summary[report.summary["metric"] == "value"]
    assert summary[["x", "n", "mean"]].values.tolist() == [[1.0, 4, 6.5]]
