"""Shared fixtures of the sweep tests: spec files, the CLI in a subprocess, the ``ray`` marker.

``@pytest.mark.ray`` marks a test of the Ray engine: it skips, saying why, only where Ray is
not installed (CI installs it with the test extra and runs these on a local Ray of 2 CPUs).
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]
RAY_MISSING = 'Ray is not installed (pip install "caresser-gym[distributed]")'


def pytest_configure(config):
    config.addinivalue_line("markers", "ray: a test of the Ray engine (skips without Ray)")


def pytest_collection_modifyitems(config, items):
    if importlib.util.find_spec("ray") is not None:
        return
    for item in items:
        if "ray" in item.keywords:
            item.add_marker(pytest.mark.skip(reason=RAY_MISSING))


@pytest.fixture
def write_spec(tmp_path):
    """Write TOML text (dedented) to a spec file in tmp_path; returns its path."""

    def write(text: str, name: str = "spec.toml") -> Path:
        path = tmp_path / name
        path.write_text(textwrap.dedent(text), encoding="utf-8")
        return path

    return write


class Cli:
    """``caresser ...`` in a subprocess that imports this checkout."""

    @staticmethod
    def command(*args) -> list[str]:
        return [sys.executable, "-m", "caresser_gym.cli", *map(str, args)]

    @staticmethod
    def env() -> dict[str, str]:
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
        return env

    def popen(self, *args, **kwargs) -> subprocess.Popen:
        return subprocess.Popen(self.command(*args), env=self.env(), **kwargs)

    def run(self, *args, timeout: float = 600) -> subprocess.CompletedProcess:
        return subprocess.run(
            self.command(*args),
            env=self.env(),
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )


@pytest.fixture(scope="session")
def cli() -> Cli:
    return Cli()
