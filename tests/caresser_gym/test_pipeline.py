"""Tests of the CARESSER loop (caresser_gym.pipeline): Alg. 3 offline and online, the
simulated study's artefacts, reproducibility, resumption and bad input."""

import dataclasses
import filecmp
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from caresser_gym.bn.inference import patient_outcome_table
from caresser_gym.goal import GoalConfig, Tracker
from caresser_gym.logs import read_log
from caresser_gym.metrics import action_match, model_distance
from caresser_gym.patients import default_patient_dir
from caresser_gym.pipeline import (
    Caresser,
    CaresserConfig,
    completed_sessions,
    mean_score,
    run_study,
    session_dir,
)
from caresser_gym.policy import LearningConfig, Policy
from caresser_gym.virtual import load_virtual

SMALL = CaresserConfig(
    goal=GoalConfig(epochs=2, runs=25),
    learning=LearningConfig(max_iterations=200),
    sessions=3,
)


@pytest.fixture(scope="module")
def truth():
    return load_virtual(default_patient_dir() / "truth")


def test_offline_policy_agrees_with_the_therapist_clearly_more_than_a_uniform_random_policy(truth):
    therapist = truth[1]
    caresser = Caresser.from_folder(default_patient_dir())
    result = caresser.offline(np.random.default_rng(0))
    layout = result.learned.policy.layout
    states = np.flatnonzero(layout.reachable)
    preferred = therapist.preferred_levels(layout)
    learned = action_match(result.learned.policy.levels, preferred, states)
    # A uniform random policy picks the preferred level with probability 1 / L in each state.
    rng = np.random.default_rng(1)
    random_match = np.mean(
        [action_match(rng.integers(0, 7, layout.n_states), preferred, states) for _ in range(200)]
    )
    assert random_match == pytest.approx(1 / 7, abs=0.02)
    assert learned >= 0.6
    assert learned >= 3 * random_match


def test_online_dirichlet_updates_move_the_patient_model_toward_the_true_patient(truth):
    patient = truth[0]
    patient = dataclasses.replace(patient, drift=0.0)  # a stationary truth to converge to
    config = dataclasses.replace(SMALL, update="dirichlet", confidence=3.0)
    caresser = Caresser.from_folder(default_patient_dir(), config)
    result = caresser.offline(np.random.default_rng(0))
    true_table = patient_outcome_table(patient.model)
    distances = [model_distance(patient_outcome_table(result.profile.patient), true_table)]
    for k in range(10):
        _, log = patient.play(
            result.learned.policy.probabilities, np.random.default_rng(100 + k), session=7 + k
        )
        result = caresser.update(log, np.random.default_rng(200 + k))
        distances.append(model_distance(patient_outcome_table(result.profile.patient), true_table))
    slope = np.polyfit(np.arange(len(distances)), distances, 1)[0]
    assert distances[-1] < distances[0] - 0.02
    assert slope < 0


def test_the_tracker_mode_follows_the_session_score(truth):
    patient, _ = truth
    caresser = Caresser.from_folder(default_patient_dir(), SMALL)
    caresser.offline(np.random.default_rng(0))
    log = patient.play(Policy.uniform().probabilities, np.random.default_rng(3), session=7)[1]
    result = caresser.update(log, np.random.default_rng(4))
    expected = caresser.expected_score
    if len(log) > expected + SMALL.threshold:
        assert result.mode is Tracker.HELP
    elif len(log) < expected - SMALL.threshold:
        assert result.mode is Tracker.CHALLENGE
    else:
        assert result.mode is Tracker.NEUTRAL
    assert caresser.robot_logs[-1].equals(log)


def test_mean_score_is_the_mean_number_of_moves():
    logs = [pd.DataFrame({"x": range(n)}) for n in (10, 12, 8)]
    assert mean_score(logs) == 10.0
    with pytest.raises(ValueError, match="at least one session log"):
        mean_score([])


def test_a_bad_session_log_raises_and_leaves_the_model_intact(truth):
    patient, _ = truth
    caresser = Caresser.from_folder(default_patient_dir(), SMALL)
    caresser.offline(np.random.default_rng(0))
    before = caresser.profile
    log = patient.play(Policy.uniform().probabilities, np.random.default_rng(3), session=7)[1]
    bad = log.copy()
    bad.loc[1, "attempt"] = 9
    with pytest.raises(ValueError, match=r"robot session log row 1 .*attempt"):
        caresser.update(bad, np.random.default_rng(4))
    unknown = log.copy()
    unknown.loc[0, "outcome"] = "brilliant"
    with pytest.raises(ValueError, match="unknown state 'brilliant'"):
        caresser.update(unknown, np.random.default_rng(4))
    assert caresser.profile is before
    assert caresser.robot_logs == []
    caresser.update(log, np.random.default_rng(4))  # a good log still works afterwards
    assert len(caresser.robot_logs) == 1


def test_update_before_offline_is_an_error():
    caresser = Caresser.from_folder(default_patient_dir(), SMALL)
    with pytest.raises(ValueError, match="offline"):
        caresser.update(caresser.therapist_logs[0], np.random.default_rng(0))


def test_a_bad_questionnaire_gives_a_clear_error(tmp_path):
    folder = tmp_path / "patient"
    folder.mkdir()
    data = json.loads((default_patient_dir() / "questionnaire.json").read_text())
    data["correct_after_level"]["lev_3"] = 7
    (folder / "questionnaire.json").write_text(json.dumps(data))
    with pytest.raises(
        ValueError, match=r"correct_after_level\.lev_3 must be a score in 0..5, got 7"
    ):
        Caresser.from_folder(folder)


def test_a_patient_folder_without_therapist_logs_is_an_error(tmp_path):
    folder = tmp_path / "patient"
    folder.mkdir()
    (folder / "questionnaire.json").write_text(
        (default_patient_dir() / "questionnaire.json").read_text()
    )
    with pytest.raises(ValueError, match="no therapist_session"):
        Caresser.from_folder(folder)


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="update must be 'blend' or 'dirichlet'"):
        CaresserConfig(update="average")
    with pytest.raises(ValueError, match="alpha must be in"):
        CaresserConfig(alpha=1.5)
    with pytest.raises(ValueError, match="sessions must be a positive int"):
        CaresserConfig(sessions=0)


def test_config_round_trips_through_a_dict():
    config = dataclasses.replace(SMALL, update="dirichlet", goal=GoalConfig(mode=Tracker.HELP))
    assert CaresserConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "full"
    summary = run_study(default_patient_dir(), out, seed=7, config=SMALL)
    return out, summary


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


def test_a_run_directory_with_other_settings_is_refused(full_run):
    out, _ = full_run
    with pytest.raises(ValueError, match="other settings"):
        run_study(default_patient_dir(), out, seed=8, config=SMALL)
    with pytest.raises(ValueError, match="already holds a run"):
        run_study(default_patient_dir(), out, seed=7, config=SMALL, resume=False)


def test_overwrite_starts_the_run_again(tmp_path):
    out = tmp_path / "run"
    small = dataclasses.replace(SMALL, sessions=1)
    run_study(default_patient_dir(), out, seed=1, config=small)
    (out / "stale.txt").write_text("old")
    run_study(default_patient_dir(), out, seed=2, config=small, overwrite=True)
    assert not (out / "stale.txt").exists()
    assert json.loads((Path(out) / "config.json").read_text())["seed"] == 2
