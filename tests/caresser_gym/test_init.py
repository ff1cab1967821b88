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


def test_data_path_finds_the_bundled_files_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = caresser_gym.data_path("default_patient", "questionnaire.json")
    assert path.is_absolute() and path.is_file()
    assert caresser_gym.Questionnaire.load(path).patient
    assert caresser_gym.data_path("default_patient") == path.parent


def test_data_path_names_a_missing_file():
    with pytest.raises(FileNotFoundError, match=r"no bundled data 'default_patient/nothing\.csv'"):
        caresser_gym.data_path("default_patient", "nothing.csv")
