"""The fast examples run end to end and print what they describe.

``examples/cohort_study.py`` and ``examples/irl_vs_rl.py`` take about a minute each and are
not run here; ``caresser cohort`` and :mod:`caresser_gym.baselines` are tested directly.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def run_example(name: str, cwd: Path) -> str:
    """Run ``examples/<name>`` in ``cwd`` with this checkout first on the path; its stdout."""
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    )
    done = subprocess.run(
        [sys.executable, str(ROOT / "examples" / name)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def test_quickstart_plays_an_exercise_and_plans_on_the_exact_model(tmp_path):
    out = run_example("quickstart.py", tmp_path)
    assert "return of the escalating policy" in out
    assert "optimal expected return from the start" in out and "S=61, A=7, H=20" in out
    assert "vector env: CaresserVectorEnv" in out


@pytest.mark.slow
def test_learn_patient_policy_runs_the_offline_phase_and_one_update(tmp_path):
    out = run_example("learn_patient_policy.py", tmp_path)
    assert "6 therapist sessions" in out and "MCE-IRL: converged=True" in out
    assert "action match with the therapist's preference" in out
    assert "tracker mode" in out
    assert (tmp_path / "policy.json").is_file()
