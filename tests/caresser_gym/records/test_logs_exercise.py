"""The session log's optional exercise columns (exercise adaptation): written, read back,
checked, and old logs without them still read."""

import pandas as pd
import pytest
from references import scripted_log

from caresser_gym.patients.profile import default_patient_dir
from caresser_gym.records.logs import read_log, session_log, with_exercise, write_log


def test_a_log_records_the_exercise_it_played_and_reads_it_back(tmp_path):
    log = with_exercise(scripted_log("CWCCTC"), "sort_sum_ascending", 2)
    path = write_log(log, tmp_path / "log.csv")
    back = session_log(path)
    assert back.exercise == ("sort_sum_ascending", 2)
    assert list(back.table.columns[-2:]) == ["exercise", "digits"]
    assert back.table["digits"].dtype == "int64"
    assert read_log(path).equals(back.table)


def test_an_old_log_without_the_columns_still_reads_and_played_the_own_exercise():
    path = sorted(default_patient_dir().glob("therapist_session_*.csv"))[0]
    assert "exercise" not in pd.read_csv(path).columns
    log = session_log(path)
    assert log.exercise is None and log.n_moves > 0


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (lambda f: f.assign(exercise="sort_sideways"), "exercise: unknown state 'sort_sideways'"),
        (lambda f: f.assign(digits=5), r"digits: must be one of \[2, 3, 4\], got 5"),
        (lambda f: f.assign(digits="three"), "digits: expected an integer"),
        (lambda f: f.drop(columns="digits"), "the column 'exercise' without 'digits'"),
        (lambda f: f.drop(columns="exercise"), "the column 'digits' without 'exercise'"),
    ],
)
def test_a_bad_exercise_column_is_named(change, match):
    log = change(with_exercise(scripted_log("CCCCC"), "sort_ascending", 3))
    with pytest.raises(ValueError, match=match):
        session_log(log)


def test_a_session_plays_one_exercise():
    log = with_exercise(scripted_log("CCWCC"), "sort_ascending", 3)
    log.loc[3, "digits"] = 4
    with pytest.raises(ValueError, match=r"row 3 .*a session plays one exercise"):
        session_log(log)


def test_a_log_of_sessions_on_several_exercises_says_so():
    first = with_exercise(scripted_log("CCCCC", session=1), "sort_ascending", 3)
    second = with_exercise(scripted_log("CCCCC", session=2), "sort_descending", 3)
    log = session_log(pd.concat([first, second], ignore_index=True))
    with pytest.raises(ValueError, match="several exercises"):
        _ = log.exercise
