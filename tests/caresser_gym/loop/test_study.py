"""Tests of caresser_gym.loop.study: a simulated study's artefacts, reproducibility, resumption
and its run directory."""

from __future__ import annotations

import dataclasses
import filecmp
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from references import scripted_log

from caresser_gym.learning.policy import LearningConfig, Policy
from caresser_gym.loop.caresser import Caresser, CaresserConfig
from caresser_gym.loop.study import (
    check_run_dir,
    completed_sessions,
    restore_run,
    run_meta,
    run_study,
    session_dir,
    summary_measures,
    therapist_rows,
)
from caresser_gym.patients.profile import default_patient_dir, load_profile_folder
from caresser_gym.records.lock import LOCK_NAME
from caresser_gym.records.logs import read_log, session_log
from caresser_gym.sim.goal import GoalConfig

SMALL = CaresserConfig(
    goal=GoalConfig(epochs=2, runs=25),
    learning=LearningConfig(max_iterations=200),
    sessions=3,
)


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "full"
    summary = run_study(default_patient_dir(), out, seed=7, config=SMALL)
    return out, summary


@pytest.mark.slow  # plays whole studies
def test_a_run_writes_every_session_artefact_and_a_summary(full_run):
    out, summary = full_run
    assert completed_sessions(out) == SMALL.sessions
    for k in range(SMALL.sessions + 1):
        names = {p.name for p in session_dir(out, k).iterdir()}
        expected = {
            "patient.bif",
            "therapist.bif",
            "profile.json",
            "episodes.csv",
            "reward.csv",
            "policy.json",
            "metrics.json",
        }
        assert expected | ({"log.csv"} if k else set()) == names
    assert list(summary["phase"]) == ["therapist"] * 6 + ["robot"] * SMALL.sessions
    assert list(summary["session"]) == list(range(1, 7 + SMALL.sessions))
    # The robot session logs are valid logs numbered after the six therapist sessions.
    log = read_log(session_dir(out, 2) / "log.csv")
    assert set(log["session"]) == {8}
    assert (out / "summary.csv").is_file()
    metrics = json.loads((session_dir(out, 1) / "metrics.json").read_text())
    assert {
        "attempts",
        "rating",
        "tracker_mode",
        "policy_match_therapist",
        "model_distance_to_truth",
    } <= set(metrics)
    assert 1 <= metrics["rating"] <= 5


@pytest.mark.slow  # plays whole studies
def test_the_same_seed_gives_byte_identical_policies_and_logs(full_run, tmp_path):
    out, _ = full_run
    again = tmp_path / "again"
    run_study(default_patient_dir(), again, seed=7, config=SMALL)
    for k in range(SMALL.sessions + 1):
        names = ["policy.json", "reward.csv", "episodes.csv", "patient.bif", "metrics.json"] + (
            ["log.csv"] if k else []
        )
        for name in names:
            assert filecmp.cmp(
                session_dir(out, k) / name, session_dir(again, k) / name, shallow=False
            ), (k, name)
    other = tmp_path / "other"
    run_study(default_patient_dir(), other, seed=8, config=dataclasses.replace(SMALL, sessions=1))
    assert not filecmp.cmp(
        session_dir(out, 1) / "log.csv", session_dir(other, 1) / "log.csv", shallow=False
    )


@pytest.mark.slow  # plays whole studies
def test_resuming_an_interrupted_run_gives_the_uninterrupted_result(full_run, tmp_path):
    out, summary = full_run
    resumed = tmp_path / "resumed"
    run_study(default_patient_dir(), resumed, seed=7, config=SMALL, stop_after=1)
    assert completed_sessions(resumed) == 1
    # An interruption in the middle of session 2 leaves files but no metrics.json.
    (session_dir(resumed, 2)).mkdir()
    (session_dir(resumed, 2) / "log.csv").write_text("garbage")
    summary_resumed = run_study(default_patient_dir(), resumed, seed=7, config=SMALL)
    pd.testing.assert_frame_equal(summary, summary_resumed)
    for k in range(SMALL.sessions + 1):
        for path in sorted(session_dir(out, k).iterdir()):
            assert filecmp.cmp(path, session_dir(resumed, k) / path.name, shallow=False), (
                k,
                path.name,
            )


