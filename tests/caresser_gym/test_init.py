"""Tests of the caresser_gym package: its lazy public names, its version and its registration."""

from __future__ import annotations

import importlib.metadata
import subprocess
import sys
from pathlib import Path

import pytest

import caresser_gym

ROOT = Path(caresser_gym.__file__).resolve().parent.parent


@pytest.mark.parametrize("name", sorted(caresser_gym.__all__))
def test_every_public_name_resolves_and_is_documented(name):
    value = getattr(caresser_gym, name)
    assert value is not None
    if callable(value):
        assert value.__doc__, name


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="module 'caresser_gym' has no attribute 'nothing'"):
        _ = caresser_gym.nothing


def test_the_version_is_the_installed_packages():
    assert caresser_gym.__version__ == importlib.metadata.version("caresser-gym")


def test_importing_the_package_loads_neither_jax_nor_pgmpy_nor_matplotlib():
    code = (
        "import sys, caresser_gym; "
        "print(sorted(m for m in ('jax', 'pgmpy', 'matplotlib') if m in sys.modules))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert done.stdout.strip() == "[]"
