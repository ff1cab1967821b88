"""An exclusive lock on a directory, held by one process at a time (interim).

The project's lock is being promoted to ``caresser_gym.records.lock`` (the session app's,
kernel ``flock`` with the owner's pid); until it lands, run directories use this module, which
has the same interface, so that the switch is the one import in
:mod:`caresser_gym.records.folders`::

    with acquire(directory):      # raises LockHeld, naming the holder, if another process has it
        ...write the directory...

The lock is the file ``<directory>/.lock``, locked with ``flock`` and holding the owner's pid,
host, start time and command line as JSON. The kernel releases a ``flock`` when its process
dies, however it dies (``kill -9`` included), so a lock file left by a killed process is stale
by construction: the next process takes it over. On release the file is removed.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import sys
import time
from collections.abc import Iterator
from pathlib import Path

LOCK_NAME = ".lock"
"""The lock file's name inside the locked directory."""


class LockHeld(RuntimeError):
    """The directory is locked by another live process (the message names it)."""

    def __init__(self, path: Path, owner: dict) -> None:
        self.path, self.owner = path, owner
        who = f"process {owner.get('pid', '?')}"
        if owner.get("host") and owner.get("host") != socket.gethostname():
            who += f" on {owner['host']}"
        if owner.get("command"):
            who += f" ({owner['command']})"
        since = f" since {owner['since']}" if owner.get("since") else ""
        super().__init__(
            f"directory {str(path.parent)!r} is locked by {who}{since}; wait for it to finish, "
            "stop it, or use another directory"
        )


@contextlib.contextmanager
def acquire(directory: str | os.PathLike) -> Iterator[Path]:
    """Hold the exclusive lock of ``directory`` (created if missing) for the body.

    Yields:
        The lock file.

    Raises:
        LockHeld: another live process holds the lock.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / LOCK_NAME
    owner = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "since": time.strftime("%Y-%m-%d %H:%M:%S"),
        "command": " ".join(sys.argv),
    }
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise LockHeld(path, _read_owner(path)) from None
        if _same_file(fd, path):
            break
        os.close(fd)  # the holder released and removed it between our open and our flock
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(owner) + "\n").encode(), 0)
        yield path
    finally:
        # Unlink while still holding the flock: a waiter that opened the old file sees that it
        # is no longer the path's file (above) and starts again on a new one.
        with contextlib.suppress(FileNotFoundError):
            if _same_file(fd, path):
                path.unlink()
        os.close(fd)


def _same_file(fd: int, path: Path) -> bool:
    try:
        return os.path.samestat(os.fstat(fd), os.stat(path))
    except FileNotFoundError:
        return False


def _read_owner(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8") or "{}")
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


__all__ = ["LOCK_NAME", "LockHeld", "acquire"]
