"""Tests of caresser_gym.studies.rundir: a simulated study's run directory (its layout, bytes,
resumption, lock and refusals) and real session logs folded into a run."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from budgets import SMALL

from caresser_gym.bn.inference import patient_outcome_table
from caresser_gym.learning.policy import Policy
from caresser_gym.loop.caresser import Caresser
from caresser_gym.patients.profile import default_patient_dir, load_profile_folder
from caresser_gym.patients.virtual import load_virtual
from caresser_gym.patients.world import session_rng
from caresser_gym.records.lock import LockHeld, acquire
from caresser_gym.records.logs import read_log
from caresser_gym.sim.goal import GoalConfig
from caresser_gym.studies.metrics import model_distance
from caresser_gym.studies.rundir import (
    OFFLINE,
    completed_sessions,
    read_run_config,
    run_patient_study,
    run_steps,
    step_name,
    step_result,
    study_summary,
    update_run,
)

pytestmark = pytest.mark.slow  # every test plays whole studies

STEP_FILES = {
    "patient.bif",
    "therapist.bif",
    "profile.json",
    "episodes.csv",
    "reward.csv",
    "policy.json",
    "learned.json",
}


def tree(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (relative path -> bytes), the lock file excluded."""
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != ".lock"
    }


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "full"
    summary = run_patient_study(default_patient_dir(), out, seed=7, config=SMALL)
    return out, summary


def test_step_folders_say_which_session_was_played_and_which_policy_it_produced(full_run):
    out, summary = full_run
    names = [p.name for p in run_steps(out)]
    assert names == [
        "offline_to_policy_01",
        "session_07_to_policy_02",
        "session_08_to_policy_03",
        "session_09_to_policy_04",
    ]
    assert completed_sessions(out) == SMALL.sessions
    assert {p.name for p in (out / OFFLINE).iterdir()} == STEP_FILES
    for k, step in enumerate(run_steps(out)[1:], start=1):
        assert {p.name for p in step.iterdir()} == STEP_FILES | {"log.csv", "played.json"}
        # The log, the played measures and the learnt ones agree on the numbering.
        assert set(read_log(step / "log.csv")["session"]) == {6 + k}
        played = json.loads((step / "played.json").read_text())
        assert (played["session"], played["robot_session"], played["policy"]) == (6 + k, k, k)
        learned = json.loads((step / "learned.json").read_text())
        assert (learned["policy"], learned["for_session"]) == (k + 1, 7 + k)
        assert played["attempts"] == len(read_log(step / "log.csv"))
    assert sorted(p.name for p in (out / "patient").iterdir()) == ["questionnaire.json"] + [
        f"therapist_session_{i}.csv" for i in range(1, 7)
    ]
    assert list(summary["phase"]) == ["therapist"] * 6 + ["robot"] * SMALL.sessions
    assert list(summary["session"]) == list(range(1, 7 + SMALL.sessions))
    robot = summary[summary["phase"] == "robot"]
    assert list(robot["policy"]) == [1, 2, 3]
    # A robot row's GOAL and match numbers are those of the policy it played.
    offline = json.loads((out / OFFLINE / "learned.json").read_text())
    assert robot["goal_mean_attempts"].iloc[0] == offline["goal_mean_attempts"]
    assert robot["policy_match_therapist"].iloc[0] == offline["policy_match_therapist"]
    assert summary["policy"].isna().sum() == 6 and robot["rating"].between(1, 5).all()
    pd.testing.assert_frame_equal(study_summary(out), summary)
    assert read_run_config(out).config == SMALL and read_run_config(out).seed == 7


def test_the_model_distance_compares_the_planning_model_with_the_truth_of_the_session_it_plans(
    full_run,
):
    # The networks of step k (0: the offline phase) plan robot session k + 1, played as
    # session 6 + k + 1 (the patient drifts over all the sessions); a robot row of the summary
    # reports the distance of the model it was played with.
    out, summary = full_run
    patient, _ = load_virtual(default_patient_dir() / "truth")
    robot = summary[summary["phase"] == "robot"].reset_index(drop=True)
    for k, step in enumerate(run_steps(out)):
        profile = load_profile_folder(step)
        learned = json.loads((step / "learned.json").read_text())
        assert learned["for_session"] == 6 + k + 1
        truth = patient_outcome_table(patient.at_session(6 + k + 1))
        expected = model_distance(patient_outcome_table(profile.patient), truth)
        assert learned["model_distance_to_truth"] == pytest.approx(expected, abs=1e-12)
        stale = model_distance(
            patient_outcome_table(profile.patient),
            patient_outcome_table(patient.at_session(max(k, 1))),
        )
        assert expected != stale  # the old comparison, with a therapist-phase truth
        if k < SMALL.sessions:
            assert robot.loc[k, "model_distance_to_truth"] == pytest.approx(
                learned["model_distance_to_truth"], abs=1e-12
            )


