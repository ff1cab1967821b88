"""A sweep directory: its marker, its lock, and the result rows written as cells finish.

Layout::

    sweep.json      the marker: format, the package that wrote it, the spec and its hash
    spec.toml       the spec file as given (for the record)
    results.csv     one row per finished cell, ordered by cell_id
    timings.csv     per cell: wall and CPU seconds, the worker's peak memory, host, pid, engine, the time
                    it finished, and the kind's timing columns (kept apart so that
                    results.csv does not depend on the run)
    errors/cell-<id>.txt   the traceback of a failed cell
    values/<column>/cell-<id>.txt   a large result value, beside results.csv (a kind's
                    ``file_columns``, e.g. ``irl_history``; load_results(files=True) joins it)
    summary.csv, summary.md   mean and 95% CI per group (written at the end)
    .lock           held while a sweep writes the directory (caresser_gym.records.lock)

Writes are atomic: each finished cell rewrites ``timings.csv`` then ``results.csv``, each into
a temporary file in the directory, flushed to disk, then renamed over the old one. A process
killed at any moment (even ``kill -9`` mid-write) leaves the previous complete file; the
temporary file it may leave is deleted by the next run. Rows are kept as the text written, so a
resumed sweep writes the same bytes as an uninterrupted one.

Resuming trusts nothing it did not write. ``results.csv`` is read strictly (every line has the
header's fields, no NUL byte, no unclosed quote, each ``cell_id`` written as the store writes it
and once) and every row is checked against the spec: its ``job``, ``seed`` and grid values
must be the cell's, its ``status`` ``ok`` or ``error``, and a row recorded by this version
must have the SHA-256 that ``timings.csv`` holds for it (a changed value, seed or setting). A
row that fails is refused, naming the file and the line, and nothing is run or written: a
hand-edited or damaged file is the user's to restore (or to delete that line, which runs the
cell again), never silently replaced. An error row whose digest differs is the one exception:
a kill between the two renames leaves the new digest of a cell that runs again anyway.

Lock. The runner holds the directory's lock (:mod:`caresser_gym.records.lock`, the file
``.lock``) while it writes: a second sweep on the same directory is refused with the holder
named, and a crashed sweep's lock is freed by the kernel, never in the way of the next run.
"""

from __future__ import annotations

import csv
import datetime
import hashlib
import json
import os
import re
import shutil
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from caresser_gym import __version__
from caresser_gym.records.io import MAX_FILE_BYTES, atomic_path, shorten
from caresser_gym.records.lock import LOCK_NAME
from caresser_gym.sweep.kinds import get_kind
from caresser_gym.sweep.spec import Cell, SweepSpec

FORMAT = "caresser-sweep/1"
MARKER = "sweep.json"
SPEC_COPY = "spec.toml"
RESULTS = "results.csv"
TIMINGS = "timings.csv"
SUMMARY_CSV = "summary.csv"
SUMMARY_MD = "summary.md"
ERRORS = "errors"
OWNED_FILES = (MARKER, SPEC_COPY, RESULTS, TIMINGS, SUMMARY_CSV, SUMMARY_MD)
"""The files a sweep writes (``--fresh`` deletes these, ``errors/``, ``values/`` and nothing
else)."""

TIMING_COLUMNS = (
    "cell_id",
    "status",
    "seconds",
    "cpu_seconds",
    "worker_peak_rss_mb",
    "host",
    "pid",
    "engine",
    "finished_at",
    "row_sha256",
)
"""``timings.csv``'s columns (then the kinds' timing columns): the cell's wall-clock and CPU
seconds in its worker, the worker's peak resident memory so far (MiB), where it ran, when
the driver recorded it (Unix time), and the SHA-256 of the cell's row in ``results.csv``
(:func:`row_digest`: a resumed sweep trusts a row only as it was written)."""

FILES = "values"
"""The folder of the result values stored beside ``results.csv``
(:attr:`JobKind.file_columns <caresser_gym.sweep.kinds.JobKind.file_columns>`):
``values/<column>/cell-<id>.txt``."""
_CELL_ID = re.compile(r"(?:0|[1-9][0-9]*)\Z")
"""A ``cell_id`` as the store writes it: ASCII digits, no sign, space, underscore or leading 0."""
_FIELD_LIMIT = MAX_FILE_BYTES
"""The largest CSV field read (the csv module's default, 128 KiB, stopped folders whose rows
held an MCE-IRL history; new rows keep such values beside the CSV, in :data:`FILES`)."""


