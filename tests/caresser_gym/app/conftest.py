"""Fixtures of the session app's tests (helpers in tests/caresser_gym/app_helpers.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from caresser_gym.patients.profile import default_patient_dir


@pytest.fixture(scope="session")
def example_answers() -> dict:
    """The bundled default patient's questionnaire, as the form sends it."""
    return json.loads(Path(default_patient_dir() / "questionnaire.json").read_text())
