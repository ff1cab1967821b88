"""Session logs: one row per patient move, read and written with pandas as CSV.

The schema (``LOG_COLUMNS``), one row per move, in play order:

==============  =====================================================================
column          meaning
==============  =====================================================================
session         session number (int >= 0)
step            move index within the session, 0, 1, 2, ... in file order
token           index of the solution token being sought (0..4)
exercise_state  ``beginning`` / ``middle`` / ``end``; must match ``token`` (0-1, 2-3, 4)
attempt         attempt on this token, 1..max_attempts
assistance      assistance level given before the move, ``lev_0`` .. ``lev_{L-1}``
outcome         the PA state of Table 2: ``correct_fast`` ... ``wrong_slow``, ``timeout``
reaction_time   seconds from the assistance to picking a token (finite, >= 0)
elapsed_time    seconds from picking to placing the token (finite, >= 0; 0 for a timeout)
==============  =====================================================================

On read every row is checked, and so is each session's sequence against the exercise rules
(:func:`caresser_gym.task.exercise.advance`): after a correct move the next token starts at
attempt 1, after a failure the attempt goes up, and after the last allowed failure the
therapist places the token. A session may stop early (an interrupted exercise) but never runs
past the fifth token. Errors name the file, the row (0-based, as pandas counts) and its CSV
line.

A log is validated once: :func:`session_log` turns a DataFrame or a CSV file into a
:class:`SessionLog` (the typed table and its index arrays), which every consumer takes as it
is.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from caresser_gym.records.io import write_atomic
from caresser_gym.task.exercise import (
    DEFAULT_MAX_ATTEMPTS,
    DEFAULT_N_LEVELS,
    ES_NAMES,
    PA_NAMES,
    PA_TO_OUTCOME,
    TASK_LENGTH,
    advance,
    exercise_state,
    level_names,
    validate_max_attempts,
)

LOG_COLUMNS: tuple[str, ...] = (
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
_INT_COLUMNS = ("session", "step", "token", "attempt")
_FLOAT_COLUMNS = ("reaction_time", "elapsed_time")


@dataclasses.dataclass(frozen=True, eq=False)
class SessionLog:
    """A validated session log: its typed table and its variables as 0-based index arrays.

    Build one with :func:`session_log`, the one place where a log is checked; everything
    downstream (counting CPDs in :mod:`caresser_gym.bn.learning`, :meth:`caresser_gym.records.
    episodes.Episodes.from_log`, the CARESSER loop, :func:`write_log`) takes it as it is.

    Attributes:
        table: the typed log, columns in ``LOG_COLUMNS`` order, rows 0..M-1.
        session: (M,) session numbers.
        token: (M,) index 0..4 of the token being sought.
        es: (M,) ES index 0..2.
        att: (M,) ATT index 0..K-1 (attempt - 1).
        tab: (M,) assistance level 0..L-1.
        pa: (M,) PA index 0..6 (see ``PatientAction``).
        n_levels: L, the levels the log was checked against.
        max_attempts: K, the attempt limit the log was checked against.
    """

    table: pd.DataFrame
    session: np.ndarray
    token: np.ndarray
    es: np.ndarray
    att: np.ndarray
    tab: np.ndarray
    pa: np.ndarray
    n_levels: int
    max_attempts: int

    @property
    def n_moves(self) -> int:
        """M, the number of logged moves."""
        return len(self.pa)


LogSource = pd.DataFrame | SessionLog | str | os.PathLike
"""What :func:`session_log` accepts: a DataFrame, a validated log, or a CSV file."""


class _RowError(ValueError):
    pass


def make_log(rows: Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """Build a log DataFrame with the schema's column order from row mappings."""
    frame = pd.DataFrame(list(rows), columns=list(LOG_COLUMNS))
    return frame.astype({c: "int64" for c in _INT_COLUMNS} | {c: "float64" for c in _FLOAT_COLUMNS})