def test_the_same_seed_gives_byte_identical_run_directories(full_run, tmp_path):
    out, _ = full_run
    again = tmp_path / "again"
    run_patient_study(default_patient_dir(), again, seed=7, config=SMALL)
    assert tree(again) == tree(out)
    other = tmp_path / "other"
    run_patient_study(
        default_patient_dir(), other, seed=8, config=dataclasses.replace(SMALL, sessions=1)
    )
    log = "session_07_to_policy_02/log.csv"
    assert tree(other)[log] != tree(out)[log]


def test_a_resumed_run_equals_the_uninterrupted_one_and_removes_temporaries(full_run, tmp_path):
    out, summary = full_run
    resumed = tmp_path / "resumed"
    run_patient_study(default_patient_dir(), resumed, seed=7, config=SMALL, stop_after=1)
    assert completed_sessions(resumed) == 1
    # What a writer killed in the middle of the next step leaves: temporaries only.
    (resumed / ".session_08_to_policy_03.k1ll3d_x.tmp").mkdir()
    (resumed / ".session_08_to_policy_03.k1ll3d_x.tmp" / "log.csv").write_text("garbage")
    (resumed / ".summary.csv.abcdefgh.tmp").write_bytes(b"")
    summary_resumed = run_patient_study(default_patient_dir(), resumed, seed=7, config=SMALL)
    pd.testing.assert_frame_equal(summary, summary_resumed)
    assert tree(resumed) == tree(out)
    assert not [p for p in resumed.rglob("*") if p.name.endswith(".tmp")]


RULES = {
    "frozen": {"update": "frozen"},
    "corrections": {"therapist_update": "corrections"},
    "dirichlet-corrections": {"update": "dirichlet", "therapist_update": "corrections"},
}


def rule_config(rule: str, sessions: int = 3):
    return dataclasses.replace(SMALL, sessions=sessions, **RULES[rule])


@pytest.fixture(scope="module")
def whole_run(tmp_path_factory):
    """Factory: ``whole_run(rule)``, the uninterrupted run of seed 5 under ``RULES[rule]``
    (three sessions), played once per module; tests only read it."""
    runs = {}

    def get(rule: str) -> Path:
        if rule not in runs:
            runs[rule] = tmp_path_factory.mktemp(rule) / "whole"
            run_patient_study(default_patient_dir(), runs[rule], seed=5, config=rule_config(rule))
        return runs[rule]

    return get


@pytest.mark.parametrize("rule", RULES)
def test_a_resumed_run_of_any_update_rule_equals_the_uninterrupted_one(rule, whole_run, tmp_path):
    # A frozen loop plays its last result again, and a corrections loop counts every earlier
    # session's labels: both come back from the run directory alone.
    config = rule_config(rule)
    whole, resumed = whole_run(rule), tmp_path / "resumed"
    for stop in (0, 2):
        run_patient_study(default_patient_dir(), resumed, seed=5, config=config, stop_after=stop)
    run_patient_study(default_patient_dir(), resumed, seed=5, config=config)
    assert tree(resumed) == tree(whole)
    played = json.loads((whole / step_name(8, 3) / "played.json").read_text())
    moves = len(read_log(whole / step_name(8, 3) / "log.csv"))
    assert len(played["corrections"]) == moves and max(played["corrections"]) >= 0


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ({"irl_iterations": "3"}, r"irl_iterations must be of type int, got '3'"),
        ({"irl_converged": 1}, r"irl_converged must be of type bool, got 1"),
        ({"epsilon": True}, r"epsilon must be of type number, got True"),
        ({"validation": None}, r"validation must be of type str, got None"),
        ({"tracker_mode": "sideways"}, r"tracker_mode must be one of \['neutral', .*'sideways'"),
    ],
)
def test_a_step_s_result_comes_back_from_its_files_and_a_bad_record_is_refused(
    full_run, edit, message
):
    out, _ = full_run
    caresser = Caresser.from_folder(default_patient_dir(), SMALL)
    record = json.loads((out / OFFLINE / "learned.json").read_text())
    result = step_result(out / OFFLINE, record, caresser)
    expected = caresser.offline(session_rng(7, 0, 0))
    assert result.learned.policy.levels.tolist() == expected.learned.policy.levels.tolist()
    assert result.learned.reward.tobytes() == expected.learned.reward.tobytes()
    np.testing.assert_allclose(result.learned.q, expected.learned.q, rtol=1e-12)
    assert (result.mode, result.epsilon, result.learned.iterations) == (
        expected.mode,
        expected.epsilon,
        expected.learned.iterations,
    )
    np.testing.assert_array_equal(result.episodes.states, expected.episodes.states)
    np.testing.assert_array_equal(result.episodes.actions, expected.episodes.actions)
    with pytest.raises(ValueError, match=rf"the learning record of '.*{OFFLINE}': {message}"):
        step_result(out / OFFLINE, record | edit, caresser)


