"""Tests of caresser_gym.records.logs: the session-log schema, validation on read and CSV I/O.

The reference log is ``HAND_LOG_ROWS`` in conftest.py (two sessions, 14 moves); malformed
variants are made by editing one cell of its CSV text, so every error can be checked for the
column, the value and the row (0-based data row, CSV line = row + 2).
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from caresser_gym.records.logs import (
    LOG_COLUMNS,
    SessionLog,
    make_log,
    read_log,
    session_log,
    validate_log,
    write_log,
)


def edit_cell(csv_text: str, row: int, column: str, value: str) -> str:
    """The CSV text with data row ``row`` (0-based), ``column`` set to ``value``."""
    lines = csv_text.splitlines()
    header = lines[0].split(",")
    cells = lines[row + 1].split(",")
    cells[header.index(column)] = value
    lines[row + 1] = ",".join(cells)
    return "\n".join(lines) + "\n"


def drop_column(csv_text: str, column: str) -> str:
    lines = [line.split(",") for line in csv_text.splitlines()]
    index = lines[0].index(column)
    return (
        "\n".join(",".join(c for k, c in enumerate(cells) if k != index) for cells in lines) + "\n"
    )


@pytest.fixture
def write_csv(tmp_path):
    def write(text: str, name: str = "log.csv"):
        path = tmp_path / name
        path.write_text(text)
        return path

    return write


# --- the schema and a valid log -----------------------------------------------------------


def test_the_schema_has_the_nine_documented_columns_in_order():
    assert LOG_COLUMNS == (
        "session",
        "step",
        "token",
        "exercise_state",
        "attempt",
        "assistance",
        "outcome",
        "reaction_time",
        "elapsed_time",
    )


def test_read_log_parses_the_hand_written_csv_into_typed_columns(write_csv, hand_log_csv, hand_log):
    log = read_log(write_csv(hand_log_csv))
    assert list(log.columns) == list(LOG_COLUMNS)
    assert len(log) == 14
    assert log["step"].tolist() == [0, 1, 2, 3, 4, 5, 0, 1, 2, 3, 4, 5, 6, 7]
    assert log["attempt"].tolist() == [1, 1, 2, 3, 1, 2, 1, 2, 3, 4, 1, 1, 1, 1]
    assert log["reaction_time"].iloc[5] == 7.5 and log["elapsed_time"].iloc[2] == 0.0
    for column in ("session", "step", "token", "attempt"):
        assert log[column].dtype == np.int64
    pd.testing.assert_frame_equal(log, validate_log(hand_log))


def test_session_log_gives_the_hand_indexed_variables(hand_log):
    moves = session_log(hand_log)
    pd.testing.assert_frame_equal(moves.table, validate_log(hand_log))
    assert (moves.n_moves, moves.n_levels, moves.max_attempts) == (14, 7, 4)
    # rows: see HAND_LOG_ROWS; ES 0 beginning / 1 middle / 2 end, ATT = attempt - 1, PA in
    # PA_NAMES order (0 correct_fast ... 3 wrong_fast ... 6 timeout)
    assert moves.session.tolist() == [0] * 6 + [1] * 8
    assert moves.token.tolist() == [0, 1, 1, 1, 2, 2, 0, 0, 0, 0, 1, 2, 3, 4]
    assert moves.es.tolist() == [0, 0, 0, 0, 1, 1, 0, 0, 0, 0, 0, 1, 1, 2]
    assert moves.att.tolist() == [0, 0, 1, 2, 0, 1, 0, 1, 2, 3, 0, 0, 0, 0]
    assert moves.tab.tolist() == [0, 1, 2, 3, 0, 2, 1, 1, 4, 6, 0, 5, 2, 0]
    assert moves.pa.tolist() == [0, 4, 6, 2, 3, 1, 5, 3, 6, 4, 0, 0, 1, 0]


def test_write_then_read_returns_the_same_log_exactly(tmp_path, hand_log):
    log = hand_log.copy()
    log.loc[3, "reaction_time"] = 10 + 1 / 3  # 10.333333333333334: needs 17 digits
    log.loc[4, "elapsed_time"] = 1 / 3
    path = write_log(log, tmp_path / "logs" / "session.csv")
    pd.testing.assert_frame_equal(read_log(path), validate_log(log), check_exact=True)


def test_simulated_logs_pass_validation_and_round_trip(tmp_path, simulate_log):
    log = simulate_log(seed=3, n_sessions=6, n_levels=5, max_attempts=3)
    path = write_log(log, tmp_path / "sim.csv", n_levels=5, max_attempts=3)
    pd.testing.assert_frame_equal(read_log(path, n_levels=5, max_attempts=3), log, check_exact=True)


def test_an_empty_log_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"session log has no moves \(a header and no rows\)"):
        validate_log(make_log([]))
    path = tmp_path / "empty.csv"
    path.write_text(",".join(LOG_COLUMNS) + "\n")
    with pytest.raises(ValueError, match=r"session log '.*empty\.csv' has no moves"):
        read_log(path)
    # ... unless asked for: the journal of a session without a move yet (the session app).
    assert len(read_log(path, allow_empty=True)) == 0
    write_log(make_log([]), tmp_path / "journal.csv", allow_empty=True)
    assert len(read_log(tmp_path / "journal.csv", allow_empty=True)) == 0


def test_extra_columns_are_dropped_and_the_columns_reordered(hand_log):
    shuffled = hand_log[list(reversed(LOG_COLUMNS))].assign(note="x")
    pd.testing.assert_frame_equal(validate_log(shuffled), validate_log(hand_log))


def test_a_session_may_stop_early_and_the_therapist_placement_is_accepted(
    hand_log_session0, hand_log_session1
):
    assert len(validate_log(hand_log_session0)) == 6  # stops after token 2
    assert len(validate_log(hand_log_session1)) == 8  # token 0 placed after the 4th failure


def test_levels_and_attempts_follow_l_and_max_attempts(hand_log):
    # lev_6 is unknown with L = 5; attempt 4 is out of range with max_attempts = 3
    with pytest.raises(
        ValueError, match=r"row 9 \(CSV line 11\), assistance: unknown state 'lev_6'"
    ):
        validate_log(hand_log, n_levels=5)
    with pytest.raises(
        ValueError, match=r"row 9 \(CSV line 11\), attempt: must be in 1\.\.3, got 4"
    ):
        validate_log(hand_log, max_attempts=3)
    assert len(validate_log(hand_log, n_levels=9)) == 14
    # with max_attempts = 5 the fourth failure (row 9) no longer ends token 0
    with pytest.raises(
        ValueError, match=r"row 10 \(CSV line 12\): .* = \(4, 0, 5\), got \(4, 1, 1\)"
    ):
        validate_log(hand_log, max_attempts=5)


# --- malformed logs ----------------------------------------------------------------------


def test_a_missing_column_is_named(write_csv, hand_log_csv):
    with pytest.raises(ValueError, match=r"lacks column\(s\) \['attempt'\]"):
        read_log(write_csv(drop_column(hand_log_csv, "attempt")))


def test_a_file_of_thousands_of_junk_columns_is_refused_in_one_short_line(tmp_path):
    # Found by the reader fuzz: a JSON document read as a CSV header quoted in full.
    path = tmp_path / "log.csv"
    path.write_text(",".join(f"junk column {i}" for i in range(2_000)) + "\n")
    with pytest.raises(ValueError, match=r"lacks column\(s\) \['session'") as error:
        read_log(path)
    message = str(error.value)
    assert "\n" not in message and len(message) < 1_000 and message.endswith("...")


@pytest.mark.parametrize(
    ("row", "column", "value", "message"),
    [
        (3, "attempt", "2.5", r"row 3 \(CSV line 5\), attempt: expected an integer, got '2\.5'"),
        (0, "session", "one", r"row 0 \(CSV line 2\), session: expected an integer, got 'one'"),
        (7, "token", "", r"row 7 \(CSV line 9\), token: expected an integer, got ''"),
        (4, "step", "1e30", r"row 4 \(CSV line 6\), step: expected an integer, got '1e30'"),
        (2, "step", "nan", r"row 2 \(CSV line 4\), step: expected an integer, got 'nan'"),
        (5, "reaction_time", "-0.5", r"row 5 \(CSV line 7\), reaction_time: .*>= 0, got '-0\.5'"),
        (6, "elapsed_time", "-1", r"row 6 \(CSV line 8\), elapsed_time: .*>= 0, got '-1'"),
        (
            1,
            "reaction_time",
            "inf",
            r"row 1 \(CSV line 3\), reaction_time: expected a finite .*'inf'",
        ),
        (1, "reaction_time", "fast", r"row 1 \(CSV line 3\), reaction_time: .*got 'fast'"),
        (
            2,
            "exercise_state",
            "start",
            r"row 2 \(CSV line 4\), exercise_state: unknown state 'start'",
        ),
        (3, "outcome", "correct", r"row 3 \(CSV line 5\), outcome: unknown state 'correct'"),
        (4, "assistance", "lev_7", r"row 4 \(CSV line 6\), assistance: unknown state 'lev_7'"),
        (4, "assistance", "LEV_0", r"row 4 \(CSV line 6\), assistance: unknown state 'LEV_0'"),
        (0, "session", "-1", r"row 0 \(CSV line 2\), session: must be >= 0, got -1"),
        (12, "token", "5", r"row 12 \(CSV line 14\), token: must be in 0\.\.4, got 5"),
        (1, "attempt", "0", r"row 1 \(CSV line 3\), attempt: must be in 1\.\.4, got 0"),
        (
            4,
            "exercise_state",
            "beginning",
            r"row 4 \(CSV line 6\), exercise_state: token 2 is in the 'middle' state, got 'beginning'",
        ),
    ],
)
def test_a_malformed_cell_names_the_row_the_column_and_the_value(
    write_csv, hand_log_csv, row, column, value, message
):
    with pytest.raises(ValueError, match=message) as info:
        read_log(write_csv(edit_cell(hand_log_csv, row, column, value)))
    assert "log.csv" in str(info.value)  # and the file


@pytest.mark.parametrize(
    ("row", "column", "value", "message"),
    [
        # a correct move at row 0 places token 0: row 1 must seek token 1
        (
            1,
            "token",
            "0",
            r"row 1 \(CSV line 3\): after the previous move .* = \(1, 1, 1\), got \(1, 0, 1\)",
        ),
        # a wrong move at row 1: row 2 is attempt 2, not 3
        (
            2,
            "attempt",
            "3",
            r"row 2 \(CSV line 4\): after the previous move .* = \(2, 1, 2\), got \(2, 1, 3\)",
        ),
        # steps count up by one
        (
            3,
            "step",
            "4",
            r"row 3 \(CSV line 5\): after the previous move .* = \(3, 1, 3\), got \(4, 1, 3\)",
        ),
        # a session starts at step 0, token 0, attempt 1
        (6, "step", "1", r"row 6 \(CSV line 8\): a session starts at step 0, token 0, attempt 1"),
        # after the fourth failure (row 9) the therapist places token 0: row 10 seeks token 1
        (10, "token", "0", r"row 10 \(CSV line 12\): .* = \(4, 1, 1\), got \(4, 0, 1\)"),
    ],
)
def test_a_sequence_that_breaks_the_exercise_rules_names_the_row(
    write_csv, hand_log_csv, row, column, value, message
):
    with pytest.raises(ValueError, match=message):
        read_log(write_csv(edit_cell(hand_log_csv, row, column, value)))


def test_a_session_split_in_two_blocks_is_rejected(hand_log):
    split = pd.concat([hand_log.iloc[:6], hand_log.iloc[6:], hand_log.iloc[:1]])
    with pytest.raises(ValueError, match=r"row 14 \(CSV line 16\): session 0 appears twice"):
        validate_log(split)


def test_a_move_after_the_fifth_token_is_rejected(hand_log_session1):
    extra = hand_log_session1.iloc[[-1]].assign(step=8)
    with pytest.raises(ValueError, match=r"row 8 \(CSV line 10\): the exercise was already over"):
        validate_log(pd.concat([hand_log_session1, extra]))


def test_validation_works_on_data_frames_with_any_index(hand_log):
    log = hand_log.set_axis(range(100, 114))
    log.loc[105, "attempt"] = 7
    with pytest.raises(
        ValueError, match=r"row 5 \(CSV line 7\), attempt: must be in 1\.\.4, got 7"
    ):
        validate_log(log)


def test_validate_log_messages_name_a_missing_value_in_a_data_frame(hand_log):
    log = hand_log.astype({"reaction_time": object})
    log.loc[2, "reaction_time"] = None
    with pytest.raises(
        ValueError, match=r"session log row 2 \(CSV line 4\), reaction_time: .*got None"
    ):
        validate_log(log)


def test_validate_log_rejects_a_non_data_frame_and_an_l_below_2(hand_log):
    with pytest.raises(TypeError, match="session log must be a pandas DataFrame, got list"):
        validate_log([1, 2])
    with pytest.raises(ValueError, match=r"n_levels \(L\) must be at least 2, got 1"):
        validate_log(hand_log, n_levels=1)
    with pytest.raises(ValueError, match="max_attempts must be at least 1, got 0"):
        validate_log(hand_log, max_attempts=0)


def test_read_log_names_a_missing_or_unreadable_file(tmp_path):
    with pytest.raises(ValueError, match=r"session log '.*nowhere\.csv' does not exist"):
        read_log(tmp_path / "nowhere.csv")
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(ValueError, match=r"session log '.*empty\.csv' is not a readable CSV file"):
        read_log(empty)
    ragged = tmp_path / "ragged.csv"
    ragged.write_text("session,step\n0,0\n0,1,2,3,4\n")
    with pytest.raises(ValueError, match=r"ragged\.csv' is not a readable CSV file: .*line 3"):
        read_log(ragged)
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(ValueError, match=r"binary\.csv' is not UTF-8 text"):
        read_log(binary)


def test_write_log_validates_first_and_leaves_the_old_file_intact(tmp_path, hand_log):
    path = write_log(hand_log, tmp_path / "log.csv")
    before = path.read_bytes()
    bad = hand_log.copy()
    bad.loc[2, "attempt"] = 3
    with pytest.raises(ValueError, match=r"row 2 \(CSV line 4\)"):
        write_log(bad, path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.csv"]


def test_session_log_reads_a_csv_file_and_names_it_in_errors(tmp_path, hand_log_csv):
    path = tmp_path / "session.csv"
    path.write_text(hand_log_csv)
    moves = session_log(path)
    assert moves.pa.tolist() == session_log(read_log(path)).pa.tolist()
    path.write_text(hand_log_csv.replace("lev_5", "lev_9"))
    with pytest.raises(ValueError, match=r"session log '.*session\.csv' row 11 .*assistance"):
        session_log(path)


def test_a_validated_log_is_taken_as_it_is_and_never_validated_again(hand_log, monkeypatch):
    import caresser_gym.records.logs as logs

    moves = session_log(hand_log)
    calls = []
    monkeypatch.setattr(logs, "validate_log", lambda *a, **k: calls.append(1))
    assert session_log(moves) is moves
    assert calls == []


def test_a_validated_log_for_other_sizes_is_refused(hand_log):
    moves = session_log(hand_log)
    with pytest.raises(
        ValueError, match=r"was validated for n_levels=7, max_attempts=4, not n_levels=8"
    ):
        session_log(moves, n_levels=8)


def test_write_log_writes_a_validated_log_as_it_was_read(tmp_path, hand_log):
    moves = session_log(hand_log)
    path = write_log(moves, tmp_path / "again.csv")
    pd.testing.assert_frame_equal(read_log(path), moves.table, check_exact=True)
    assert isinstance(session_log(path), SessionLog)


# --- strict cells and physical ranges --------------------------------------------------------


@pytest.mark.parametrize(
    "value",
    [
        "\uff11",
        "\u0661",
        "0_1",
        " 1",
        "1 ",
        "+1",
        "1.0",
        "0x1",
        "1e0",
        "\u00b9",
        "99999999999999999999",
    ],
)
def test_an_integer_cell_must_be_ascii_digits(write_csv, hand_log_csv, value):
    path = write_csv(edit_cell(hand_log_csv, 4, "step", value))
    message = rf"row 4 \(CSV line 6\), step: expected an integer, got {re.escape(repr(value))}"
    with pytest.raises(ValueError, match=message):
        read_log(path)


@pytest.mark.parametrize("value", ["\uff17.0", "7.5s", "1_0", "NaN", "inf", "  "])
def test_a_time_cell_must_be_an_ascii_decimal(write_csv, hand_log_csv, value):
    path = write_csv(edit_cell(hand_log_csv, 5, "reaction_time", value))
    with pytest.raises(ValueError, match=r"row 5 \(CSV line 7\), reaction_time: expected a finite"):
        read_log(path)


@pytest.mark.parametrize(
    ("row", "column", "value", "message"),
    [
        (
            3,
            "reaction_time",
            "1e300",
            r"reaction_time: outcome 'correct_slow' needs a reaction time in \[10, 15\) s \(timeout 15 s\), got 1e\+300",
        ),
        (
            3,
            "reaction_time",
            "15",
            r"reaction_time: outcome 'correct_slow' needs a reaction time in \[10, 15\)",
        ),
        (
            0,
            "reaction_time",
            "7.5",
            r"reaction_time: outcome 'correct_fast' needs a reaction time in \[0, 5\)",
        ),
        (
            2,
            "reaction_time",
            "14.9",
            r"reaction_time: a timeout is logged with reaction_time = the timeout, 15, got 14\.9",
        ),
        (2, "elapsed_time", "2.5", r"elapsed_time: a timeout has no elapsed time \(0\), got 2\.5"),
        (1, "elapsed_time", "3601", r"elapsed_time: must be at most 3600 s, got 3601\.0"),
    ],
)
def test_times_must_lie_in_their_physical_range(
    write_csv, hand_log_csv, row, column, value, message
):
    path = write_csv(edit_cell(hand_log_csv, row, column, value))
    with pytest.raises(ValueError, match=rf"row {row} \(CSV line {row + 2}\), {message}"):
        read_log(path)


def test_the_timeout_sets_the_reaction_time_bins(hand_log):
    with pytest.raises(
        ValueError, match=r"row 1 .*'wrong_medium' needs a reaction time in \[10, 20\)"
    ):
        validate_log(hand_log, timeout=30.0)
    with pytest.raises(ValueError, match="timeout must be > 0 seconds, got inf"):
        validate_log(hand_log, timeout=float("inf"))


def test_a_repeated_column_is_refused_in_a_file_and_in_a_data_frame(
    write_csv, hand_log_csv, hand_log
):
    lines = hand_log_csv.splitlines()
    doubled = "\n".join(f"{line},{line.split(',')[7]}" for line in lines) + "\n"
    with pytest.raises(
        ValueError, match=r"the header has the column 'reaction_time' twice \(columns 8 and 10\)"
    ):
        read_log(write_csv(doubled))
    frame = pd.concat([hand_log, hand_log[["reaction_time"]]], axis=1)
    with pytest.raises(
        ValueError, match=r"session log has the column\(s\) \['reaction_time'\] more than once"
    ):
        validate_log(frame)
