"""The CARESSER loop with timing: GOAL's therapist waits (sim.goal.TimingRule), the robot learns
a level and a moment, and ``caresser run --timing`` writes and resumes such a run."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from budgets import RUN_FLAGS

from caresser_gym.cli import main
from caresser_gym.learning.policy import Policy
from caresser_gym.loop.caresser import Caresser, CaresserConfig
from caresser_gym.patients.profile import default_patient_dir
from caresser_gym.records.logs import read_log
from caresser_gym.sim.goal import GoalConfig, TimingRule


def test_the_config_round_trips_the_timing_rule_and_omits_it_without_one():
    timed = CaresserConfig(goal=GoalConfig(timing=TimingRule(0.2, 0.5)))
    data = timed.to_dict()
    assert data["goal"]["timing"] == {"fast": 0.2, "medium": 0.5}
    assert CaresserConfig.from_dict(json.loads(json.dumps(data))) == timed
    assert "timing" not in CaresserConfig().to_dict()["goal"]  # earlier versions' files
    assert CaresserConfig.from_dict(CaresserConfig().to_dict()).goal.timing is None


def test_the_offline_phase_with_timing_learns_the_therapists_moments():
    rule = TimingRule()
    config = CaresserConfig(goal=GoalConfig(epochs=2, runs=50, timing=rule), sessions=0)
    caresser = Caresser.from_folder(default_patient_dir(), config)
    result = caresser.offline(np.random.default_rng(0))
    policy = result.learned.policy
    assert policy.n_levels == 21 and result.episodes.n_levels == 21
    visits = np.bincount(result.episodes.states[result.episodes.mask], minlength=61)
    truth = rule.moments(result.outcome_table)
    agree = (visits * (policy.levels // 7 == truth)).sum() / visits.sum()
    assert agree >= 0.95, agree
    assert 5 <= result.planned_attempts <= 20


@pytest.mark.slow
def test_caresser_run_with_timing_end_to_end_and_resumes(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["run", "--timing", "--out", str(out), "--sessions", "2", *RUN_FLAGS, "--no-plots"]
    assert main([*argv, "--quiet"]) == 0
    printed = capsys.readouterr().out
    step = out / "session_08_to_policy_03"
    played = json.loads((step / "played.json").read_text())
    assert len(played["level_counts"]) == 7 and sum(played["level_counts"]) == played["attempts"]
    assert sum(played["wait_counts"]) == played["attempts"]
    log = read_log(step / "log.csv")
    assert set(log["wait"]) <= {0.0, 5.0, 10.0}
    assert (log["reaction_time"] < log["wait"]).sum() == played["offers_unused"]
    assert Policy.load(step / "policy.json").n_levels == 21
    assert json.loads((out / "config.json").read_text())["config"]["goal"]["timing"] == {
        "fast": 0.25,
        "medium": 0.4,
    }
    # A run cut before its last session resumes to the same sessions; a level-only rerun in
    # the same directory is refused, naming the setting.
    summary = (out / "summary.csv").read_text()
    shutil.rmtree(step)
    assert main([*argv, "--quiet"]) == 0
    assert (out / "summary.csv").read_text() == summary
    table = [line for line in printed.splitlines() if not line.startswith("done in")]
    assert [
        line for line in capsys.readouterr().out.splitlines() if not line.startswith("done in")
    ] == table
    level_only = ["run", "--out", str(out), "--sessions", "2", *RUN_FLAGS, "--no-plots", "--quiet"]
    assert main(level_only) == 2
    assert "config.goal.timing" in capsys.readouterr().err


@pytest.mark.slow
def test_caresser_update_folds_a_timed_log_into_a_timing_run(tmp_path, capsys):
    out = tmp_path / "run"
    flags = [*RUN_FLAGS, "--no-plots", "--quiet"]
    assert main(["run", "--timing", "--out", str(out), "--sessions", "0", *flags]) == 0
    policy = Policy.load(out / "offline_to_policy_01" / "policy.json")
    assert policy.n_levels == 21
    # A robot session played by the bundled patient's true network under that policy.
    from caresser_gym.patients.virtual import load_virtual

    patient, _ = load_virtual(default_patient_dir() / "truth")
    _, log = patient.play(policy.probabilities, np.random.default_rng(4), session=7)
    assert "wait" in log
    (tmp_path / "log.csv").write_text(log.to_csv(index=False))
    assert main(["update", str(out), str(tmp_path / "log.csv"), "--no-plots"]) == 0
    played = json.loads((out / "session_07_to_policy_02" / "played.json").read_text())
    assert sum(played["wait_counts"]) == played["attempts"] == len(log)
    assert played["offers_unused"] == int((log["reaction_time"] < log["wait"]).sum())
    assert Policy.load(out / "session_07_to_policy_02" / "policy.json").n_levels == 21


def patient_with_logged_waits(folder, waits, sessions=6):
    """The bundled patient with the waits of its first ``sessions`` therapist sessions
    written in (the others keep logs without waits): ``waits`` (3, K) the moment of every
    move at each (ES, ATT); the truth folder too, for ``caresser run``."""
    shutil.copytree(default_patient_dir(), folder)
    stages = {"beginning": 0, "middle": 1, "end": 2}
    for n in range(1, sessions + 1):
        path = folder / f"therapist_session_{n}.csv"
        log = read_log(path)
        moment = waits[log["exercise_state"].map(stages), log["attempt"] - 1]
        log["wait"] = moment * 15.0 / 3
        log.to_csv(path, index=False)
    return folder


def test_a_run_whose_therapist_logs_carry_waits_learns_those_waits(tmp_path):
    rule = TimingRule()
    config = CaresserConfig(goal=GoalConfig(epochs=2, runs=50, timing=rule), sessions=0)
    plain = Caresser.from_folder(default_patient_dir(), config)
    # The rule's moments, reversed: what the therapist's logs show differs at every (ES, ATT)
    # where the rule does not wait after the fast bin.
    ruled = rule.table(plain.offline_profile().outcome_table)
    logged = 2 - ruled
    folder = patient_with_logged_waits(tmp_path / "p", logged, sessions=1)
    caresser = Caresser.from_folder(folder, config)
    seen = np.zeros((3, 4), dtype=bool)  # the (ES, ATT) the session with waits reached
    log = caresser.therapist_logs[0]
    seen[log.es, log.att] = True
    assert all(later.moment is None for later in caresser.therapist_logs[1:])
    assert seen.any() and not seen.all()  # both sides of the fallback are tested
    result = caresser.offline(np.random.default_rng(0))
    outcome_table = result.outcome_table
    # GOAL's therapist: the logged moment where a wait was logged, the rule's elsewhere.
    expected = np.where(seen, logged, rule.table(outcome_table))
    assert result.timing.describe() == (
        f"the therapist's logged waits at {seen.sum()} of 12 (ES, ATT); at the other "
        f"{12 - seen.sum()} GOAL's therapist follows TimingRule(fast=0.25, medium=0.4)"
    )
    layout = result.learned.policy.layout
    at = (layout.es[:60], layout.attempt[:60] - 1)
    np.testing.assert_array_equal(result.timing.moments(outcome_table)[:60], expected[at])
    # The robot learns those waits, not the rule's, at the states GOAL visits.
    visits = np.bincount(result.episodes.states[result.episodes.mask], minlength=61)[:60]
    learnt = result.learned.policy.levels[:60] // 7
    agree = (visits * (learnt == expected[at])).sum() / visits.sum()
    with_rule = (visits * (learnt == rule.table(outcome_table)[at])).sum() / visits.sum()
    # (measured: 0.89 against 0.31; the reversed rule is not monotone in the patient's chance
    # alone, as the timing block's features are, so a few visited states miss it)
    assert agree >= 0.85 and with_rule <= 0.45, (agree, with_rule)
    # The level-only loop and a timing loop without logged waits keep the rule as it is.
    assert plain.goal_timing() is rule
    assert Caresser.from_folder(default_patient_dir(), CaresserConfig()).goal_timing() is None


@pytest.mark.slow
def test_caresser_run_with_timing_says_where_the_waits_came_from(tmp_path, capsys):
    folder = patient_with_logged_waits(tmp_path / "p", np.full((3, 4), 2))
    out = tmp_path / "run"
    argv = ["run", "--timing", "--patient", str(folder), "--out", str(out), "--sessions", "0"]
    assert main([*argv, *RUN_FLAGS, "--no-plots", "--quiet"]) == 0
    learned = json.loads((out / "offline_to_policy_01" / "learned.json").read_text())
    assert learned["goal_timing"].startswith("the therapist's logged waits at ")
    assert f"GOAL's therapist waited by {learned['goal_timing']}" in capsys.readouterr().out
    bundled = tmp_path / "bundled"
    assert main(["run", "--timing", "--out", str(bundled), "--sessions", "0", *RUN_FLAGS]) == 0
    learned = json.loads((bundled / "offline_to_policy_01" / "learned.json").read_text())
    assert learned["goal_timing"] == "TimingRule(fast=0.25, medium=0.4) at every (ES, ATT)"