def test_a_step_without_corrections_resumes_unless_the_loop_counts_them(full_run, tmp_path):
    # Run directories of earlier versions have no corrections in played.json.
    out, _ = full_run
    old = shutil.copytree(out, tmp_path / "old")
    for k in (1, 2, 3):
        path = old / step_name(6 + k, k + 1) / "played.json"
        played = json.loads(path.read_text())
        del played["corrections"]
        path.write_text(json.dumps(played))
    shutil.rmtree(old / step_name(9, 4))
    run_patient_study(default_patient_dir(), old, seed=7, config=SMALL)
    assert (
        tree(old)[f"{step_name(9, 4)}/policy.json"] == tree(out)[f"{step_name(9, 4)}/policy.json"]
    )
    corrections = dataclasses.replace(SMALL, therapist_update="corrections")
    config = json.loads((old / "config.json").read_text())
    config["config"]["therapist_update"] = "corrections"
    (old / "config.json").write_text(json.dumps(config))
    shutil.rmtree(old / step_name(9, 4))
    before = tree(old)
    with pytest.raises(ValueError, match=r"played\.json' records no corrections .* --fresh"):
        run_patient_study(default_patient_dir(), old, seed=7, config=corrections)
    assert tree(old) == before


def test_corrections_that_do_not_fit_the_log_are_refused(full_run, tmp_path):
    out, _ = full_run
    bad = shutil.copytree(out, tmp_path / "bad")
    shutil.rmtree(bad / step_name(9, 4))
    path = bad / step_name(8, 3) / "played.json"
    played = json.loads(path.read_text())
    played["corrections"] = played["corrections"][:-1]
    path.write_text(json.dumps(played))
    with pytest.raises(ValueError, match=r"played\.json': corrections must be \d+ levels -1\.\.6"):
        run_patient_study(default_patient_dir(), bad, seed=7, config=SMALL)
    played["corrections"] = [*played["corrections"], 7]
    path.write_text(json.dumps(played))
    with pytest.raises(ValueError, match=r"the largest 7"):
        run_patient_study(default_patient_dir(), bad, seed=7, config=SMALL)
    assert not (bad / step_name(9, 4)).exists()


def test_real_logs_fold_into_a_corrections_run_as_sessions_without_labels(whole_run, tmp_path):
    run = tmp_path / "run"
    run_patient_study(default_patient_dir(), run, seed=5, config=rule_config("corrections", 1))
    simulated = whole_run("corrections")  # the same settings played for three sessions
    for k in (2, 3):
        update_run(run, simulated / step_name(6 + k, k + 1) / "log.csv")
        played = json.loads((run / step_name(6 + k, k + 1) / "played.json").read_text())
        assert set(played["corrections"]) == {-1} and played["source"] == "log"
    assert completed_sessions(run) == 3


def test_a_run_directory_with_other_settings_is_refused_and_left_as_it_was(full_run):
    out, _ = full_run
    before = tree(out)
    with pytest.raises(ValueError, match=r"was made with other settings \(seed: 7 -> 8\)"):
        run_patient_study(default_patient_dir(), out, seed=8, config=SMALL)
    with pytest.raises(ValueError, match=r"config\.goal\.runs: 25 -> 5"):
        config = dataclasses.replace(SMALL, goal=GoalConfig(epochs=2, runs=5))
        run_patient_study(default_patient_dir(), out, seed=7, config=config)
    with pytest.raises(ValueError, match="already holds a run"):
        run_patient_study(default_patient_dir(), out, seed=7, config=SMALL, resume=False)
    assert tree(out) == before


