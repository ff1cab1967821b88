"""Tests of caresser_gym.records.lock: one process at a time, the holder named in one line, the
lock of a dead process taken over, release and acquire never racing."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from caresser_gym.records import lock
from caresser_gym.records.lock import LOCK_NAME, LockHeld, Owner, acquire, read_owner

ENV = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))

HOLD = """
import sys, time
from caresser_gym.records.lock import acquire
with acquire(sys.argv[1], command="holder"):
    print("locked", flush=True)
    time.sleep(60)
"""

# Each contender takes the lock again and again; inside, it creates a marker file that must not
# exist (O_EXCL), so that two holders at once fail loudly, and removes it before releasing.
CONTEND = """
import os, sys
from caresser_gym.records.lock import LockHeld, acquire
folder, rounds = sys.argv[1], int(sys.argv[2])
marker = os.path.join(folder, "inside")
done = 0
while done < rounds:
    try:
        held = acquire(folder)
    except LockHeld:
        continue
    with held:
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)  # raises if two are inside
        os.close(fd)
        os.unlink(marker)
    done += 1
print("ok", flush=True)
"""


def hold(folder) -> subprocess.Popen:
    """Another process holding the lock of ``folder`` (until it is killed)."""
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(folder)], stdout=subprocess.PIPE, text=True, env=ENV
    )
    assert holder.stdout.readline().strip() == "locked"
    return holder


def stop(process: subprocess.Popen) -> None:
    process.kill()
    process.wait()
    process.stdout.close()


def test_a_lock_is_exclusive_written_with_its_owner_and_removed_on_release(tmp_path):
    folder = tmp_path / "new" / "run"  # created with its parents
    with acquire(folder, command="caresser test") as held:
        assert held.held and held.stale is None and held.path == folder / LOCK_NAME
        assert held.owner.pid == os.getpid() and held.owner.host == socket.gethostname()
        recorded = json.loads(held.path.read_text())
        assert recorded == held.owner.to_dict() and recorded["command"] == "caresser test"
        assert read_owner(folder) == held.owner
        # The lock is per open file: this process is refused a second one like anyone else.
        with pytest.raises(
            LockHeld,
            match=rf"^directory '{folder}' is locked by process {os.getpid()} \(caresser test\) "
            r"since \d{4}-\d\d-\d\d \d\d:\d\d:\d\d; wait for it to finish or stop it, or use "
            r"another directory$",
        ) as refused:
            acquire(folder)
        assert refused.value.owner == held.owner and refused.value.directory == folder
    assert not held.held
    assert not (folder / LOCK_NAME).exists() and read_owner(folder) is None
    held.release()  # again: nothing happens
    again = acquire(folder)  # free again, and usable without a with block
    assert again.held
    again.release()
    assert not (folder / LOCK_NAME).exists()


def test_another_live_process_is_named_and_its_lock_is_taken_over_once_it_is_killed(tmp_path):
    holder = hold(tmp_path)
    try:
        with pytest.raises(LockHeld, match=rf"locked by process {holder.pid} \(holder\) since"):
            acquire(tmp_path)
        assert read_owner(tmp_path).pid == holder.pid
    finally:
        stop(holder)
    # Killed by SIGKILL, the holder left its lock file behind; the kernel freed its lock.
    assert (tmp_path / LOCK_NAME).exists()
    with acquire(tmp_path) as held:
        assert held.stale is not None
        assert (held.stale.pid, held.stale.command) == (holder.pid, "holder")
        assert read_owner(tmp_path).pid == os.getpid()


def test_a_holder_on_another_host_or_of_unknown_identity_is_described_as_such(tmp_path):
    script = (
        "import fcntl, os, sys, time\n"
        "fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)\n"
        "fcntl.flock(fd, fcntl.LOCK_EX)\n"
        "os.write(fd, sys.argv[2].encode())\n"
        "print('locked', flush=True)\n"
        "time.sleep(60)\n"
    )
    record = json.dumps({"pid": 77, "host": "elsewhere", "since": "then", "command": "a\nb"})
    for case, text, who in [
        ("elsewhere", record, r"process 77 on elsewhere \(a b\) since then;"),  # one line
        ("unwritten", "", r"locked by another process;"),  # locked, its owner not yet written
    ]:
        (tmp_path / case).mkdir()
        holder = subprocess.Popen(
            [sys.executable, "-c", script, str(tmp_path / case / LOCK_NAME), text],
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            assert holder.stdout.readline().strip() == "locked"
            with pytest.raises(LockHeld, match=who) as refused:
                acquire(tmp_path / case)
            assert "\n" not in str(refused.value)
        finally:
            stop(holder)


def test_the_lock_file_of_a_dead_process_is_stale_and_a_garbled_one_has_no_owner(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / LOCK_NAME).write_text(json.dumps({"pid": dead.pid, "command": "caresser app"}))
    with acquire(tmp_path) as held:
        assert held.stale == Owner(pid=dead.pid, command="caresser app")
    for garbled in ["{not json", "[1, 2]", json.dumps({"pid": True, "host": 3})]:
        (tmp_path / LOCK_NAME).write_text(garbled)
        assert read_owner(tmp_path) in (None, Owner())
        with acquire(tmp_path) as held:
            assert held.stale in (None, Owner())


def test_the_default_command_is_this_process_command_line(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["/usr/local/bin/caresser", "sweep", "spec.toml"])
    with acquire(tmp_path) as held:
        assert held.owner.command == "caresser sweep spec.toml"
    monkeypatch.setattr(sys, "argv", ["/usr/local/bin/caresser", "x" * 500])
    with acquire(tmp_path) as held:
        assert len(held.owner.command) == 200 and held.owner.command.endswith("...")


def test_a_file_where_the_directory_should_be_is_an_os_error(tmp_path):
    (tmp_path / "run").write_text("not a directory")
    with pytest.raises(FileExistsError, match="run"):
        acquire(tmp_path / "run")


def test_an_acquire_that_opened_the_file_just_before_its_release_starts_over(tmp_path, monkeypatch):
    first = acquire(tmp_path)
    real_open = os.open

    def open_then_release(path, flags, mode=0o777):
        fd = real_open(path, flags, mode)
        if first.held:  # the holder releases, removing the file, between our open and flock
            first.release()
        return fd

    with monkeypatch.context() as patch:
        patch.setattr(lock.os, "open", open_then_release)
        second = acquire(tmp_path)
    # The second holder locked the file at the path, not the removed one, so it is exclusive.
    assert not first.held and second.held
    assert read_owner(tmp_path) == second.owner
    with pytest.raises(LockHeld, match=rf"process {os.getpid()}"):
        acquire(tmp_path)
    second.release()


@pytest.mark.slow  # three processes, 150 turns each
def test_processes_contending_for_a_lock_never_hold_it_together(tmp_path):
    # Release removes the file while acquire may have it open: the inode check must send the
    # late acquirer back to the new file, or two processes would hold "the" lock at once.
    contenders = [
        subprocess.Popen(
            [sys.executable, "-c", CONTEND, str(tmp_path), "150"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=ENV,
        )
        for _ in range(3)
    ]
    deadline = time.monotonic() + 120
    for process in contenders:
        try:
            out, err = process.communicate(timeout=max(1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            for other in contenders:
                other.send_signal(signal.SIGKILL)
            raise
        assert (process.returncode, out.strip()) == (0, "ok"), err
    assert not (tmp_path / "inside").exists() and not (tmp_path / LOCK_NAME).exists()
