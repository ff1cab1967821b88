"""An exclusive lock on a directory, so that one process at a time writes it.

Usage::

    from caresser_gym.records.lock import LockHeld, acquire

    with acquire("runs/patient-001", command="caresser app") as held:
        ...write the directory...
        held.stale                        # the Owner of a dead process whose lock was taken over

    held = acquire(folder)                # or without a with block
    try:
        ...
    finally:
        held.release()

A refused :func:`acquire` raises :class:`LockHeld`, whose message is one line naming the
holder, e.g. ``directory 'runs/x' is locked by process 1234 (caresser app) since 2026-12-15
13:59:53; wait for it to finish or stop it, or use another directory``.

How it works: the lock is the file ``<directory>/.lock``, locked with the kernel's ``flock``
and holding its owner (pid, host, start time, command line) as one JSON line, so that a
refusal can say who holds it. The kernel releases a ``flock`` when its process dies, however
it dies (``kill -9`` included), so a lock file left by a dead process is stale by construction:
the next :func:`acquire` takes it over and reports the dead owner as :attr:`DirectoryLock.
stale`; nobody ever deletes a lock file by hand. :meth:`DirectoryLock.release` removes the
file while still holding the lock, and :func:`acquire` re-checks after locking that it locked
the file that is at the path (not one just removed), so release and acquire never race.

Limits: POSIX only (``fcntl.flock``; elsewhere :func:`acquire` raises ``RuntimeError``). On
network file systems the lock is as good as the system's ``flock`` emulation there. The lock is
per open file, so a second :func:`acquire` of the same directory in the same process is refused
like any other.

The module uses the standard library only, so any command can take a lock before importing
anything heavy.
"""

from __future__ import annotations

import dataclasses
import json
import os
import socket
import sys
import time
from pathlib import Path
from typing import Any

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None

LOCK_NAME = ".lock"
"""The lock file's name inside the locked directory."""

_COMMAND_CHARS = 200
"""The longest command line a lock file records (the rest is cut, with an ellipsis)."""


@dataclasses.dataclass(frozen=True)
class Owner:
    """A lock's owner, as its lock file records it (a field is None where the file lacks it).

    Attributes:
        pid: the owner's process id.
        host: the machine it runs on.
        since: when it took the lock (local time, ``YYYY-MM-DD HH:MM:SS``).
        command: what it is (e.g. ``caresser app``), or its command line.
    """

    pid: int | None = None
    host: str | None = None
    since: str | None = None
    command: str | None = None

    def describe(self) -> str:
        """``process 1234 (caresser app) since 2026-12-15 13:59:53``; the host is named when it
        is another machine."""
        text = "another process" if self.pid is None else f"process {self.pid}"
        if self.host and self.host != socket.gethostname():
            text += f" on {self.host}"
        if self.command:
            text += f" ({' '.join(self.command.split())})"  # one line, whatever argv held
        if self.since:
            text += f" since {self.since}"
        return text

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_text(cls, text: str) -> Owner | None:
        """The owner recorded in a lock file's text; None for an empty or unreadable file."""
        try:
            data = json.loads(text)
        except ValueError:
            return None
        if not isinstance(data, dict):
            return None
        pid = data.get("pid")
        fields = {k: data.get(k) for k in ("host", "since", "command")}
        return cls(
            pid=pid if isinstance(pid, int) and not isinstance(pid, bool) else None,
            **{k: v if isinstance(v, str) else None for k, v in fields.items()},
        )


class LockHeld(RuntimeError):
    """The directory is locked by another live process (the message names it, in one line).

    Attributes:
        directory: the locked directory.
        owner: the holder as its lock file records it (None if the file could not be read,
            e.g. the holder had locked it but not yet written it).
    """

    def __init__(self, directory: Path, owner: Owner | None) -> None:
        self.directory = directory
        self.owner = owner
        who = (owner or Owner()).describe()
        super().__init__(
            f"directory {str(directory)!r} is locked by {who}; wait for it to finish or stop "
            "it, or use another directory"
        )


