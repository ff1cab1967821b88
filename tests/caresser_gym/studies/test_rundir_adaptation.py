"""``caresser run --adapt-exercise`` end to end (in-process, through ``main(argv)``), its
records, and its resume."""

import json

import pandas as pd
import pytest
import references
from budgets import RUN_FLAGS

from caresser_gym.cli import main
from caresser_gym.records.logs import session_log
from caresser_gym.studies.rundir import exercise_proposals, read_run_config, run_patient_study

FLAGS = [*RUN_FLAGS, "--sessions", "4", "--no-plots", "--quiet", "--adapt-exercise"]


@pytest.fixture(scope="module")
def outgrowing_patient(tmp_path_factory):
    return references.outgrowing_patient(tmp_path_factory.mktemp("patient") / "p")


@pytest.fixture(scope="module")
def adaptive_run(outgrowing_patient, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "run"
    assert main(["run", "--patient", str(outgrowing_patient), "--out", str(out), *FLAGS]) == 0
    return out


def test_the_run_moves_the_patient_to_a_harder_exercise_and_says_why(adaptive_run, capsys):
    proposals = exercise_proposals(adaptive_run)
    assert [session for session, _ in proposals] == [7, 8, 9, 10]
    moved = [p for _, p in proposals if p["changed"]]
    assert moved, "the outgrowing patient saturates the tracker at lev_0"
    for proposal in moved:
        assert proposal["saturation"]["state"] == "too_easy"
        assert proposal["reason"].startswith("move to")
        current, proposed = proposal["current"], proposal["proposed"]
        assert (proposed["rule"], proposed["digits"]) != (current["rule"], current["digits"])
        assert {c["rule"] for c in proposal["candidates"]} >= {current["rule"]}
    config = read_run_config(adaptive_run).config
    assert config.adaptation is not None


def test_every_session_plays_the_exercise_proposed_after_the_one_before(adaptive_run):
    steps = sorted(adaptive_run.glob("session_*_to_policy_*"))
    expected = {"rule": "sort_descending_odd", "digits": 3}  # the questionnaire's, first
    proposals = dict(exercise_proposals(adaptive_run))
    for step in steps:
        played = json.loads((step / "played.json").read_text())
        log = session_log(step / "log.csv")
        assert played["exercise"] == expected
        assert log.exercise == (expected["rule"], expected["digits"])
        expected = proposals[played["session"]]["proposed"]
    summary = pd.read_csv(adaptive_run / "summary.csv")
    robot = summary[summary["phase"] == "robot"]
    assert robot["exercise"].str.contains("/").all()
    assert robot["exercise"].nunique() > 1


def test_the_cli_prints_each_proposal(outgrowing_patient, tmp_path, capsys):
    out = tmp_path / "run"
    flags = [*RUN_FLAGS, "--sessions", "3", "--no-plots", "--quiet", "--adapt-exercise"]
    assert main(["run", "--patient", str(outgrowing_patient), "--out", str(out), *flags]) == 0
    printed = capsys.readouterr().out
    assert "exercise after session 7: keep sort_descending_odd/3" in printed
    assert printed.count("exercise after session") == 3


def test_an_interrupted_adaptive_run_resumes_to_the_same_files(
    outgrowing_patient, adaptive_run, tmp_path
):
    out = tmp_path / "resumed"
    config = read_run_config(adaptive_run).config
    run_patient_study(outgrowing_patient, out, seed=0, config=config, stop_after=2)
    assert main(["run", "--patient", str(outgrowing_patient), "--out", str(out), *FLAGS]) == 0
    for step in sorted(adaptive_run.glob("session_*")):
        for name in ("log.csv", "played.json", "learned.json", "policy.json"):
            assert (out / step.name / name).read_bytes() == (step / name).read_bytes(), name
