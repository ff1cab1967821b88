"""Files: atomic writes, strict readers of JSON and CSV, output paths, and Markdown tables.

Every artefact is written to a temporary file and renamed into place, so a crash or a failed
validation half-way through a write never leaves a truncated network, log or policy behind:
readers see either the old file or the new one. A process killed between the two may leave
its temporary file (``.NAME.XXXXXXXX.tmp``); :func:`remove_temporaries` deletes them where the
project owns the folder.

Reading is strict, in one place per format, so that every reader of the project refuses the
same things with a one-line ``ValueError`` that names the file:

* :func:`read_json`: UTF-8 text of at most :data:`MAX_FILE_BYTES`, nested at most
  :data:`MAX_JSON_DEPTH` deep (checked before parsing, so deep input never reaches the
  recursive parser), no repeated key in an object, no ``NaN`` / ``Infinity``, no number that
  does not fit a float or an integer of more than :data:`MAX_INT_DIGITS` digits; optionally
  validated against one of the schemas shipped in ``caresser_gym/data/*.schema.json``
  (:func:`check_schema`, with the ``jsonschema`` library).
* :func:`read_csv_strings`: UTF-8 text (a leading byte-order mark is allowed), a header of
  distinct names, every row with the header's number of fields; cells come back as strings
  for the format's own reader to parse.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import io
import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterator
from importlib import resources
from pathlib import Path
from typing import Any

import pandas as pd

MAX_FILE_BYTES = 64 * 2**20
"""The largest file a reader accepts (64 MiB; the project's largest files are far smaller)."""
MAX_JSON_DEPTH = 32
"""The deepest nesting of JSON arrays and objects a reader accepts (the formats use 4)."""
MAX_INT_DIGITS = 19
"""The most digits a JSON integer may have (int64 has 19)."""

TEMPORARY = re.compile(r"^\..+\.[^.]+\.tmp$")
"""The name of a temporary file or folder of :func:`atomic_path` or :func:`atomic_folder`."""


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success it replaces ``path`` atomically.

    The temporary file lives in the destination folder so that ``os.replace`` is a rename on
    the same file system. If the body raises, the temporary file is removed and ``path`` is
    left untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    # mkstemp creates the file private (0600); give it the mode a plain open() would.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        with open(tmp_path, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def atomic_folder(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary folder next to ``path``; on success it is renamed to ``path``.

    The folder appears complete or not at all, whatever happens while it is filled: the body
    writes every file into the temporary folder, and the rename publishes them together. If
    the body raises, the temporary folder is deleted. ``path`` must not exist yet.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)
    try:
        yield tmp
        os.rename(tmp, path)  # fails, rather than merging, if path appeared meanwhile
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def remove_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Delete the temporary files and folders that killed writers left directly in ``folder``.

    Only for a folder the project owns and holds locked (a run directory): the names are
    those of :func:`atomic_path` and :func:`atomic_folder`, ``.NAME.XXXXXXXX.tmp``.

    Returns:
        The paths removed.
    """
    removed = []
    folder = Path(folder)
    if not folder.is_dir():
        return removed
    for path in sorted(folder.iterdir()):
        if TEMPORARY.match(path.name):
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink(missing_ok=True)
            removed.append(path)
    return removed


def write_atomic(path: str | os.PathLike, writer: Callable[[Path], Any]) -> Path:
    """Call ``writer(tmp_path)`` and move the result to ``path`` atomically."""
    with atomic_path(path) as tmp:
        writer(tmp)
    return Path(path)


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def write_json_atomic(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically.

    Keys keep their insertion order, which is deterministic, so the same object always gives
    the same bytes. NaN and infinities are refused (they are not JSON).
    """
    return write_text_atomic(path, json.dumps(obj, indent=2, allow_nan=False) + "\n")


# --- reading ---------------------------------------------------------------------------------


def read_text(path: str | os.PathLike, source: str) -> str:
    """The UTF-8 text of a file, or a one-line ``ValueError`` that starts with ``source``.

    Args:
        path: the file.
        source: how messages name it, e.g. ``"policy file 'a/policy.json'"``.

    Raises:
        ValueError: the file does not exist, is a directory, cannot be read, is larger than
            :data:`MAX_FILE_BYTES` or is not UTF-8 text.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        if path.is_dir():
            raise IsADirectoryError(21, "Is a directory")
        data = path.read_bytes() if size <= MAX_FILE_BYTES else None
    except FileNotFoundError:
        raise ValueError(f"{source} does not exist") from None
    except IsADirectoryError:
        raise ValueError(f"{source} is a directory, not a file") from None
    except OSError as err:
        raise ValueError(f"cannot read {source}: {err.strerror or err}") from None
    except ValueError as err:  # a path with a NUL byte
        raise ValueError(f"{source} is not a valid path: {err}") from None
    if data is None:
        raise ValueError(f"{source} is too large ({size} bytes; at most {MAX_FILE_BYTES})")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ValueError(f"{source} is not UTF-8 text: {err.reason} at byte {err.start}") from None


class _Refused(ValueError):
    """Raised by the JSON parser's hooks; :func:`parse_json` names the file."""


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    obj: dict[str, Any] = {}
    for key, value in pairs:
        if key in obj:
            raise _Refused(f"repeats the key {key!r} in one object")
        obj[key] = value
    return obj