class DirectoryLock:
    """A held lock on a directory (what :func:`acquire` returns); a context manager that
    releases it on exit.

    Attributes:
        directory: the locked directory.
        path: the lock file, ``directory / LOCK_NAME``.
        owner: this process, as written in the lock file.
        stale: the owner recorded by a dead process whose leftover lock file was taken over,
            else None.
    """

    def __init__(self, directory: Path, owner: Owner, stale: Owner | None, fd: int) -> None:
        self.directory = directory
        self.path = directory / LOCK_NAME
        self.owner = owner
        self.stale = stale
        self._fd = fd

    @property
    def held(self) -> bool:
        """Whether this process still holds the lock (False after :meth:`release`)."""
        return self._fd >= 0

    def release(self) -> None:
        """Remove the lock file and unlock; calling it again does nothing."""
        if self._fd < 0:
            return
        # Unlink while still holding the flock: a process that opened this file meanwhile
        # finds after locking it that the path no longer names it, and starts over.
        if _is_at_path(self._fd, self.path):
            try:
                self.path.unlink()
            except FileNotFoundError:  # pragma: no cover - removed by hand
                pass
        os.close(self._fd)
        self._fd = -1

    def __enter__(self) -> DirectoryLock:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.release()

    def __repr__(self) -> str:
        state = "held" if self.held else "released"
        return f"DirectoryLock({str(self.directory)!r}, {state}, pid={self.owner.pid})"


def acquire(directory: str | os.PathLike, *, command: str | None = None) -> DirectoryLock:
    """Lock ``directory`` for this process, without waiting.

    Args:
        directory: the directory to lock; created (with its parents) if missing.
        command: how a refused process is told what holds the lock (default: this process's
            command line, e.g. ``caresser sweep spec.toml --out runs/x``).

    Returns:
        The held :class:`DirectoryLock` (use it in a ``with`` block, or call its
        :meth:`~DirectoryLock.release`).

    Raises:
        LockHeld: another live process holds the lock.
        OSError: the directory cannot be created, or the lock file cannot be written.
        RuntimeError: the platform has no ``fcntl.flock``.
    """
    if fcntl is None:  # pragma: no cover - Windows
        raise RuntimeError("directory locks need POSIX fcntl.flock, which this platform lacks")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / LOCK_NAME
    owner = Owner(
        pid=os.getpid(),
        host=socket.gethostname(),
        since=time.strftime("%Y-%m-%d %H:%M:%S"),
        command=_command_line() if command is None else command,
    )
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise LockHeld(directory, read_owner(directory)) from None
        except BaseException:
            os.close(fd)
            raise
        if _is_at_path(fd, path):
            break
        os.close(fd)  # its holder released and removed it between our open and our flock
    try:
        stale = Owner.from_text(_read_fd(fd))
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(owner.to_dict()) + "\n").encode(), 0)
        os.fsync(fd)
    except BaseException:
        os.close(fd)
        raise
    return DirectoryLock(directory, owner, stale, fd)


def read_owner(directory: str | os.PathLike) -> Owner | None:
    """What the lock file of ``directory`` records about its owner (None: no readable file).

    The record may be stale (its process dead); only :func:`acquire` tells for sure.
    """
    try:
        text = (Path(directory) / LOCK_NAME).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None
    return Owner.from_text(text)


def _command_line() -> str:
    args = [Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "python", *sys.argv[1:]]
    text = " ".join(args)
    return text if len(text) <= _COMMAND_CHARS else text[: _COMMAND_CHARS - 3] + "..."


def _is_at_path(fd: int, path: Path) -> bool:
    """Whether ``path`` still names the file open as ``fd``."""
    try:
        return os.path.samestat(os.fstat(fd), os.stat(path))
    except FileNotFoundError:
        return False


def _read_fd(fd: int) -> str:
    try:
        return os.pread(fd, 4096, 0).decode("utf-8")
    except UnicodeDecodeError:
        return ""


__all__ = ["LOCK_NAME", "DirectoryLock", "LockHeld", "Owner", "acquire", "read_owner"]
