"""Tests of the sweep directory: row order and bytes, resumption and the marker (its lock is
caresser_gym.records.lock's, tested there; the runner's use of it in test_runner.py)."""

from __future__ import annotations

import csv
import json
import random
import warnings

import pytest

from caresser_gym.sweep import parse_spec
from caresser_gym.sweep.results import (
    RESULTS,
    SweepStore,
    check_directory,
    format_value,
    load_results,
)
from caresser_gym.sweep.spec import read_spec


def _outcome(cell, *, status="ok", **result):
    outcome = {"status": status, "seconds": 0.25, "worker_peak_rss_mb": 80.0, "host": "h", "pid": 1}
    if status == "ok":
        outcome["result"] = result or {"value": cell.params["x"] / 3, "seed": cell.seed}
    else:
        outcome |= {"error_type": "RuntimeError", "error_message": "boom", "traceback": "tb\n"}
    return outcome


def _filled(folder, spec, cells, engine="local"):
    """A store in ``folder`` that has recorded ``cells`` in that order."""
    store = SweepStore(folder, spec)
    store.open(fresh=False)
    for cell in cells:
        store.record(cell, _outcome(cell), engine)
    return store


@pytest.fixture
def spec():
    return parse_spec({"kind": "selftest", "seeds": [0, 1, 2], "grid": {"x": [1.0, 2.0]}})


def test_rows_are_ordered_by_cell_id_whatever_order_the_cells_finish_in(tmp_path, spec):
    cells = spec.cells()
    in_order, shuffled = tmp_path / "a", tmp_path / "b"
    _filled(in_order, spec, cells)
    _filled(shuffled, spec, random.Random(0).sample(cells, len(cells)), "ray")
    assert (in_order / RESULTS).read_bytes() == (shuffled / RESULTS).read_bytes()
    ids = [row["cell_id"] for row in csv.DictReader(open(in_order / RESULTS))]
    assert ids == [str(c.id) for c in cells]


def test_floats_round_trip_exactly_through_results_csv(tmp_path, spec):
    _filled(tmp_path, spec, spec.cells())
    table = load_results(tmp_path)
    assert table["value"].tolist() == [c.params["x"] / 3 for c in spec.cells()]
    assert format_value(0.1) == "0.1" and format_value(None) == "" and format_value(True) == "True"


def test_a_reopened_store_resumes_and_writes_the_bytes_of_an_uninterrupted_one(tmp_path, spec):
    cells = spec.cells()
    whole, resumed = tmp_path / "whole", tmp_path / "resumed"
    _filled(whole, spec, cells)
    _filled(resumed, spec, cells[::2])
    second = SweepStore(resumed, spec)
    second.open(fresh=False)
    assert second.finished == {c.id for c in cells[::2]}
    for cell in cells[1::2]:
        second.record(cell, _outcome(cell), "local")
    assert (whole / RESULTS).read_bytes() == (resumed / RESULTS).read_bytes()


def test_a_failed_cell_is_recorded_with_its_error_and_traceback_and_runs_again(tmp_path, spec):
    cell = spec.cells()[0]
    store = SweepStore(tmp_path, spec)
    store.open(fresh=False)
    row = store.record(cell, _outcome(cell, status="error"), "local")
    assert row["status"] == "error"
    assert (row["error_type"], row["error_message"]) == ("RuntimeError", "boom")
    assert (tmp_path / "errors" / "cell-0.txt").read_text() == "tb\n"
    assert store.finished == set()
    store.record(cell, _outcome(cell), "local")
    assert not (tmp_path / "errors" / "cell-0.txt").exists()
    assert store.finished == {0}


def test_a_result_that_contradicts_the_cells_parameters_makes_the_cell_fail(tmp_path, spec):
    cell = spec.cells()[0]
    store = SweepStore(tmp_path, spec)
    store.open(fresh=False)
    row = store.record(cell, _outcome(cell, x=5.0), "local")
    assert row["status"] == "error"
    assert "result column 'x' = 5.0 disagrees with the cell's x = 1.0" in row["error_message"]


def test_timing_columns_of_a_kind_go_to_timings_csv_not_results_csv(tmp_path):
    spec = parse_spec({"kind": "benchmark-cell", "params": {"method": "optimal", "budget": 0}})
    (cell,) = spec.cells()
    store = SweepStore(tmp_path, spec)
    store.open(fresh=False)
    store.record(
        cell, _outcome(cell, method="optimal", train_seconds=0.5, **{"return": 1.0}), "local"
    )
    assert "train_seconds" not in load_results(tmp_path).columns
    assert load_results(tmp_path, timings=True)["train_seconds"].tolist() == [0.5]