def _integer(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > MAX_INT_DIGITS:
        raise _Refused(
            f"has an integer of {digits} digits ({text[:12]}...); at most {MAX_INT_DIGITS} "
            "are allowed"
        )
    return int(text)


def _finite(text: str) -> float:
    value = float(text)
    if value in (float("inf"), float("-inf")):
        shown = text if len(text) <= 24 else text[:24] + "..."
        raise _Refused(f"has the number {shown}, which is too large for a float")
    return value


def _constant(name: str) -> Any:
    raise _Refused(f"has {name}, which is not a JSON number")


_JSON_TOKENS = re.compile(r'\\.|["\[\]{}]', re.DOTALL)


def _check_depth(text: str, source: str) -> None:
    """Refuse nesting deeper than MAX_JSON_DEPTH, in one pass and before parsing."""
    depth, in_string = 0, False
    for match in _JSON_TOKENS.finditer(text):
        token = match.group()
        if token == '"':
            in_string = not in_string
        elif in_string or token[0] == "\\":
            continue
        elif token in "[{":
            depth += 1
            if depth > MAX_JSON_DEPTH:
                line = text.count("\n", 0, match.start()) + 1
                raise ValueError(
                    f"{source} nests arrays or objects deeper than {MAX_JSON_DEPTH} levels "
                    f"(line {line})"
                )
        else:
            depth -= 1


def parse_json(text: str, source: str) -> Any:
    """Parse JSON text strictly (see the module docstring); errors start with ``source``."""
    _check_depth(text, source)
    try:
        return json.loads(
            text,
            object_pairs_hook=_unique_keys,
            parse_int=_integer,
            parse_float=_finite,
            parse_constant=_constant,
        )
    except _Refused as err:
        raise ValueError(f"{source} {err}") from None
    except json.JSONDecodeError as err:
        raise ValueError(
            f"{source} is not valid JSON: {err.msg} at line {err.lineno}, column {err.colno}"
        ) from None


def read_json(path: str | os.PathLike, what: str, *, schema: str | None = None) -> Any:
    """Read a JSON file strictly (see the module docstring).

    Args:
        path: the file.
        what: what the file is, for messages (``"policy"`` names it ``policy file 'PATH'``).
        schema: the name of a schema in ``caresser_gym/data`` (``"policy"`` is
            ``policy.schema.json``) to validate the document against, or None.

    Raises:
        ValueError: in one line that names the file (and the field, for a schema violation).
    """
    source = f"{what} file {str(path)!r}"
    data = parse_json(read_text(path, source), source)
    if schema is not None:
        check_schema(data, schema, source)
    return data


@functools.cache
def _validator(name: str):
    import jsonschema

    base = jsonschema.Draft202012Validator
    schema = json.loads(schema_path(name).read_text(encoding="utf-8"))
    base.check_schema(schema)
    # JSON Schema counts 1.0 as an integer; a count written as a float is refused here.
    strict = base.TYPE_CHECKER.redefine(
        "integer", lambda _, value: isinstance(value, int) and not isinstance(value, bool)
    )
    return jsonschema.validators.extend(base, type_checker=strict)(schema)


def schema_path(name: str) -> Path:
    """The file of a shipped schema (``caresser_gym/data/<name>.schema.json``)."""
    return Path(str(resources.files("caresser_gym") / "data" / f"{name}.schema.json"))


def check_schema(data: Any, schema: str, source: str) -> None:
    """Validate a JSON document against a shipped schema.

    Args:
        data: the parsed document.
        schema: the schema's name (``caresser_gym/data/<schema>.schema.json``).
        source: how messages name the document.

    Raises:
        ValueError: ``"<source>: <field path>: <what is wrong>"``, for the most relevant of
            the violations (``jsonschema``'s ``best_match``), in one line.
    """
    import jsonschema

    validator = _validator(schema)
    expected = validator.schema.get("properties", {}).get("format", {}).get("const")
    if expected is not None and isinstance(data, dict) and data.get("format") != expected:
        # Said first: a file of another kind fails everything else too.
        raise ValueError(
            f"{source}: format must be {expected!r}, got {shorten(repr(data.get('format')))}"
        )
    error = jsonschema.exceptions.best_match(validator.iter_errors(data))
    if error is None:
        return
    where = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in error.absolute_path)
    message = shorten(" ".join(error.message.split()))
    raise ValueError(f"{source}: {where.lstrip('.') + ': ' if where else ''}{message}")


