"""The run directory's lock (caresser_gym.app.lock): exclusive, refuses with the owner's pid,
takes over the stale lock of a dead process."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from caresser_gym.app import lock

HOLD = """
import sys, time
from caresser_gym.app import lock
with lock.acquire(sys.argv[1], command="holder"):
    print("locked", flush=True)
    time.sleep(60)
"""


def test_a_lock_is_exclusive_and_removed_on_release(tmp_path):
    with lock.acquire(tmp_path / "run") as held:
        assert held.pid == os.getpid() and held.stale_pid is None
        owner = json.loads((tmp_path / "run" / ".lock").read_text())
        assert owner["pid"] == os.getpid()
        with pytest.raises(lock.LockHeld, match=rf"is locked by process {os.getpid()}"):
            lock.lock(tmp_path / "run")
    assert not (tmp_path / "run" / ".lock").exists()
    with lock.acquire(tmp_path / "run"):  # free again
        pass


def test_another_live_process_holding_the_lock_is_named_in_the_refusal(tmp_path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(tmp_path)], stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(
            lock.LockHeld, match=rf"locked by process {holder.pid} \(holder\) since"
        ):
            lock.lock(tmp_path)
        assert lock.read_owner(tmp_path)["pid"] == holder.pid
    finally:
        holder.kill()
        holder.wait()
    # Killed with SIGKILL, the holder left its lock file behind: a stale lock, taken over.
    assert (tmp_path / ".lock").exists()
    with lock.acquire(tmp_path) as held:
        assert held.stale_pid == holder.pid
        assert lock.read_owner(tmp_path)["pid"] == os.getpid()


def test_a_lock_file_of_a_dead_process_is_stale(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / ".lock").write_text(json.dumps({"pid": dead.pid, "command": "caresser app"}))
    with lock.acquire(tmp_path) as held:
        assert held.stale_pid == dead.pid


def test_a_garbled_lock_file_without_a_holder_is_taken_over(tmp_path):
    (tmp_path / ".lock").write_text("{not json")
    with lock.acquire(tmp_path) as held:
        assert held.stale_pid is None