def test_leftover_temporary_files_of_a_killed_write_are_removed_on_open(tmp_path, spec):
    SweepStore(tmp_path, spec).open(fresh=False)
    leftover = tmp_path / ".results.csv.abc123.tmp"
    leftover.write_text("cell_id,se")
    (tmp_path / "errors").mkdir()
    (tmp_path / "errors" / ".cell-3.txt.xyz.tmp").write_text("")
    SweepStore(tmp_path, spec).open(fresh=False)
    assert list(tmp_path.rglob("*.tmp")) == []


def test_a_changed_spec_is_refused_naming_what_changed(tmp_path, spec):
    SweepStore(tmp_path, spec).open(fresh=False)
    other = parse_spec({"kind": "selftest", "seeds": [0, 1], "grid": {"x": [1.0, 2.0]}})
    with pytest.raises(
        ValueError, match=r"holds a sweep of another spec \(it differs in block 0: seeds\)"
    ):
        SweepStore(tmp_path, other).open(fresh=False)
    SweepStore(tmp_path, other).open(fresh=True)  # --fresh starts it anew


def test_changed_defaults_of_the_kind_are_refused_naming_the_parameter(tmp_path, spec, monkeypatch):
    from caresser_gym.sweep.kinds import Parameter
    from caresser_gym.sweep.selftest import SELFTEST

    SweepStore(tmp_path, spec).open(fresh=False)
    monkeypatch.setitem(SELFTEST.parameters, "y", Parameter((int,), 5))
    with pytest.raises(ValueError, match=r"the defaults of kind 'selftest' \(y: 1 -> 5\)"):
        SweepStore(tmp_path, spec).open(fresh=False)


def test_a_sweep_recorded_before_a_parameter_left_the_identity_resumes(tmp_path, spec, monkeypatch):
    from caresser_gym.sweep.kinds import Parameter
    from caresser_gym.sweep.selftest import SELFTEST

    SweepStore(tmp_path, spec).open(fresh=False)  # recorded while y counted in the identity
    recorded = json.loads((tmp_path / "sweep.json").read_text())["spec_sha256"]
    monkeypatch.setitem(SELFTEST.parameters, "y", Parameter((int,), 1, in_identity=False))
    assert spec.sha256() != recorded == spec.sha256(keep=["y"])
    SweepStore(tmp_path, spec).open(fresh=False)  # resumes, and the marker takes the new hash
    assert json.loads((tmp_path / "sweep.json").read_text())["spec_sha256"] == spec.sha256()
    # Its default changed, the parameter's cells are other cells: still refused.
    monkeypatch.setitem(SELFTEST.parameters, "y", Parameter((int,), 5, in_identity=False))
    SweepStore(tmp_path / "other", spec).open(fresh=False)
    monkeypatch.setitem(SELFTEST.parameters, "y", Parameter((int,), 1))
    with pytest.raises(ValueError, match=r"holds a sweep of another spec"):
        SweepStore(tmp_path / "other", spec).open(fresh=False)


def test_the_marker_says_the_project_made_the_directory(tmp_path, spec):
    SweepStore(tmp_path, spec).open(fresh=False, spec_text="kind = 'selftest'\n")
    marker = json.loads((tmp_path / "sweep.json").read_text())
    assert marker["format"] == "caresser-sweep/1"
    assert marker["created_by"].startswith("caresser-gym ")
    assert marker["spec_sha256"] == spec.sha256() and marker["cells"] == 6
    assert (tmp_path / "spec.toml").read_text() == "kind = 'selftest'\n"


def test_a_directory_the_project_did_not_create_is_refused_and_fresh_is_refused_there(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match=r"is not empty and is not a sweep directory"):
        check_directory(tmp_path, fresh=False)
    with pytest.raises(
        ValueError, match=r"--fresh clears only a directory that caresser sweep created"
    ):
        check_directory(tmp_path, fresh=True)
    with pytest.raises(ValueError, match=r"is a file, not a directory"):
        check_directory(tmp_path / "notes.txt", fresh=False)
    check_directory(tmp_path / "new", fresh=True)  # a missing or empty directory is fine


