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
reaction_time   seconds from the assistance to picking a token: in the outcome's
                reaction-time bin of the timeout T (``*_fast`` in [0, T/3), ``*_medium``
                in [T/3, 2T/3), ``*_slow`` in [2T/3, T)); exactly T for a timeout
elapsed_time    seconds from picking to placing the token, in [0, 3600]; 0 for a timeout
wait            optional (the timing model, ``docs/design/timing.md``): seconds the robot
                or therapist waited before offering the assistance, in [0, T); the offer
                was made only if the patient had not moved by then (``reaction_time >=
                wait``). A log without it offered every level at the start of the move.
exercise        optional (exercise adaptation, ``docs/design/exercise-adaptation.md``): the
                sorting rule the session played (one of the eight of Sect. 3), the same on
                every row of a session; with ``digits``, never alone
digits          optional, with ``exercise``: the numbers' digits, 2, 3 or 4. A log without
                the two columns played the patient's own exercise (the questionnaire's)
==============  =====================================================================

With a ``wait`` column the reaction time is counted from the start of the move (the same as
from the assistance when it is offered at once, as in every log without the column). The
timing model's moment of a move is the reaction-time bin its wait falls in
(:attr:`SessionLog.moment`).

Cells are parsed strictly: integers are ASCII digits with an optional minus sign (no
``+``, spaces, ``_`` separators or other scripts' digits), times are ASCII decimal numbers
(``12.5``, ``1e-3``); names are matched exactly. A header names each column once (other columns are ignored;
:func:`caresser_gym.records.io.read_csv_strings` reads the file), and a log has at least one
move.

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
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from caresser_gym._checks import check_number
from caresser_gym.records.io import read_csv_strings, shorten, write_atomic
from caresser_gym.task.exercise import (
    DEFAULT_MAX_ATTEMPTS,
    DEFAULT_N_LEVELS,
    DEFAULT_TIMEOUT,
    DIGIT_POOLS,
    ES_NAMES,
    PA_NAMES,
    PA_TO_OUTCOME,
    SORTING_RULES,
    TASK_LENGTH,
    Outcome,
    advance,
    exercise_state,
    level_names,
    validate_max_attempts,
)
from caresser_gym.task.timing import RT_BIN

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
OPTIONAL_COLUMNS: tuple[str, ...] = ("wait", "exercise", "digits")
"""Columns a log may have beside ``LOG_COLUMNS`` (kept, after them, when present)."""
EXERCISE_COLUMNS: tuple[str, ...] = ("exercise", "digits")
"""The optional columns of the exercise played, present together or not at all."""
_INT_COLUMNS = ("session", "step", "token", "attempt")
_FLOAT_COLUMNS = ("reaction_time", "elapsed_time")
MAX_ELAPSED_TIME = 3600.0
"""The longest time from picking a token to placing it that a log may record (seconds): an
hour, longer than any session; a larger value is a logging error."""
_INT_TEXT = re.compile(r"-?[0-9]+\Z")
_FLOAT_TEXT = re.compile(r"[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][-+]?[0-9]+)?\Z")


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
        moment: (M,) the timing model's moment 0..2 of each move (the reaction-time bin of
            its ``wait``), or None for a log without a ``wait`` column (every offer at once).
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
    moment: np.ndarray | None = None

    @property
    def n_moves(self) -> int:
        """M, the number of logged moves."""
        return len(self.pa)

    @property
    def exercise(self) -> tuple[str, int] | None:
        """``(rule, digits)`` the log's sessions played (the optional columns), or None for a
        log without them (the patient's own exercise).

        Raises:
            ValueError: the log's sessions played different exercises.
        """
        if "exercise" not in self.table:
            return None
        played = set(zip(self.table["exercise"], self.table["digits"].tolist(), strict=True))
        if len(played) != 1:
            raise ValueError(f"the log's sessions played several exercises: {sorted(played)}")
        rule, digits = played.pop()
        return str(rule), int(digits)

    @property
    def received(self) -> np.ndarray:
        """(M,) the level the patient received: ``tab``, but lev_0 where they moved before a
        timed offer (``docs/design/timing.md``, A3: they moved unassisted)."""
        if self.moment is None:
            return self.tab
        return np.where(RT_BIN[self.pa] >= self.moment, self.tab, 0)


LogSource = pd.DataFrame | SessionLog | str | os.PathLike
"""What :func:`session_log` accepts: a DataFrame, a validated log, or a CSV file."""


class _RowError(ValueError):
    pass


