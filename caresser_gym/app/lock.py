"""An exclusive lock on a directory, held by one process at a time.

Usage::

    from caresser_gym.app import lock

    with lock.acquire("runs/default") as held:   # raises lock.LockHeld if another process has it
        ...write the run directory...
        held.stale_pid                            # pid of a dead owner whose lock was taken over

The lock is the file ``<dir>/.lock``, locked with the kernel's ``flock`` (POSIX) and holding the
owner's pid, host, start time and command line as JSON, so that the refusal can say who holds
it. The kernel releases a ``flock`` when its process dies, however it dies (``kill -9``
included), so a lock file left by a dead process is recognised as stale and taken over, never
mistaken for a live lock, and never needs deleting by hand. On release the file is removed.

The module is self-contained (standard library only) so that other commands can share it.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

LOCK_NAME = ".lock"
"""The lock file's name inside the locked directory."""

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None


class LockHeld(RuntimeError):
    """The directory is locked by another live process.

    Attributes:
      path: the lock file.
      owner: what the lock file says about its owner (pid, host, since, command), may be empty.
    """

    def __init__(self, path: Path, owner: dict) -> None:
        self.path = path
        self.owner = owner
        who = f"process {owner.get('pid', '?')}"
        if owner.get("host") and owner.get("host") != socket.gethostname():
            who += f" on {owner['host']}"
        if owner.get("command"):
            who += f" ({owner['command']})"
        since = f" since {owner['since']}" if owner.get("since") else ""
        super().__init__(
            f"directory {str(path.parent)!r} is locked by {who}{since}; stop that process or use "
            "another directory"
        )


@dataclass
class Lock:
    """A held lock (what :func:`acquire` yields).

    Attributes:
      path: the lock file.
      pid: this process's pid, as written in the file.
      stale_pid: the pid of a dead process whose leftover lock file was taken over, else None.
    """

    path: Path
    pid: int
    stale_pid: int | None
    _fd: int

    def release(self) -> None:
        """Remove the lock file and unlock (idempotent)."""
        if self._fd < 0:
            return
        # Unlink while still holding the flock: a waiter that opened the old file re-checks the
        # inode after locking (see _try_lock) and starts over on the new one.
        with contextlib.suppress(FileNotFoundError):
            if _same_file(self._fd, self.path):
                self.path.unlink()
        os.close(self._fd)
        self._fd = -1


def read_owner(directory: str | os.PathLike) -> dict:
    """What the lock file of ``directory`` says about its owner ({} if there is none)."""
    return _read_owner(Path(directory) / LOCK_NAME)


def acquire(directory: str | os.PathLike, *, command: str | None = None):
    """Lock ``directory`` for this process; a context manager yielding the :class:`Lock`.

    Args:
      directory: the directory to lock; created if missing.
      command: what to tell a refused process about the owner (default: this command line).

    Raises:
      LockHeld: another live process holds the lock.
      OSError: the directory cannot be created or written.
      RuntimeError: the platform has no ``fcntl.flock``.
    """
    return _context(lock(directory, command=command))


def lock(directory: str | os.PathLike, *, command: str | None = None) -> Lock:
    """Take the lock without a ``with`` block; call :meth:`Lock.release` when done."""
    if fcntl is None:  # pragma: no cover - Windows
        raise RuntimeError("directory locks need POSIX fcntl.flock, which this platform lacks")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / LOCK_NAME
    owner = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "since": time.strftime("%Y-%m-%d %H:%M:%S"),
        "command": command if command is not None else " ".join(sys.argv),
    }
    for _ in range(100):
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise LockHeld(path, _read_owner(path)) from None
        if not _same_file(fd, path):  # released and removed between our open and our flock
            os.close(fd)
            continue
        previous = _read_fd(fd)
        stale = previous.get("pid") if isinstance(previous.get("pid"), int) else None
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(owner) + "\n").encode(), 0)
        os.fsync(fd)
        return Lock(path, owner["pid"], stale, fd)
    raise RuntimeError(f"could not lock {str(path)!r}: it kept being replaced")  # pragma: no cover


@contextlib.contextmanager
def _context(held: Lock) -> Iterator[Lock]:
    try:
        yield held
    finally:
        held.release()


def _same_file(fd: int, path: Path) -> bool:
    try:
        return os.path.samestat(os.fstat(fd), os.stat(path))
    except FileNotFoundError:
        return False


def _read_fd(fd: int) -> dict:
    try:
        data = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
    except (ValueError, UnicodeDecodeError):
        return {}
    return data if isinstance(data, dict) else {}


def _read_owner(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8") or "{}")
    except (OSError, ValueError, UnicodeDecodeError):
        return {}
    return data if isinstance(data, dict) else {}


__all__ = ["LOCK_NAME", "Lock", "LockHeld", "acquire", "lock", "read_owner"]