def _lines(folder):
    return (folder / RESULTS).read_text(encoding="utf-8").splitlines(keepends=True)


def _line(i, change):
    """An edit of a file's lines: line ``i`` (0: the header) changed."""
    return lambda lines: [*lines[:i], change(lines[i]), *lines[i + 1 :]]


# Each edit of a results.csv of 6 finished cells (header: cell_id,job,seed,x,status,value) and
# the line the refusal names. A row only trusted as it was written (issue 23).
TAMPERED = {
    "a changed value": (_line(3, lambda t: t.replace(",ok,", ",ok,9")), 4),
    "a changed seed": (_line(2, lambda t: t.replace(",1,", ",7,", 1)), 3),
    "a changed setting": (_line(2, lambda t: t.replace(",1.0,", ",3.0,")), 3),
    "a duplicate cell_id": (lambda lines: [*lines, lines[1]], 8),
    "the id ' 4'": (_line(5, lambda t: " " + t), 6),
    "the id '+4'": (_line(5, lambda t: "+" + t), 6),
    "the id '04'": (_line(5, lambda t: "0" + t), 6),
    "a non-ASCII digit": (_line(5, lambda t: "\u0664" + t[1:]), 6),
    "the id '1_0'": (_line(2, lambda t: "1_0" + t[1:]), 3),
    "a truncated last row": (_line(6, lambda t: t[: t.index(",ok")]), 7),
    "status ok with no values": (_line(6, lambda t: t[: t.index(",ok") + 3] + ",\n"), 7),
    "an unknown status": (_line(2, lambda t: t.replace(",ok,", ",done,")), 3),
    "a renamed column": (_line(0, lambda t: t.replace("status", "state")), 1),
    "an unclosed quote": (_line(3, lambda t: '2,selftest,"2,1.0,ok,1\n'), 4),
    "a NUL byte": (_line(3, lambda t: t.replace("ok", "o\0k")), 4),
    "an extra field": (_line(2, lambda t: t.rstrip("\n") + ",extra\n"), 3),
    "a row of another sweep": (lambda lines: [*lines, "9,selftest,0,1.0,ok,1\n"], 8),
}


@pytest.mark.parametrize("how", list(TAMPERED))
def test_a_tampered_results_csv_is_refused_naming_the_file_and_line(tmp_path, spec, how):
    _filled(tmp_path, spec, spec.cells())
    edit, line = TAMPERED[how]
    (tmp_path / RESULTS).write_text("".join(edit(_lines(tmp_path))), encoding="utf-8")
    files = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    with pytest.raises(ValueError) as refused:
        SweepStore(tmp_path, spec).open(fresh=False)
    message = str(refused.value)
    assert f"results.csv' line {line}" in message and "\n" not in message, message
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()} == files


def test_a_deleted_line_runs_its_cell_again(tmp_path, spec):
    _filled(tmp_path, spec, spec.cells())
    lines = _lines(tmp_path)
    (tmp_path / RESULTS).write_text("".join(lines[:3] + lines[4:]), encoding="utf-8")
    store = SweepStore(tmp_path, spec)
    store.open(fresh=False)
    assert store.finished == {0, 1, 3, 4, 5}


def test_a_kill_between_the_two_renames_leaves_a_cell_that_runs_again(tmp_path, spec):
    cells = spec.cells()
    store = _filled(tmp_path, spec, [])
    store.record(cells[0], _outcome(cells[0], status="error"), "local")
    before = (tmp_path / RESULTS).read_bytes()
    store.record(cells[0], _outcome(cells[0]), "local")  # now ok: the timing's digest is new
    (tmp_path / RESULTS).write_bytes(before)  # as if killed before results.csv was renamed
    again = SweepStore(tmp_path, spec)
    again.open(fresh=False)
    assert again.finished == set() and again.rows[0]["status"] == "error"


def _without_digests(folder):
    """timings.csv as an earlier version wrote it: no row_sha256 column."""
    timings = (folder / "timings.csv").read_text().splitlines()
    column = timings[0].split(",").index("row_sha256")
    kept = [",".join(f for i, f in enumerate(line.split(",")) if i != column) for line in timings]
    (folder / "timings.csv").write_text("\n".join(kept) + "\n")