def make_log(rows: Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """Build a log DataFrame with the schema's column order from row mappings."""
    rows = list(rows)
    extra = [c for c in OPTIONAL_COLUMNS if any(c in row for row in rows)]
    frame = pd.DataFrame(rows, columns=[*LOG_COLUMNS, *extra])
    floats = [*_FLOAT_COLUMNS, *(c for c in extra if c == "wait")]
    ints = [*_INT_COLUMNS, *(c for c in extra if c == "digits")]
    return frame.astype({c: "int64" for c in ints} | {c: "float64" for c in floats})


def with_exercise(log: pd.DataFrame, rule: str, digits: int) -> pd.DataFrame:
    """A copy of a log DataFrame that records the exercise it played on every row (the
    optional ``exercise`` and ``digits`` columns; checked when the log is validated)."""
    return log.assign(exercise=str(rule), digits=int(digits))


def validate_log(
    log: pd.DataFrame,
    *,
    n_levels: int = DEFAULT_N_LEVELS,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
    timeout: float = DEFAULT_TIMEOUT,
    source: str = "session log",
    allow_empty: bool = False,
) -> pd.DataFrame:
    """Check a log against the schema and the exercise rules; return a typed copy.

    Args:
        log: the log, one row per move, with the columns ``LOG_COLUMNS`` in any order, each
            once, and optionally those of ``OPTIONAL_COLUMNS`` (other columns are ignored).
        n_levels, max_attempts: L and K.
        timeout: T, the seconds after which no move is a timeout (it sets the reaction-time
            bins).
        source: how messages name the log.
        allow_empty: accept a log with no moves (the journal of a session just started);
            otherwise a header without rows is refused.

    Raises:
        ValueError: naming the column, the row and the offending value.
    """
    if not isinstance(log, pd.DataFrame):
        raise TypeError(f"{source} must be a pandas DataFrame, got {type(log).__name__}")
    validate_max_attempts(max_attempts)
    check_number("timeout", timeout, low=0, low_open=True, unit="seconds")
    levels = level_names(n_levels)
    columns = [str(c) for c in log.columns]
    repeated = sorted({c for c in columns if columns.count(c) > 1})
    if repeated:
        raise ValueError(f"{source} has the column(s) {shorten(str(repeated))} more than once")
    missing = [c for c in LOG_COLUMNS if c not in columns]
    if missing:
        raise ValueError(
            f"{source} lacks column(s) {missing}; expected columns {list(LOG_COLUMNS)}, "
            f"got {shorten(str(columns))}"
        )
    if len(log) == 0 and not allow_empty:
        raise ValueError(f"{source} has no moves (a header and no rows)")
    kept = [*LOG_COLUMNS, *(c for c in OPTIONAL_COLUMNS if c in columns)]
    log = log.loc[:, kept].reset_index(drop=True)
    out = {}
    for column in kept:
        values = log[column]
        try:
            if column in _INT_COLUMNS or column == "digits":
                out[column] = _as_int(values)
            elif column in _FLOAT_COLUMNS or column == "wait":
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
    _check_exercise(typed, source)
    _check_times(typed, float(timeout), source)
    _check_sequences(typed, max_attempts, source)
    return typed


def session_log(
    log: LogSource,
    *,
    n_levels: int = DEFAULT_N_LEVELS,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
    timeout: float = DEFAULT_TIMEOUT,
    source: str = "session log",
    allow_empty: bool = False,
) -> SessionLog:
    """Validate a log once and return it with its index arrays.

    Args:
        log: a DataFrame in the schema, a CSV file (str or path), or a :class:`SessionLog`,
            which is returned as it is (it was validated when it was made).
        n_levels, max_attempts: L and K to check against.
        timeout: T in seconds, which bounds the reaction times (see :func:`validate_log`).
        source: how error messages name the log (a file is named by its path).
        allow_empty: accept a log with no moves (see :func:`validate_log`).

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
    table = validate_log(
        log,
        n_levels=n_levels,
        max_attempts=max_attempts,
        timeout=timeout,
        source=source,
        allow_empty=allow_empty,
    )
    names = {"exercise_state": ES_NAMES, "assistance": level_names(n_levels), "outcome": PA_NAMES}
    codes = {c: _codes(table[c], names[c]) for c in names}
    moment = None
    if "wait" in table:  # the bin of the wait, with the reaction-time bins' own thresholds
        wait = table["wait"].to_numpy()
        moment = (wait >= timeout / 3).astype(np.int64) + (wait >= 2 * timeout / 3)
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
        moment=moment,
    )


def read_log(
    path: str | os.PathLike,
    *,
    n_levels: int = DEFAULT_N_LEVELS,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
    timeout: float = DEFAULT_TIMEOUT,
    allow_empty: bool = False,
) -> pd.DataFrame:
    """Read and validate a session-log CSV (the typed table of :func:`session_log`)."""
    kw = {"n_levels": n_levels, "max_attempts": max_attempts, "timeout": timeout}
    kw |= {"allow_empty": allow_empty}
    return session_log(path, **kw).table


def _read_csv(path: str | os.PathLike) -> tuple[pd.DataFrame, str]:
    """The cells of a log CSV as strings, and the log's name for messages."""
    source = f"session log {str(path)!r}"
    return read_csv_strings(path, source), source


def write_log(
    log: pd.DataFrame | SessionLog,
    path: str | os.PathLike,
    *,
    n_levels: int = DEFAULT_N_LEVELS,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
    timeout: float = DEFAULT_TIMEOUT,
    allow_empty: bool = False,
) -> Path:
    """Write a log as CSV atomically (floats round-trip exactly).

    A DataFrame is validated first (for L, K and the timeout T; ``allow_empty`` as for
    :func:`validate_log`); a :class:`SessionLog` was validated when it was made.
    """
    if isinstance(log, SessionLog):
        table = log.table
    else:
        kw = {"n_levels": n_levels, "max_attempts": max_attempts, "timeout": timeout}
        kw |= {"allow_empty": allow_empty}
        table = validate_log(log, **kw)
    return write_atomic(path, lambda tmp: table.to_csv(tmp, index=False))


# --- checks ---------------------------------------------------------------------------------


def _codes(values: pd.Series, names: tuple[str, ...]) -> np.ndarray:
    """The index in ``names`` of each value of a validated column (every value is one of them).

    A dict lookup per cell: ``Series.map`` costs about a millisecond a call whatever the
    length, and a study validates thousands of logs of a few dozen moves."""
    index = {name: k for k, name in enumerate(names)}
    return np.fromiter((index[v] for v in values.to_numpy()), np.int64, len(values))


def _allowed(column: str, levels: tuple[str, ...]) -> tuple[str, ...]:
    return {
        "exercise_state": ES_NAMES,
        "assistance": levels,
        "outcome": PA_NAMES,
        "exercise": tuple(SORTING_RULES),
    }[column]


def _as_numbers(values: pd.Series, dtype, parse, expected: str) -> np.ndarray:
    """Parse a column cell by cell, raising a row-numbered error for the first bad cell."""
    out = np.empty(len(values), dtype=dtype)
    for row, value in enumerate(values):
        number = parse(value)
        if number is None:
            raise _RowError(row, f"expected {expected}, got {_shown(value)}")
        out[row] = number
    return out


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:37]}... ({len(str(value))} characters)"


