"""Tests of ``caresser questionnaire`` (a questionnaire started from a persona, edited with
--set, written to a file that ``caresser run --patient`` takes) and ``caresser persona-study``."""

from __future__ import annotations

import json
import re
import shutil

import pandas as pd
import pytest
from budgets import RUN_FLAGS

from caresser_gym.bn.questionnaire import Origin, Questionnaire
from caresser_gym.cli import main
from caresser_gym.patients.profile import default_patient_dir
from caresser_gym.personas import list_personas, load_persona


def one_line_error(capsys) -> str:
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert lines[0].startswith("caresser questionnaire: error: "), lines[0]
    return lines[0]


def exit_code(argv: list[str]) -> int:
    """main's status, or argparse's (which exits on a malformed option)."""
    try:
        return main(argv)
    except SystemExit as exit_info:
        return exit_info.code


def test_list_personas_prints_every_persona(capsys):
    assert main(["questionnaire", "--list-personas"]) == 0
    printed = capsys.readouterr().out.split()
    assert [name for name in list_personas() if name in printed] == list_personas()


@pytest.mark.parametrize("name", ["mci", "mild-dementia", "moderate-dementia"])
def test_a_questionnaire_from_each_persona_is_written_with_its_edits(name, tmp_path, capsys):
    out = tmp_path / "q.json"
    argv = ["questionnaire", "--from-persona", name, "--patient", "P-4", "--out", str(out)]
    edits = ["--set", "correct_at_state.middle=4.5", "--set", "offer_level.att_2.lev_5=4"]
    edits += ["--set", "exercise.rule=sort_ascending"]
    assert main([*argv, *edits]) == 0
    assert "answers changed: correct_at_state.middle" in capsys.readouterr().out
    q = Questionnaire.load(out)
    persona = load_persona(name)
    assert q.patient == "P-4" and q.rule == "sort_ascending"
    assert q.correct_at_state[1] == 4.5 and q.offer_level[1, 5] == 4
    changed = [p for p in ("correct_at_state.middle", "offer_level.att_2.lev_5")]
    changed = [p for p in changed if persona.answers()[p] != q.answers()[p]]
    assert q.origin == Origin(name, (*changed, "exercise.rule"))
    kept = {p: v for p, v in persona.answers().items() if p not in q.origin.edited}
    assert kept == {p: v for p, v in q.answers().items() if p not in q.origin.edited}


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--from-persona", "severe"], "unknown persona 'severe'; choices: mci, mild-dementia"),
        (["--from-persona", "mci", "--set", "att_1=3"], "unknown answer 'att_1'"),
        (["--from-persona", "mci", "--set", "correct_at_attempt.att_1"], "expected PATH=VALUE"),
        (
            ["--from-persona", "mci", "--set", "correct_at_attempt.att_1=nan"],
            "correct_at_attempt.att_1 must be a finite number, got 'nan'",
        ),
        (
            ["--from-persona", "mci", "--set", "correct_at_attempt.att_1=6"],
            r"correct_at_attempt.att_1 must be a score in 0..5, got 6",
        ),
        (
            ["--from-persona", "mci", "--set", "exercise.digits=5"],
            r"digits must be one of \[2, 3, 4\], got 5",
        ),
        (
            ["--from-persona", "mci", "--set", "exercise.digits=3", "--set", "exercise.digits=2"],
            r"--set gives \['exercise.digits'\] more than once",
        ),
        ([], "--from-persona NAME is needed"),
    ],
)
def test_bad_input_is_a_one_line_error_and_writes_nothing(argv, message, tmp_path, capsys):
    out = tmp_path / "q.json"
    assert exit_code(["questionnaire", *argv, "--out", str(out)]) == 2
    assert re.search(message, one_line_error(capsys))
    assert not out.exists()


def test_an_existing_file_is_kept_unless_force(tmp_path, capsys):
    out = tmp_path / "q.json"
    out.write_text("{}")
    assert main(["questionnaire", "--from-persona", "mci", "--out", str(out)]) == 2
    assert "exists; --force replaces it" in one_line_error(capsys)
    assert out.read_text() == "{}"
    assert main(["questionnaire", "--from-persona", "mci", "--out", str(out), "--force"]) == 0
    assert json.loads(out.read_text())["origin"] == {"persona": "mci", "edited": []}


def test_caresser_run_takes_a_patient_folder_whose_questionnaire_came_from_a_persona(
    tmp_path, capsys
):
    patient = tmp_path / "patient"
    shutil.copytree(default_patient_dir(), patient)
    argv = ["questionnaire", "--from-persona", "mild-dementia", "--force"]
    argv += ["--set", "correct_at_attempt.att_1=4", "--out", str(patient / "questionnaire.json")]
    assert main(argv) == 0
    run = tmp_path / "run"
    argv = ["run", "--patient", str(patient), "--out", str(run), "--sessions", "1", "--no-plots"]
    assert main([*argv, *RUN_FLAGS]) == 0
    assert "robot" in capsys.readouterr().out
    copied = Questionnaire.load(run / "patient" / "questionnaire.json")
    assert copied.origin == Origin("mild-dementia", ("correct_at_attempt.att_1",))


def test_persona_study_prints_and_writes_the_table_with_its_command(tmp_path, capsys):
    out = tmp_path / "study"
    argv = ["persona-study", "--replications", "2", "--mci", "1", "--mild-dementia", "1"]
    assert main([*argv, "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "| 6 | persona-edited |" in printed and "2 replications ->" in printed
    rows = pd.read_csv(out / "rows.csv")
    assert sorted(rows["seed"].unique()) == [0, 1] and len(rows) == 2 * 2 * 4 * 2
    table = (out / "table.md").read_text()
    assert table.startswith("`caresser persona-study --replications 2 --mci 1")
    assert "| 1 | uninformative | 42.0 [42.0, 42.0] |" in table


def test_persona_study_never_overwrites_a_users_files_and_replaces_only_its_own(
    tmp_path, capsys, monkeypatch
):
    import caresser_gym.studies.personas as personas

    calls = []

    def replication(seed, **kwargs):  # the study's rows, without its minutes of learning
        calls.append(seed)
        return pd.DataFrame({"seed": [seed]})

    monkeypatch.setattr(personas, "persona_replication", replication)
    monkeypatch.setattr(personas, "persona_table", lambda rows: rows)
    monkeypatch.setattr(personas, "answers_by_group", lambda rows: rows)
    monkeypatch.setattr(personas, "markdown", lambda table, by_group: f"{len(table)} rows\n")
    argv = ["persona-study", "--replications", "2", "--quiet"]

    mine = tmp_path / "thesis"
    mine.mkdir()
    (mine / "table.md").write_text("my chapter")
    (mine / "rows.csv").write_text("my data")
    assert main([*argv, "--out", str(mine)]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("caresser persona-study: error: --out") and str(mine) in error
    assert (mine / "table.md").read_text() == "my chapter"
    assert (mine / "rows.csv").read_text() == "my data" and calls == []

    out = tmp_path / "personas"
    assert main([*argv, "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["persona-study.json", "rows.csv", "table.md"]
    (out / "notes.txt").write_text("kept")
    assert main([*argv, "--seed", "5", "--out", str(out)]) == 0  # a rerun replaces its files
    assert sorted(pd.read_csv(out / "rows.csv")["seed"]) == [5, 6]
    assert (out / "notes.txt").read_text() == "kept"
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp") or p.name == ".lock"]