def test_rows_of_an_earlier_version_without_digests_are_checked_for_their_cells(tmp_path, spec):
    _filled(tmp_path, spec, spec.cells())
    _without_digests(tmp_path)
    store = SweepStore(tmp_path, spec)
    store.open(fresh=False)
    assert store.finished == {c.id for c in spec.cells()}


@pytest.fixture
def history_kind(monkeypatch):
    """A kind with a large-value column, registered for one test only (the registry is the
    process's: a kind left in it would be seen by every later test in the worker)."""
    from caresser_gym.sweep import kinds

    kind = kinds.JobKind(
        name="test-large-values",
        run=lambda params, seed: {},
        parameters={"x": kinds.Parameter((float,), 0.0)},
        description="a test kind whose rows carry a value stored beside the CSV",
        file_columns=("history",),
    )
    monkeypatch.setitem(kinds._REGISTRY, kind.name, kind)
    return kind


def test_large_values_are_stored_beside_the_csv_and_read_back(tmp_path, history_kind):
    spec = parse_spec({"kind": "test-large-values", "seeds": [0, 1]})
    cells = spec.cells()
    big = json.dumps({"gap": [0.1] * 30_000})  # about 150 KB, over the csv module's 128 KiB
    store = SweepStore(tmp_path, spec)
    store.open(fresh=False)
    store.record(cells[0], _outcome(cells[0], history=big, value=1), "local")
    assert "history" not in (tmp_path / RESULTS).read_text()
    assert (tmp_path / "values" / "history" / "cell-0.txt").read_text() == big
    again = SweepStore(tmp_path, spec)
    again.open(fresh=False)
    assert again.finished == {0}
    again.record(cells[1], _outcome(cells[1], value=2), "local")
    table = load_results(tmp_path, files=True)
    assert table["history"].iloc[0] == big and table["history"].isna().tolist() == [False, True]
    SweepStore(tmp_path, spec).open(fresh=True)
    assert not (tmp_path / "values").exists()


def test_a_wide_results_file_gets_its_stored_and_parameter_columns_without_a_warning(
    tmp_path, history_kind
):
    # pandas 3 reads each CSV column into a block of its own: inserting a column one at a time
    # into a frame of over 100 blocks warns (PerformanceWarning), as a study's rows did.
    path = tmp_path / "wide.toml"
    path.write_text('kind = "test-large-values"\nseeds = [0, 1]\n[grid]\nx = [0.5]\n')
    spec, text = read_spec(path)
    cells = spec.cells()
    wide = {f"m{i:03d}": float(i) for i in range(120)}
    store = SweepStore(tmp_path / "out", spec)
    store.open(fresh=False, spec_text=text)
    store.record(cells[0], _outcome(cells[0], history="h0", **wide), "local")
    store.record(cells[1], _outcome(cells[1], **wide), "local")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        table = load_results(tmp_path / "out", files=True, parameters=True)
    plain = load_results(tmp_path / "out")
    assert list(table.columns) == [*plain.columns, "history"]  # x is a column already
    assert table["history"].tolist()[0] == "h0" and table["history"].isna().tolist()[1]
    assert table["x"].tolist() == [0.5, 0.5] and table["m119"].tolist() == [119.0, 119.0]
    assert table.drop(columns="history").equals(plain)


def test_an_earlier_versions_large_field_in_the_csv_does_not_stop_a_resume(tmp_path, spec):
    _filled(tmp_path, spec, spec.cells()[:1])
    lines = _lines(tmp_path)
    big = "h" * 200_000  # the csv module refuses a field over 131072 characters by default
    header, row = lines[0].rstrip("\n") + ",irl_history\n", lines[1].rstrip("\n") + f",{big}\n"
    (tmp_path / RESULTS).write_text(header + row)
    _without_digests(tmp_path)
    store = SweepStore(tmp_path, spec)
    store.open(fresh=False)
    assert store.finished == {0} and store.rows[0]["irl_history"] == big


def test_a_marker_whose_identity_is_not_a_sweeps_is_not_a_sweeps_marker(tmp_path, spec):
    SweepStore(tmp_path, spec).open(fresh=False)
    marker = json.loads((tmp_path / "sweep.json").read_text())
    (tmp_path / "sweep.json").write_text(json.dumps(marker | {"identity": "x"}))
    with pytest.raises(ValueError, match=r"is not empty and is not a sweep directory"):
        check_directory(tmp_path, fresh=False)