def shorten(text: str, limit: int = 200) -> str:
    """``text`` cut to ``limit`` characters (with "..."), so that a message quoting a hostile
    file's content stays one readable line."""
    return text if len(text) <= limit else text[:limit] + "..."


def read_csv_strings(path: str | os.PathLike, source: str) -> pd.DataFrame:
    """The cells of a CSV file as strings, under a header of distinct column names.

    Args:
        path: the file.
        source: how messages name it, e.g. ``"session log 'a.csv'"``.

    Returns:
        One column per header name, one row per line after the header, every cell a ``str``
        exactly as written (no stripping, no type guessing).

    Raises:
        ValueError: the file cannot be read (see :func:`read_text`), is empty, has NUL bytes,
            a repeated or empty column name, a blank line or a row whose number of fields
            differs from the header's.
    """
    text = read_text(path, source).removeprefix("\ufeff")
    bad = f"{source} is not a readable CSV file"
    if "\x00" in text:
        raise ValueError(f"{bad}: it holds NUL bytes")
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    try:
        header = next(reader, None)
        if header is None:
            raise ValueError(f"{bad}: it is empty (no header line)")
        for i, name in enumerate(header):
            if not name:
                raise ValueError(f"{bad}: column {i + 1} of the header has no name")
            if name in header[:i]:
                raise ValueError(
                    f"{bad}: the header has the column {name!r} twice (columns "
                    f"{header.index(name) + 1} and {i + 1})"
                )
        rows, blank = [], None
        for row in reader:
            if not row:
                blank = blank or reader.line_num
                continue
            if blank is not None:
                raise ValueError(f"{bad}: line {blank} is blank")
            if len(row) != len(header):
                raise ValueError(
                    f"{bad}: line {reader.line_num} has {len(row)} fields, the header {len(header)}"
                )
            rows.append(row)
    except csv.Error as err:
        raise ValueError(f"{bad}: {err} (line {reader.line_num})") from None
    return pd.DataFrame(rows, columns=header, dtype=object)


# --- output paths ----------------------------------------------------------------------------


def check_output_file(path: str | os.PathLike, name: str) -> Path:
    """Refuse an output file that cannot be written, before any work is done.

    Args:
        path: where the file will go.
        name: how messages call the path (the CLI passes its flag, ``"--out"``).

    Raises:
        ValueError: the path is empty, is a directory, or its folder cannot be created or
            written.
    """
    if os.fspath(path) == "":
        raise ValueError(f"{name} must name a file, got ''")
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{name} {str(path)!r} is a directory, not a file")
    _check_creatable(path.parent, name, path)
    return path


def check_output_dir(path: str | os.PathLike, name: str) -> Path:
    """Refuse an output directory that cannot be created or written, before any work is done.

    Raises:
        ValueError: the path is empty, is an existing file, or it (or the folder it would be
            created in) cannot be written.
    """
    if os.fspath(path) == "":
        raise ValueError(f"{name} must name a directory, got ''")
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{name} {str(path)!r} is a file, not a directory")
    _check_creatable(path, name, path)
    return path


def _check_creatable(folder: Path, name: str, target: Path) -> None:
    """The nearest existing ancestor of ``folder`` must be a directory we can write in."""
    existing = folder if str(folder) else Path(".")
    while not existing.exists():
        if existing.parent == existing:
            break
        existing = existing.parent
    if existing.exists() and not existing.is_dir():
        raise ValueError(
            f"{name} {str(target)!r} cannot be created: {str(existing)!r} is a file, not a directory"
        )
    try:  # a real write: permissions alone miss read-only file systems (and root)
        fd, probe = tempfile.mkstemp(prefix=".caresser-probe.", suffix=".tmp", dir=existing)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise ValueError(
            f"{name} {str(target)!r} cannot be written: {str(existing)!r}: {err.strerror or err}"
        ) from None


# --- tables ----------------------------------------------------------------------------------


def markdown_table(frame: Any, float_format: str = "{:.2f}") -> str:
    """A table as GitHub Markdown: a header row, a rule, then one line per row.

    Args:
        frame: a :class:`pandas.DataFrame` (its columns are the header).
        float_format: how float cells are written; other cells are written with ``str``.

    Returns:
        The table, one line each, ending in a newline; a ``|`` inside a cell is escaped.

    Example:
        >>> import pandas as pd
        >>> print(markdown_table(pd.DataFrame({"measure": ["a|b"], "value": [0.5]})), end="")
        | measure | value |
        |---|---|
        | a\\|b | 0.50 |
    """

    def cell(value: Any) -> str:
        text = float_format.format(value) if isinstance(value, float) else str(value)
        return text.replace("|", "\\|")

    lines = ["| " + " | ".join(map(cell, frame.columns)) + " |", "|" + "---|" * len(frame.columns)]
    lines += [
        "| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(index=False)
    ]
    return "\n".join(lines) + "\n"
