"""Running this checkout's code in a new Python process, as a user's shell would (shared by
the tests of the examples, the README snippets and the JAX cache)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def checkout_env(base: dict[str, str] | None = None, **variables: str) -> dict[str, str]:
    """``base`` (default: this process's environment) with this checkout first on the path,
    plus ``variables``."""
    env = dict(os.environ if base is None else base)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    return env | variables


def run_python(
    args: list[str], env: dict[str, str], cwd: Path | None = None, timeout: float = 300
) -> str:
    """Run ``python ARGS`` to completion, assert it succeeded (showing the end of its stderr);
    its stdout."""
    done = subprocess.run(
        [sys.executable, *args], env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout
    )
    assert done.returncode == 0, done.stderr[-4000:]
    return done.stdout