@pytest.mark.slow  # plays whole studies
def test_a_run_directory_with_other_settings_is_refused(full_run):
    out, _ = full_run
    with pytest.raises(ValueError, match=r"other settings \(seed: 7 -> 8\)"):
        run_study(default_patient_dir(), out, seed=8, config=SMALL)
    with pytest.raises(ValueError, match="already holds a run"):
        run_study(default_patient_dir(), out, seed=7, config=SMALL, resume=False)


@pytest.mark.slow  # plays whole studies
def test_overwrite_starts_the_run_again(tmp_path):
    out = tmp_path / "run"
    small = dataclasses.replace(SMALL, sessions=1)
    run_study(default_patient_dir(), out, seed=1, config=small)
    (out / "stale.txt").write_text("old")
    run_study(default_patient_dir(), out, seed=2, config=small, overwrite=True)
    assert not (out / "stale.txt").exists()
    assert json.loads((Path(out) / "config.json").read_text())["seed"] == 2


@pytest.mark.slow  # plays a study
def test_restore_run_rebuilds_the_loop_where_the_run_stopped(tmp_path):
    out = tmp_path / "run"
    fresh = Caresser.from_folder(default_patient_dir(), SMALL)
    assert restore_run(fresh, out) == (-1, None) and fresh.profile is None
    run_study(default_patient_dir(), out, seed=7, config=SMALL, stop_after=2)
    caresser = Caresser.from_folder(default_patient_dir(), SMALL)
    done, policy = restore_run(caresser, out)
    assert done == 2
    saved_policy = Policy.load(session_dir(out, 2) / "policy.json")
    np.testing.assert_array_equal(policy.probabilities, saved_policy.probabilities)
    saved = load_profile_folder(session_dir(out, 2))
    np.testing.assert_array_equal(caresser.profile.outcome_table, saved.outcome_table)
    assert len(caresser.robot_logs) == 2
    for k, log in enumerate(caresser.robot_logs, start=1):
        pd.testing.assert_frame_equal(log.table, read_log(session_dir(out, k) / "log.csv"))


def test_a_run_directory_is_started_empty_and_refused_when_it_holds_something_else(tmp_path):
    meta = run_meta("patients/p1", 3, SMALL)
    assert meta == json.loads(json.dumps(meta)) and meta["format"] == "caresser-run/1"
    locked = tmp_path / "locked"  # a lock taken before the check does not count as content
    locked.mkdir()
    (locked / LOCK_NAME).write_text("")
    check_run_dir(locked, meta, resume=True)
    assert json.loads((locked / "config.json").read_text()) == meta
    check_run_dir(locked, meta, resume=True)  # the same run: resumed
    with pytest.raises(ValueError, match="already holds a run; resume it or pass overwrite"):
        check_run_dir(locked, meta, resume=False)
    other = run_meta("patients/p1", 3, dataclasses.replace(SMALL, alpha=0.5))
    with pytest.raises(ValueError, match=r"other settings \(config.alpha: 0.6 -> 0.5\); use"):
        check_run_dir(locked, other, resume=True)
    (tmp_path / "thesis").mkdir()
    (tmp_path / "thesis" / "chapter1.tex").write_text("keep")
    with pytest.raises(ValueError, match=r"'.*thesis' is not empty and holds no CARESSER run"):
        check_run_dir(tmp_path / "thesis", meta, resume=True)
    assert sorted(p.name for p in (tmp_path / "thesis").iterdir()) == ["chapter1.tex"]
    (tmp_path / "notes").write_text("")
    with pytest.raises(ValueError, match=r"run directory '.*notes' is a file"):
        check_run_dir(tmp_path / "notes", meta, resume=True)


def test_summary_rows_count_each_session_as_a_hand_count_does():
    placed = scripted_log("WWWW" + "C" * 4, session=1)  # token 1 placed by the therapist
    placed.loc[0, "assistance"] = "lev_6"
    timed_out = scripted_log("TC" + "C" * 4, session=2, level="lev_5")
    rows = therapist_rows([session_log(placed), session_log(timed_out)])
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
    assert summary_measures(metrics | {"level_counts": [1, 0, 2], "rating": 4})["mean_level"] == (
        pytest.approx(4 / 3)
    )