def _int_cell(value: object) -> int | None:
    """An integer from ASCII digits, an int, or an integral float; None for anything else."""
    if isinstance(value, str):
        number = int(value) if _INT_TEXT.match(value) and len(value) <= 19 else None
    elif isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_):
        number = int(value)
    elif isinstance(value, float | np.floating) and np.isfinite(value) and value == int(value):
        number = int(value)
    else:
        return None
    return number if number is not None and abs(number) < 2**63 else None


def _float_cell(value: object) -> float | None:
    """A finite number >= 0 from an ASCII decimal or a real number; None for anything else."""
    if isinstance(value, str):
        number = float(value) if _FLOAT_TEXT.match(value) else None
    elif isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    ):
        number = float(value)
    else:
        return None
    return number if number is not None and np.isfinite(number) and number >= 0 else None


def _as_int(values: pd.Series) -> np.ndarray:
    return _as_numbers(values, np.int64, _int_cell, "an integer")


def _as_float(values: pd.Series) -> np.ndarray:
    return _as_numbers(values, np.float64, _float_cell, "a finite number of seconds >= 0")


def _as_names(values: pd.Series, allowed: tuple[str, ...]) -> np.ndarray:
    out = np.asarray(values, dtype=object)
    for row, value in enumerate(out):
        if value not in allowed:
            raise _RowError(row, f"unknown state {value!r}; expected one of {list(allowed)}")
    return out.astype(str)