def test_overwrite_deletes_only_what_the_run_wrote(tmp_path):
    out = tmp_path / "run"
    small = dataclasses.replace(SMALL, sessions=1)
    run_patient_study(default_patient_dir(), out, seed=1, config=small)
    (out / "notes.txt").write_text("mine")
    run_patient_study(default_patient_dir(), out, seed=2, config=small, overwrite=True)
    assert (out / "notes.txt").read_text() == "mine"
    assert read_run_config(out).seed == 2


def test_a_directory_that_is_not_a_run_directory_is_never_written_or_cleared(tmp_path):
    folder = tmp_path / "thesis"
    folder.mkdir()
    (folder / "thesis.txt").write_text("keep")
    (folder / "config.json").write_text('{"format": "someone-elses/1"}')
    before = tree(folder)
    for overwrite in (False, True):
        with pytest.raises(ValueError, match=r"'.*thesis'.*not a run directory|clears only"):
            run_patient_study(default_patient_dir(), folder, config=SMALL, overwrite=overwrite)
    assert tree(folder) == before and sorted(p.name for p in folder.iterdir()) == [
        "config.json",
        "thesis.txt",
    ]
    a_file = tmp_path / "file"
    a_file.write_text("x")
    with pytest.raises(ValueError, match=r"'.*file' is a file, not a directory"):
        run_patient_study(default_patient_dir(), a_file, config=SMALL, overwrite=True)
    with pytest.raises(ValueError, match="run_dir must name a directory, got ''"):
        run_patient_study(default_patient_dir(), "", config=SMALL, overwrite=True)


def test_bad_inputs_are_refused_before_an_existing_run_is_touched(full_run, tmp_path):
    out, _ = full_run
    before = tree(out)
    with pytest.raises(ValueError, match=r"questionnaire file '.*nowhere.*' does not exist"):
        run_patient_study(tmp_path / "nowhere", out, seed=7, config=SMALL, overwrite=True)
    with pytest.raises(ValueError, match="seed must be an int >= 0, got -1"):
        run_patient_study(default_patient_dir(), out, seed=-1, config=SMALL, overwrite=True)
    assert tree(out) == before


def test_an_old_layout_run_directory_is_refused_and_fresh_clears_only_its_files(tmp_path):
    old = tmp_path / "old"
    (old / "session_00").mkdir(parents=True)
    (old / "session_00" / "metrics.json").write_text("{}")
    (old / "config.json").write_text('{"format": "caresser-run/1", "seed": 0}')
    (old / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match=r"older version \(format caresser-run/1\).*--fresh"):
        run_patient_study(default_patient_dir(), old, config=SMALL)
    small = dataclasses.replace(SMALL, sessions=1)
    run_patient_study(default_patient_dir(), old, config=small, overwrite=True)
    assert sorted(p.name for p in old.iterdir()) == [
        "config.json",
        "notes.txt",
        "offline_to_policy_01",
        "patient",
        "session_07_to_policy_02",
        "summary.csv",
    ]


def test_a_run_directory_of_caresser_run_2_resumes_with_its_marker_rewritten(full_run, tmp_path):
    simulated, summary = full_run
    old = tmp_path / "v2"
    shutil.copytree(simulated, old)
    marker = json.loads((old / "config.json").read_text())
    (old / "config.json").write_text(json.dumps(marker | {"format": "caresser-run/2"}))
    before = tree(old)
    again = run_patient_study(default_patient_dir(), old, seed=7, config=SMALL)
    pd.testing.assert_frame_equal(again, summary)
    after = tree(old)
    assert json.loads(after.pop("config.json")) == marker  # the same settings, caresser-run/3
    assert after == {k: v for k, v in before.items() if k != "config.json"}


def test_a_run_directory_held_by_another_process_is_refused(tmp_path):
    out = tmp_path / "held"
    with acquire(out), pytest.raises(LockHeld, match=rf"'{out}' is locked by process \d+"):
        run_patient_study(default_patient_dir(), out, config=SMALL)
    assert sorted(p.name for p in out.iterdir()) == []  # the lock went with its holder


def test_a_step_folder_out_of_sequence_is_refused(full_run, tmp_path):
    out, _ = full_run
    broken = shutil.copytree(out, tmp_path / "broken")
    (broken / "session_08_to_policy_03").rename(broken / "session_08_to_policy_05")
    message = r"\['session_08_to_policy_05', 'session_09_to_policy_04'\] out of sequence after s"
    with pytest.raises(ValueError, match=message):
        run_patient_study(default_patient_dir(), broken, seed=7, config=SMALL)