def format_value(value: Any) -> str:
    """A scalar as the text of a CSV field: floats round-trip exactly (``repr``), None is
    empty."""
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _is_ours(path: Path) -> bool:
    """Files a sweep may leave besides its owned ones: the lock and temporary files."""
    return path.name == LOCK_NAME or (path.name.startswith(".") and path.name.endswith(".tmp"))


def _remove_temporaries(folder: Path) -> None:
    for pattern in [f".{name}.*.tmp" for name in OWNED_FILES] + [".cell-*.txt.*.tmp"]:
        for path in [*folder.glob(pattern), *(folder / ERRORS).glob(pattern)]:
            path.unlink(missing_ok=True)


def _read_marker(folder: Path) -> dict[str, Any] | None:
    """The marker if it is a sweep's (its format, and an identity of blocks), else None."""
    try:
        marker = json.loads((folder / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(marker, dict) or marker.get("format") != FORMAT:
        return None
    identity = marker.get("identity")
    blocks = identity.get("blocks") if isinstance(identity, dict) else None
    if not isinstance(blocks, list) or not all(isinstance(b, dict) for b in blocks):
        return None
    return marker


def check_directory(folder: str | os.PathLike, *, fresh: bool) -> None:
    """Refuse a directory a sweep may not write: a file, or a non-empty directory that no
    sweep created (``--fresh`` is allowed only where a sweep's marker is).

    Raises:
      ValueError: with the reason, in one line.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"--out {str(folder)!r} is a file, not a directory")
    if not folder.is_dir() or _read_marker(folder) is not None:
        return
    if any(not _is_ours(path) for path in folder.iterdir()):
        if fresh:
            raise ValueError(
                f"--fresh clears only a directory that caresser sweep created (it holds "
                f"{MARKER}); {str(folder)!r} does not: choose another --out"
            )
        raise ValueError(
            f"--out {str(folder)!r} is not empty and is not a sweep directory (no {MARKER}); "
            "choose another --out"
        )


_ABSENT = object()


def _difference(old: Mapping[str, Any], new: Mapping[str, Any]) -> str:
    """Where two spec identities (:meth:`SweepSpec.identity`) differ, in words."""
    old_blocks, new_blocks = old.get("blocks", []), new["blocks"]
    if len(old_blocks) != len(new_blocks):
        return f"its number of grid blocks ({len(old_blocks)} -> {len(new_blocks)})"
    parts = []
    for i, (was, now) in enumerate(zip(old_blocks, new_blocks, strict=True)):
        keys = []
        for key in ("kind", "params", "grid", "seeds"):
            if was.get(key) == now[key]:
                continue
            if isinstance(now[key], dict) and isinstance(was.get(key), dict):
                names = dict.fromkeys([*was[key], *now[key]])
                keys += [f"{key}.{n}" for n in names if was[key].get(n) != now[key].get(n)]
            else:
                keys.append(key)
        before, after = was.get("defaults", {}), now["defaults"]
        # A parameter with default None that only one side has is a change too.
        changed = [
            f"{name}: {before.get(name, '(none)')!r} -> {after.get(name, '(none)')!r}"
            for name in dict.fromkeys([*before, *after])
            if before.get(name, _ABSENT) != after.get(name, _ABSENT)
        ]
        if changed:
            keys.append(f"the defaults of kind {now['kind']!r} ({'; '.join(changed)})")
        if keys:
            parts.append(f"block {i}: {', '.join(keys)}")
    return "; ".join(parts) or "its hash"


class SweepStore:
    """The rows of one sweep directory, kept in memory and rewritten atomically.

    Use under the directory's lock (:func:`caresser_gym.records.lock.acquire`): :meth:`open` checks (or starts) the directory for a spec, then
    :meth:`record` saves each finished cell.
    """

    def __init__(self, folder: str | os.PathLike, spec: SweepSpec) -> None:
        self.folder = Path(folder)
        self.spec = spec
        self.grid_names = spec.grid_names
        self.rows: dict[int, dict[str, str]] = {}
        self.timings: dict[int, dict[str, str]] = {}

    # --- opening ---

    def open(self, *, fresh: bool, spec_text: str | None = None) -> None:
        """Check the directory against the spec (or start it), and load its finished rows.

        Args:
          fresh: delete the sweep's files first (the directory must carry the marker).
          spec_text: the spec file's text, kept as ``spec.toml``.

        Raises:
          ValueError: the directory holds a sweep of another spec, or unreadable results.
        """
        self.folder.mkdir(parents=True, exist_ok=True)
        _remove_temporaries(self.folder)
        marker = _read_marker(self.folder)
        if marker is not None and fresh:
            for name in OWNED_FILES:
                (self.folder / name).unlink(missing_ok=True)
            shutil.rmtree(self.folder / ERRORS, ignore_errors=True)
            shutil.rmtree(self.folder / FILES, ignore_errors=True)
            marker = None
        identity, digest = self.spec.identity(), self.spec.sha256()
        if marker is not None and marker.get("spec_sha256") not in self.spec.recorded_hashes():
            try:
                finished = str(len(_read_rows(self.folder / RESULTS, ())[0]))
            except ValueError:
                finished = "unreadable"
            raise ValueError(
                f"{str(self.folder)!r} holds a sweep of another spec (it differs in "
                f"{_difference(marker.get('identity', {}), identity)}); use another --out, or "
                f"--fresh to discard its {finished} recorded cells"
            )
        # The rows are checked before anything is written: a refused directory stays as it was.
        rows, lines = _read_rows(self.folder / RESULTS, ("cell_id", "job", "seed", "status"))
        self.timings = _read_rows(self.folder / TIMINGS, ("cell_id", "status"))[0]
        self._check_rows(rows, lines)
        self.rows = rows
        now = datetime.datetime.now().isoformat(timespec="seconds")
        marker = {
            "format": FORMAT,
            "created_by": f"caresser-gym {__version__} (caresser sweep)",
            "created": now if marker is None else marker.get("created", now),
            "spec_sha256": digest,
            "cells": len(self.spec.cells()),
            "identity": identity,
            "spec": self.spec.to_dict(),
        }
        self._write_text(MARKER, json.dumps(marker, indent=2) + "\n")
        if spec_text is not None:
            self._write_text(SPEC_COPY, spec_text)

    def _check_rows(self, rows: dict[int, dict[str, str]], lines: dict[int, int]) -> None:
        """Every row of ``results.csv`` is one of this spec's cells, as the store wrote it."""
        cells, path = self.spec.cells(), self.folder / RESULTS
        for cell_id, row in rows.items():
            where = f"{str(path)!r} line {lines[cell_id]}"
            if cell_id >= len(cells):
                raise ValueError(
                    f"{where} is a row of cell {cell_id}, which this spec does not have (it has "
                    f"cells 0..{len(cells) - 1}): it is not this sweep's"
                )
            cell = cells[cell_id]
            expected = {"job": cell.kind, "seed": str(cell.seed)}
            expected |= {n: format_value(cell.setting.get(n)) for n in self.grid_names}
            wrong = [k for k, v in expected.items() if row.get(k, "") != v]
            status = row.get("status")
            if not wrong and status not in ("ok", "error"):
                wrong = ["status"]
            if not wrong and (status == "error") != ("error_type" in row):
                wrong = ["status", "error_type"]
            if wrong:
                found = {k: row.get(k, "") for k in wrong}
                want = {k: expected.get(k, "ok or error") for k in wrong}
                raise ValueError(
                    f"{where} is not cell {cell_id} as this sweep wrote it ({found} where the "
                    f"spec has {want}); restore the file, or delete that line to run the cell again"
                )
            digest = self.timings.get(cell_id, {}).get("row_sha256")
            if digest is not None and digest != row_digest(row) and status == "ok":
                raise ValueError(
                    f"{where} (cell {cell_id}) differs from the row this sweep recorded (its "
                    f"SHA-256 in {TIMINGS}): restore the file, or delete that line to run the "
                    "cell again"
                )

    @property
    def finished(self) -> set[int]:
        """The cells whose row says ``ok`` (a failed cell runs again on the next run)."""
        return {cell_id for cell_id, row in self.rows.items() if row.get("status") == "ok"}

    # --- recording ---

    def record(self, cell: Cell, outcome: Mapping[str, Any], engine: str) -> dict[str, str]:
        """Save a finished cell's row (and its timing and traceback); returns the row."""
        row = {"cell_id": str(cell.id), "job": cell.kind, "seed": str(cell.seed)}
        row |= {n: format_value(cell.setting[n]) for n in self.grid_names if n in cell.setting}
        timing = {
            "cell_id": str(cell.id),
            "seconds": format_value(float(outcome["seconds"])),
            "cpu_seconds": format_value(outcome.get("cpu_seconds")),
            "worker_peak_rss_mb": format_value(round(float(outcome["worker_peak_rss_mb"]), 1)),
            "host": str(outcome.get("host", "")),
            "pid": str(outcome.get("pid", "")),
            "engine": engine,
            "finished_at": format_value(time.time()),
        }
        status, error = outcome["status"], None
        values: dict[str, str] = {}
        timing_columns = get_kind(cell.kind).timing_columns
        if status == "ok":
            for column, value in outcome["result"].items():
                text = format_value(value)
                if column in timing_columns:
                    timing[column] = text
                elif column in row and row[column] != text:
                    error = (
                        "ValueError",
                        f"result column {column!r} = {text} disagrees with the cell's "
                        f"{column} = {row[column]}",
                    )
                elif column not in row:
                    values[column] = text
        else:
            error = (outcome["error_type"], outcome["error_message"])
        if error is not None:
            status, values = "error", {"error_type": error[0], "error_message": error[1]}
        row["status"] = timing["status"] = status
        file_columns = get_kind(cell.kind).file_columns
        for column in [c for c in values if c in file_columns]:
            self._write_text(Path(FILES) / column / f"cell-{cell.id}.txt", values.pop(column))
        row |= values
        self.rows[cell.id] = {k: v for k, v in row.items() if v != ""}
        timing["row_sha256"] = row_digest(self.rows[cell.id])
        self.timings[cell.id] = {k: v for k, v in timing.items() if v != ""}
        # Timings first: a kill between the two renames then leaves a timing of a cell that
        # reruns, never a result row without its timing.
        self._write_rows(TIMINGS, self.timings, self._timing_columns())
        self._write_rows(RESULTS, self.rows, self._result_columns())
        self._record_traceback(cell.id, outcome.get("traceback") if status == "error" else None)
        return self.rows[cell.id]

    def _result_columns(self) -> list[str]:
        fixed = ["cell_id", "job", "seed", *self.grid_names, "status"]
        errors = ["error_type", "error_message"]
        seen = dict.fromkeys(fixed)
        for cell_id in sorted(self.rows):
            seen |= dict.fromkeys(k for k in self.rows[cell_id] if k not in errors)
        return [*seen, *errors]

    def _timing_columns(self) -> list[str]:
        seen = dict.fromkeys(TIMING_COLUMNS)
        for cell_id in sorted(self.timings):
            seen |= dict.fromkeys(self.timings[cell_id])
        return list(seen)

    def _write_rows(self, name: str, rows: dict[int, dict[str, str]], columns: list[str]) -> None:
        with (
            atomic_path(self.folder / name) as tmp,
            open(tmp, "w", newline="", encoding="utf-8") as f,
        ):
            writer = csv.writer(f, lineterminator="\n")
            writer.writerow(columns)
            for cell_id in sorted(rows):
                writer.writerow([rows[cell_id].get(c, "") for c in columns])

    def _record_traceback(self, cell_id: int, text: str | None) -> None:
        path = self.folder / ERRORS / f"cell-{cell_id}.txt"
        if text is None:
            path.unlink(missing_ok=True)
        else:
            self._write_text(path.relative_to(self.folder), text)

    def _write_text(self, name: str | Path, text: str) -> None:
        with atomic_path(self.folder / name) as tmp:
            tmp.write_text(text, encoding="utf-8")


def row_digest(row: Mapping[str, str]) -> str:
    """The SHA-256 of a ``results.csv`` row (its non-empty fields), as ``timings.csv`` keeps
    it."""
    text = json.dumps(dict(sorted(row.items())), separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _read_rows(
    path: Path, required: tuple[str, ...]
) -> tuple[dict[int, dict[str, str]], dict[int, int]]:
    """A CSV file the store wrote, read strictly: its rows by ``cell_id`` (empty fields left
    out, so that a resumed sweep sees what an uninterrupted one kept in memory) and each row's
    line number.

    Raises:
      ValueError: naming the file and the line: not UTF-8, a NUL byte, an unclosed quote, a
        missing or repeated column, a line with more or fewer fields than the header, a
        ``cell_id`` not written as the store writes it (`` 4``, ``+4``, ``04``, ``1_0``,
        other scripts' digits), or one ``cell_id`` twice.
    """
    if not path.is_file():
        return {}, {}
    rows: dict[int, dict[str, str]] = {}
    lines: dict[int, int] = {}
    limit = csv.field_size_limit(_FIELD_LIMIT)
    line = 1
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.reader(f, strict=True)
            header = next(reader, None)
            if header is None:
                return {}, {}
            missing = [c for c in required if c not in header]
            if missing or len(set(header)) != len(header) or "" in header:
                raise ValueError(
                    f"{str(path)!r} line 1: the header {shorten(repr(header))} is not a sweep's "
                    f"(it needs the columns {list(required)}, each once, none empty)"
                )
            for fields in reader:
                line = reader.line_num
                where = f"{str(path)!r} line {line}"
                if len(fields) != len(header):
                    raise ValueError(
                        f"{where} has {len(fields)} fields where its header has {len(header)}"
                    )
                row = dict(zip(header, fields, strict=True))
                if not _CELL_ID.match(row["cell_id"]):
                    raise ValueError(
                        f"{where} has the cell_id {row['cell_id']!r}, not one the sweep writes "
                        "(ASCII digits, no sign, space or leading zero)"
                    )
                cell_id = int(row["cell_id"])
                if cell_id in rows:
                    raise ValueError(
                        f"{where} repeats cell {cell_id} (first on line {lines[cell_id]})"
                    )
                rows[cell_id] = {k: v for k, v in row.items() if v != ""}
                lines[cell_id] = line
    except UnicodeDecodeError as err:
        raise ValueError(f"{str(path)!r} is not UTF-8 text: {err.reason}") from None
    except csv.Error as err:
        raise ValueError(f"{str(path)!r} line {line + 1}: {err}") from None
    finally:
        csv.field_size_limit(limit)
    return rows, lines


def load_results(
    folder: str | os.PathLike,
    *,
    timings: bool = False,
    files: bool = False,
    parameters: bool = False,
):
    """A sweep directory's ``results.csv`` as a pandas DataFrame (ordered by ``cell_id``).

    Args:
      folder: the sweep directory.
      timings: also join ``timings.csv``'s columns (seconds, memory, the kind's timing
        columns) on ``cell_id``.
      files: also join the values stored beside the CSV (``values/<column>/cell-<id>.txt``,
        a kind's ``file_columns``) as columns of text (missing: NaN).
      parameters: every parameter each cell received (defaults, its block's fixed ones and
        its grid values, from the ``spec.toml`` kept in the folder) as columns, where
        ``results.csv`` holds only the grid's varying ones: blocks that differ only in a
        fixed parameter are told apart by it.

    Raises:
      ValueError: the directory has no results (or, with ``parameters``, no readable spec).
    """
    import pandas as pd

    folder = Path(folder)
    if not (folder / RESULTS).is_file():
        raise ValueError(f"{str(folder)!r} has no {RESULTS}: run the sweep first")
    frame = pd.read_csv(folder / RESULTS)
    if timings and (folder / TIMINGS).is_file():
        extra = pd.read_csv(folder / TIMINGS).drop(
            columns=["status", "row_sha256"], errors="ignore"
        )
        frame = frame.merge(extra, on="cell_id", how="left")
    columns: dict[str, list] = {}  # set at the end in one step (see _with_columns)
    if files and (folder / FILES).is_dir():
        for column in sorted(p.name for p in (folder / FILES).iterdir() if p.is_dir()):
            stored = [folder / FILES / column / f"cell-{int(i)}.txt" for i in frame["cell_id"]]
            texts = [p.read_text(encoding="utf-8") if p.is_file() else None for p in stored]
            if column in frame:  # an earlier version's rows kept the value in the CSV
                texts = [
                    t if t is not None else v for t, v in zip(texts, frame[column], strict=True)
                ]
            columns[column] = texts
    if parameters:
        from caresser_gym.sweep.spec import read_spec

        cells = {cell.id: cell.params for cell in read_spec(folder / SPEC_COPY)[0].cells()}
        given = [cells[int(i)] for i in frame["cell_id"]]
        for name in dict.fromkeys(n for params in given for n in params):
            columns[name] = [params.get(name) for params in given]
    return _with_columns(frame, columns)


def _with_columns(frame, columns: dict[str, list]):
    """``frame`` with ``columns`` (name -> one value per row): a column it has is replaced
    where it stands, the others are appended in order.

    One ``pd.concat`` for the new columns: pandas 3's ``read_csv`` gives every column a block
    of its own, so that inserting even one column into a results file of over 100 columns
    warns that the frame is fragmented (``PerformanceWarning``), and each insert copies.
    """
    import pandas as pd

    added = {name: values for name, values in columns.items() if name not in frame}
    for name, values in columns.items():
        if name not in added:
            frame[name] = values
    if not added:
        return frame
    return pd.concat([frame, pd.DataFrame(added, index=frame.index)], axis=1)


__all__ = [
    "FORMAT",
    "MARKER",
    "OWNED_FILES",
    "RESULTS",
    "TIMINGS",
    "SweepStore",
    "check_directory",
    "format_value",
    "load_results",
    "row_digest",
]
