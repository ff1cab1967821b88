"""Files: atomic writes, JSON reading, and Markdown tables.

Every artefact is written to a temporary file and renamed into place, so a crash or a failed
validation half-way through a write never leaves a truncated network, log or policy behind:
readers see either the old file or the new one.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any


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
    the same bytes.
    """
    return write_text_atomic(path, json.dumps(obj, indent=2) + "\n")


def read_json(path: str | os.PathLike, what: str) -> Any:
    """Read a JSON file, turning I/O and syntax problems into a ValueError naming ``what``."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ValueError(f"cannot read {what} file {str(path)!r}: {err.strerror}") from None
    except UnicodeDecodeError as err:
        raise ValueError(f"{what} file {str(path)!r} is not UTF-8 text: {err.reason}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(
            f"{what} file {str(path)!r} is not valid JSON: {err.msg} at line {err.lineno}, "
            f"column {err.colno}"
        ) from None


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