def _check_ranges(log: pd.DataFrame, max_attempts: int, source: str) -> None:
    session, step, token, attempt = (
        log[c].to_numpy() for c in ("session", "step", "token", "attempt")
    )
    checks = (
        ("session", session >= 0, "must be >= 0"),
        ("step", step >= 0, "must be >= 0"),
        ("token", (token >= 0) & (token <= TASK_LENGTH - 1), f"must be in 0..{TASK_LENGTH - 1}"),
        ("attempt", (attempt >= 1) & (attempt <= max_attempts), f"must be in 1..{max_attempts}"),
    )
    for column, ok, message in checks:
        bad = np.flatnonzero(~ok)
        if len(bad):
            row = int(bad[0])
            raise ValueError(
                f"{source} row {row} (CSV line {row + 2}), {column}: {message}, "
                f"got {log[column].iloc[row]}"
            )
    expected_es = np.asarray(ES_NAMES)[exercise_state(token)]
    bad = np.flatnonzero(log["exercise_state"].to_numpy() != expected_es)
    if len(bad):
        row = int(bad[0])
        raise ValueError(
            f"{source} row {row} (CSV line {row + 2}), exercise_state: token "
            f"{log['token'].iloc[row]} is in the {str(expected_es[row])!r} state, got "
            f"{log['exercise_state'].iloc[row]!r}"
        )


def _check_exercise(log: pd.DataFrame, source: str) -> None:
    """The exercise columns: both or neither, digits of a token pool, one exercise a session."""
    present = [c for c in EXERCISE_COLUMNS if c in log]
    if not present:
        return
    if len(present) == 1:
        missing = next(c for c in EXERCISE_COLUMNS if c not in log)
        raise ValueError(f"{source} has the column {present[0]!r} without {missing!r}")
    digits = log["digits"].to_numpy()
    for row in np.flatnonzero(~np.isin(digits, list(DIGIT_POOLS)))[:1]:
        raise ValueError(
            f"{source} row {row} (CSV line {row + 2}), digits: must be one of "
            f"{sorted(DIGIT_POOLS)}, got {int(digits[row])}"
        )
    session = log["session"].to_numpy()
    played = list(zip(log["exercise"], digits, strict=True))
    for row in range(1, len(log)):
        if session[row] == session[row - 1] and played[row] != played[row - 1]:
            raise ValueError(
                f"{source} row {row} (CSV line {row + 2}), exercise: a session plays one "
                f"exercise, got {played[row - 1][0]}/{played[row - 1][1]} then "
                f"{played[row][0]}/{played[row][1]}"
            )


def _check_times(log: pd.DataFrame, timeout: float, source: str) -> None:
    """Reaction times in the outcome's bin of the timeout, elapsed times in range."""
    pa = _codes(log["outcome"], PA_NAMES)
    is_timeout = PA_TO_OUTCOME[pa] == Outcome.TIMEOUT
    rt_bin = pa % 3  # fast, medium, slow (PatientAction's order)
    reaction, elapsed = log["reaction_time"].to_numpy(), log["elapsed_time"].to_numpy()
    low, high = rt_bin * timeout / 3, (rt_bin + 1) * timeout / 3
    in_bin = np.where(is_timeout, reaction == timeout, (reaction >= low) & (reaction < high))
    for row in np.flatnonzero(~in_bin)[:1]:
        outcome = log["outcome"].iloc[row]
        if is_timeout[row]:
            need = f"a timeout is logged with reaction_time = the timeout, {timeout:g}"
        else:
            need = (
                f"outcome {outcome!r} needs a reaction time in [{low[row]:g}, {high[row]:g}) s "
                f"(timeout {timeout:g} s)"
            )
        raise ValueError(
            f"{source} row {row} (CSV line {row + 2}), reaction_time: {need}, got {float(reaction[row])!r}"
        )
    if "wait" in log:
        for row in np.flatnonzero(log["wait"].to_numpy() >= timeout)[:1]:
            raise ValueError(
                f"{source} row {row} (CSV line {row + 2}), wait: the offer must come before the "
                f"timeout, in [0, {timeout:g}) s, got {float(log['wait'].iloc[row])!r}"
            )
    ok = np.where(is_timeout, elapsed == 0, elapsed <= MAX_ELAPSED_TIME)
    for row in np.flatnonzero(~ok)[:1]:
        need = (
            "a timeout has no elapsed time (0)"
            if is_timeout[row]
            else (f"must be at most {MAX_ELAPSED_TIME:g} s")
        )
        raise ValueError(
            f"{source} row {row} (CSV line {row + 2}), elapsed_time: {need}, got {float(elapsed[row])!r}"
        )


def _check_sequences(log: pd.DataFrame, max_attempts: int, source: str) -> None:
    outcome = PA_TO_OUTCOME[_codes(log["outcome"], PA_NAMES)]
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