def validate_log(
    log: pd.DataFrame,
    *,
    n_levels: int = DEFAULT_N_LEVELS,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
    source: str = "session log",
) -> pd.DataFrame:
    """Check a log against the schema and the exercise rules; return a typed copy.

    Raises:
        ValueError: naming the column, the row and the offending value.
    """
    if not isinstance(log, pd.DataFrame):
        raise TypeError(f"{source} must be a pandas DataFrame, got {type(log).__name__}")
    validate_max_attempts(max_attempts)
    levels = level_names(n_levels)
    missing = [c for c in LOG_COLUMNS if c not in log.columns]
    if missing:
        raise ValueError(
            f"{source} lacks column(s) {missing}; expected columns {list(LOG_COLUMNS)}, "
            f"got {list(log.columns)}"
        )
    log = log.loc[:, list(LOG_COLUMNS)].reset_index(drop=True)
    out = {}
    for column in LOG_COLUMNS:
        values = log[column]
        try:
            if column in _INT_COLUMNS:
                out[column] = _as_int(values)
            elif column in _FLOAT_COLUMNS:
                out[column] = _as_float(values)
            else:
                out[column] = _as_names(values, _allowed(column, levels))
        except _RowError as err:
            row, message = err.args
            raise ValueError(
                f"{source} row {row} (CSV line {row + 2}), {column}: {message}"
            ) from None
    typed = pd.DataFrame(out)
    _check_ranges(typed, max_attempts, source)
    _check_sequences(typed, max_attempts, source)
    return typed


def session_log(
    log: LogSource,
    *,
    n_levels: int = DEFAULT_N_LEVELS,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
    source: str = "session log",
) -> SessionLog:
    """Validate a log once and return it with its index arrays.

    Args:
        log: a DataFrame in the schema, a CSV file (str or path), or a :class:`SessionLog`,
            which is returned as it is (it was validated when it was made).
        n_levels, max_attempts: L and K to check against.
        source: how error messages name the log (a file is named by its path).

    Raises:
        ValueError: naming the column, the row and the offending value (see
            :func:`validate_log`), or a :class:`SessionLog` checked for another L or K.
    """
    if isinstance(log, SessionLog):
        if (log.n_levels, log.max_attempts) != (n_levels, max_attempts):
            raise ValueError(
                f"{source} was validated for n_levels={log.n_levels}, "
                f"max_attempts={log.max_attempts}, not n_levels={n_levels}, "
                f"max_attempts={max_attempts}"
            )
        return log
    if isinstance(log, str | os.PathLike):
        log, source = _read_csv(log)
    table = validate_log(log, n_levels=n_levels, max_attempts=max_attempts, source=source)
    index = {
        "exercise_state": {name: k for k, name in enumerate(ES_NAMES)},
        "assistance": {name: k for k, name in enumerate(level_names(n_levels))},
        "outcome": {name: k for k, name in enumerate(PA_NAMES)},
    }
    codes = {c: table[c].map(index[c]).to_numpy(dtype=np.int64) for c in index}
    return SessionLog(
        table=table,
        session=table["session"].to_numpy(),
        token=table["token"].to_numpy(),
        es=codes["exercise_state"],
        att=table["attempt"].to_numpy() - 1,
        tab=codes["assistance"],
        pa=codes["outcome"],
        n_levels=n_levels,
        max_attempts=max_attempts,
    )


def read_log(
    path: str | os.PathLike,
    *,
    n_levels: int = DEFAULT_N_LEVELS,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
) -> pd.DataFrame:
    """Read and validate a session-log CSV (the typed table of :func:`session_log`)."""
    return session_log(path, n_levels=n_levels, max_attempts=max_attempts).table


def _read_csv(path: str | os.PathLike) -> tuple[pd.DataFrame, str]:
    """The cells of a log CSV as strings, and the log's name for messages."""
    path = Path(path)
    source = f"session log {str(path)!r}"
    try:
        return pd.read_csv(path, dtype=str, keep_default_na=False), source
    except FileNotFoundError:
        raise ValueError(f"{source} does not exist") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise ValueError(f"{source} is not a readable CSV file: {err}") from None


def write_log(
    log: pd.DataFrame | SessionLog,
    path: str | os.PathLike,
    *,
    n_levels: int = DEFAULT_N_LEVELS,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
) -> Path:
    """Write a log as CSV atomically (floats round-trip exactly).

    A DataFrame is validated first; a :class:`SessionLog` was validated when it was made.
    """
    if isinstance(log, SessionLog):
        table = log.table
    else:
        table = validate_log(log, n_levels=n_levels, max_attempts=max_attempts)
    return write_atomic(path, lambda tmp: table.to_csv(tmp, index=False))


# --- checks ---------------------------------------------------------------------------------


