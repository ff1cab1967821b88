"""The app's run directory layout (caresser_gym.app.core): its marker, refused where it does not
belong, and the summary rows of its sessions."""

from __future__ import annotations

import dataclasses
import json

import pytest
from app_helpers import SMALL
from references import scripted_log

from caresser_gym.app import core
from caresser_gym.cli import main
from caresser_gym.records.lock import LOCK_NAME
from caresser_gym.records.logs import session_log


def test_a_run_directory_is_started_empty_and_refused_when_it_holds_something_else(tmp_path):
    meta = core.run_meta("patients/p1", 3, SMALL)
    assert meta == json.loads(json.dumps(meta)) and meta["format"] == "caresser-app-run/1"
    locked = tmp_path / "locked"  # a lock taken before the check does not count as content
    locked.mkdir()
    (locked / LOCK_NAME).write_text("")
    core.check_run_dir(locked, meta, resume=True)
    assert json.loads((locked / "config.json").read_text()) == meta
    core.check_run_dir(locked, meta, resume=True)  # the same run: resumed
    with pytest.raises(ValueError, match="already holds a run; resume it or pass overwrite"):
        core.check_run_dir(locked, meta, resume=False)
    other = core.run_meta("patients/p1", 3, dataclasses.replace(SMALL, alpha=0.5))
    with pytest.raises(ValueError, match=r"other settings \(config.alpha: 0.6 -> 0.5\); use"):
        core.check_run_dir(locked, other, resume=True)
    (tmp_path / "thesis").mkdir()
    (tmp_path / "thesis" / "chapter1.tex").write_text("keep")
    with pytest.raises(ValueError, match=r"'.*thesis' is not empty and holds no CARESSER app run"):
        core.check_run_dir(tmp_path / "thesis", meta, resume=True)
    assert sorted(p.name for p in (tmp_path / "thesis").iterdir()) == ["chapter1.tex"]
    (tmp_path / "notes").write_text("")
    with pytest.raises(ValueError, match=r"run directory '.*notes' is a file"):
        core.check_run_dir(tmp_path / "notes", meta, resume=True)


def test_caresser_run_and_update_refuse_an_app_directory_and_leave_it_as_it_was(tmp_path, capsys):
    run_dir = tmp_path / "app"
    core.check_run_dir(run_dir, core.app_run_meta(0, SMALL), resume=True)
    (run_dir / "session_00").mkdir()
    (run_dir / "session_00" / "metrics.json").write_text("{}")
    before = {p: p.read_bytes() for p in run_dir.rglob("*") if p.is_file()}
    log = tmp_path / "log.csv"
    log.write_text("x")
    for argv in (
        ["run", "--out", str(run_dir), "--fresh", "--quiet"],
        ["run", "--out", str(run_dir), "--quiet"],
        ["update", str(run_dir), str(log)],
    ):
        assert main(argv) != 0
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and str(run_dir) in lines[0], lines
    assert {p: p.read_bytes() for p in run_dir.rglob("*") if p.is_file()} == before


def test_summary_rows_count_each_session_as_a_hand_count_does():
    placed = scripted_log("WWWW" + "C" * 4, session=1)  # token 1 placed by the therapist
    placed.loc[0, "assistance"] = "lev_6"
    timed_out = scripted_log("TC" + "C" * 4, session=2, level="lev_5")
    rows = core.therapist_rows([session_log(placed), session_log(timed_out)])
    assert rows == [
        {
            "phase": "therapist",
            "session": 1,
            "attempts": 8,
            "mistakes": 4,
            "timeouts": 0,
            "tokens_by_therapist": 1,
            "mean_level": (6 + 7 * 2) / 8,
        },
        {
            "phase": "therapist",
            "session": 2,
            "attempts": 6,
            "mistakes": 0,
            "timeouts": 1,
            "tokens_by_therapist": 0,
            "mean_level": 5.0,
        },
    ]
    metrics = {"attempts": 3, "mistakes": 1, "timeouts": 1, "tokens_by_therapist": 0}
    assert core.summary_measures(metrics | {"level_counts": [1, 0, 2], "rating": 4})[
        "mean_level"
    ] == pytest.approx(4 / 3)