# --- real sessions ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def offline_run(tmp_path_factory, full_run):
    """A run of the offline phase only (a real patient's), with the settings of full_run."""
    out = tmp_path_factory.mktemp("real") / "run"
    run_patient_study(
        default_patient_dir(), out, seed=7, config=dataclasses.replace(SMALL, sessions=0)
    )
    return out


def test_a_real_log_folded_in_gives_what_the_simulated_loop_learnt_from_it(
    full_run, offline_run, tmp_path
):
    simulated, _ = full_run
    real = shutil.copytree(offline_run, tmp_path / "real")
    for k in (1, 2):
        name = step_name(6 + k, k + 1)
        result = update_run(real, simulated / name / "log.csv")
        assert result.step == real / name
        for file in ("log.csv", "patient.bif", "therapist.bif", "policy.json", "reward.csv"):
            assert (real / name / file).read_bytes() == (simulated / name / file).read_bytes()
        assert (
            result.policy.levels.tolist()
            == Policy.load(simulated / name / "policy.json").levels.tolist()
        )
    played = json.loads((real / step_name(8, 3) / "played.json").read_text())
    assert played["source"] == "log" and played["rating"] is None
    robot = result.summary[result.summary["phase"] == "robot"]
    assert list(robot["session"]) == [7, 8] and robot["rating"].isna().all()
    # A row's distance is that of the model it was played with: session 7's is the offline
    # phase's (run with the bundled patient's truth at hand), session 8's one update_run learnt
    # from a real log (no truth to compare with).
    offline = json.loads((real / OFFLINE / "learned.json").read_text())
    assert robot["model_distance_to_truth"].iloc[0] == offline["model_distance_to_truth"]
    assert robot["model_distance_to_truth"].iloc[1:].isna().all()
    pd.testing.assert_frame_equal(study_summary(real), result.summary)


def test_a_bad_or_misnumbered_log_leaves_the_run_as_it_was(full_run, offline_run, tmp_path):
    simulated, _ = full_run
    before = tree(offline_run)
    with pytest.raises(ValueError, match=r"holds session\(s\) \[8\]; the run's next session is 7"):
        update_run(offline_run, simulated / step_name(8, 3) / "log.csv")
    bad = tmp_path / "bad.csv"
    text = (simulated / step_name(7, 2) / "log.csv").read_text().splitlines()
    bad.write_text("\n".join([*text[:2], text[2].replace(",1,", ",9,", 1), *text[3:]]) + "\n")
    with pytest.raises(ValueError, match=r"session log '.*bad\.csv' row 1"):
        update_run(offline_run, bad)
    header_only = tmp_path / "header.csv"
    header_only.write_text(text[0] + "\n")
    with pytest.raises(ValueError, match="has no moves"):
        update_run(offline_run, header_only)
    assert tree(offline_run) == before


def test_update_refuses_an_unfinished_simulated_run_and_what_is_not_a_run(full_run, tmp_path):
    simulated, _ = full_run
    unfinished = tmp_path / "unfinished"
    run_patient_study(default_patient_dir(), unfinished, seed=7, config=SMALL, stop_after=1)
    with pytest.raises(ValueError, match="has played 1 of its 3 simulated sessions"):
        update_run(unfinished, simulated / step_name(8, 3) / "log.csv")
    with pytest.raises(ValueError, match="does not exist"):
        update_run(tmp_path / "nowhere", simulated / step_name(8, 3) / "log.csv")
    with pytest.raises(ValueError, match=r"is not a run directory of this version"):
        update_run(tmp_path, simulated / step_name(8, 3) / "log.csv")


def test_a_run_of_a_patient_without_a_truth_needs_sessions_0(tmp_path):
    patient = tmp_path / "patient"
    patient.mkdir()
    for path in default_patient_dir().glob("*.*"):
        (patient / path.name).write_bytes(path.read_bytes())
    with pytest.raises(ValueError, match=r"has no truth/ .*sessions=0"):
        run_patient_study(patient, tmp_path / "run", config=SMALL)
    summary = run_patient_study(
        patient, tmp_path / "run", config=dataclasses.replace(SMALL, sessions=0)
    )
    assert list(summary["phase"]) == ["therapist"] * 6
    learned = json.loads((tmp_path / "run" / OFFLINE / "learned.json").read_text())
    assert learned["policy_match_therapist"] is None