def _allowed(column: str, levels: tuple[str, ...]) -> tuple[str, ...]:
    return {"exercise_state": ES_NAMES, "assistance": levels, "outcome": PA_NAMES}[column]


def _as_numbers(values: pd.Series, dtype, valid, expected: str) -> np.ndarray:
    """Parse a column cell by cell, raising a row-numbered error for the first bad cell."""
    out = np.empty(len(values), dtype=dtype)
    for row, value in enumerate(values):
        try:
            number = float(value)
        except (TypeError, ValueError):
            number = float("nan")
        if not (np.isfinite(number) and valid(number)):
            raise _RowError(row, f"expected {expected}, got {value!r}")
        out[row] = number
    return out


def _as_int(values: pd.Series) -> np.ndarray:
    return _as_numbers(values, np.int64, lambda x: x == int(x) and abs(x) < 2**63, "an integer")


def _as_float(values: pd.Series) -> np.ndarray:
    return _as_numbers(values, np.float64, lambda x: x >= 0, "a finite number of seconds >= 0")


def _as_names(values: pd.Series, allowed: tuple[str, ...]) -> np.ndarray:
    out = np.asarray(values, dtype=object)
    for row, value in enumerate(out):
        if value not in allowed:
            raise _RowError(row, f"unknown state {value!r}; expected one of {list(allowed)}")
    return out.astype(str)


def _check_ranges(log: pd.DataFrame, max_attempts: int, source: str) -> None:
    checks = (
        ("session", log["session"] >= 0, "must be >= 0"),
        ("step", log["step"] >= 0, "must be >= 0"),
        ("token", log["token"].between(0, TASK_LENGTH - 1), f"must be in 0..{TASK_LENGTH - 1}"),
        ("attempt", log["attempt"].between(1, max_attempts), f"must be in 1..{max_attempts}"),
    )
    for column, ok, message in checks:
        bad = np.flatnonzero(~ok.to_numpy())
        if len(bad):
            row = int(bad[0])
            raise ValueError(
                f"{source} row {row} (CSV line {row + 2}), {column}: {message}, "
                f"got {log[column].iloc[row]}"
            )
    expected_es = np.asarray(ES_NAMES)[exercise_state(log["token"].to_numpy())]
    bad = np.flatnonzero(log["exercise_state"].to_numpy() != expected_es)
    if len(bad):
        row = int(bad[0])
        raise ValueError(
            f"{source} row {row} (CSV line {row + 2}), exercise_state: token "
            f"{log['token'].iloc[row]} is in the {str(expected_es[row])!r} state, got "
            f"{log['exercise_state'].iloc[row]!r}"
        )


def _check_sequences(log: pd.DataFrame, max_attempts: int, source: str) -> None:
    pa_index = {name: k for k, name in enumerate(PA_NAMES)}
    outcome = PA_TO_OUTCOME[log["outcome"].map(pa_index).to_numpy(dtype=np.int64)]
    session = log["session"].to_numpy()
    step, token, attempt = (log[c].to_numpy() for c in ("step", "token", "attempt"))
    seen: set[int] = set()
    for row in range(len(log)):
        first = row == 0 or session[row] != session[row - 1]
        if first:
            if int(session[row]) in seen:
                raise _sequence_error(
                    source,
                    row,
                    f"session {session[row]} appears twice, rows must be grouped by session",
                )
            seen.add(int(session[row]))
            expected = (0, 0, 1)
            what = "a session starts at step 0, token 0, attempt 1"
        else:
            prev = advance(token[row - 1], attempt[row - 1], outcome[row - 1], max_attempts)
            if bool(prev.done):
                raise _sequence_error(
                    source, row, "the exercise was already over (five tokens placed)"
                )
            expected = (step[row - 1] + 1, int(prev.tokens_placed), int(prev.attempt))
            what = "after the previous move the rules give"
        got = (step[row], token[row], attempt[row])
        if tuple(int(v) for v in got) != tuple(int(v) for v in expected):
            raise _sequence_error(
                source,
                row,
                f"{what} (step, token, attempt) = {tuple(int(v) for v in expected)}, "
                f"got {tuple(int(v) for v in got)}",
            )


def _sequence_error(source: str, row: int, message: str) -> ValueError:
    return ValueError(f"{source} row {row} (CSV line {row + 2}): {message}")
