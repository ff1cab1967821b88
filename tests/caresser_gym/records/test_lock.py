"""Tests of caresser_gym.records._lock: one holder at a time, the holder named, a killed
holder's lock taken over, the lock file gone with its holder."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap

import pytest

from caresser_gym.records._lock import LOCK_NAME, LockHeld, acquire

HOLD = textwrap.dedent(
    """
    import sys, time
    from caresser_gym.records._lock import acquire
    with acquire(sys.argv[1]):
        print("held", flush=True)
        time.sleep(600)
    """
)


def holder(directory) -> subprocess.Popen:
    process = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(directory)],
        stdout=subprocess.PIPE,
        text=True,
        env=os.environ | {"PYTHONPATH": os.pathsep.join(sys.path)},
    )
    assert process.stdout.readline().strip() == "held"
    return process


def test_the_lock_records_its_holder_and_goes_with_it(tmp_path):
    with acquire(tmp_path / "run") as path:
        assert path == tmp_path / "run" / LOCK_NAME
        owner = json.loads(path.read_text())
        assert owner["pid"] == os.getpid() and {"host", "since", "command"} <= set(owner)
    assert list((tmp_path / "run").iterdir()) == []


def test_a_second_holder_is_refused_naming_the_first(tmp_path):
    process = holder(tmp_path)
    try:
        with pytest.raises(LockHeld, match=rf"is locked by process {process.pid} \(.*\) since "):
            with acquire(tmp_path):
                pass
    finally:
        process.kill()
        process.wait()


def test_the_lock_of_a_killed_holder_is_stale_and_taken_over(tmp_path):
    process = holder(tmp_path)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert (tmp_path / LOCK_NAME).is_file()  # the file stays behind a kill -9 ...
    with acquire(tmp_path) as path:  # ... but the kernel released its flock
        assert json.loads(path.read_text())["pid"] == os.getpid()
    assert not (tmp_path / LOCK_NAME).exists()


def test_within_one_process_a_second_acquire_is_refused_too(tmp_path):
    with acquire(tmp_path), pytest.raises(LockHeld, match=f"process {os.getpid()}"):
        with acquire(tmp_path):
            pass
