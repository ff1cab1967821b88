"""Every example runs end to end, from a directory other than the checkout, and prints what
it describes. They run at their small budgets (``CARESSER_EXAMPLE_BUDGET=small``), as CI runs
them; quickstart has none.

Quickstart and irl_vs_rl run as a user runs them, ``python examples/<name>`` in a new process
(irl_vs_rl's cells run in spawned workers, which import the script: its ``__main__`` guard is
part of what runs). The others run as ``__main__`` in this process (:func:`runpy.run_path`,
with their arguments, environment variable and working directory): the same script, top to
bottom, in a fresh namespace, without paying a new interpreter's imports (torch through pgmpy,
JAX) for each.
"""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import pytest
from processes import ROOT, checkout_env, run_python


def run_example(name: str, cwd: Path, *args: str) -> str:
    """Run ``examples/<name> args...`` in ``cwd`` with this checkout first on the path; its
    stdout."""
    env = checkout_env(CARESSER_EXAMPLE_BUDGET="small")
    return run_python([str(ROOT / "examples" / name), *args], env, cwd=cwd, timeout=600)


@pytest.fixture
def run_here(monkeypatch, capsys):
    """``run_here(name, cwd, *args)``: run ``examples/<name>`` as ``__main__`` in this process,
    in ``cwd``, as ``python examples/<name> args...`` would with the small budget; its stdout."""

    def run(name: str, cwd: Path, *args: str) -> str:
        path = ROOT / "examples" / name
        monkeypatch.chdir(cwd)
        monkeypatch.setenv("CARESSER_EXAMPLE_BUDGET", "small")
        monkeypatch.setattr(sys, "argv", [str(path), *args])
        capsys.readouterr()  # only the example's output
        runpy.run_path(str(path), run_name="__main__")
        return capsys.readouterr().out

    return run


def test_quickstart_plays_an_exercise_and_plans_on_the_exact_model(tmp_path):
    out = run_example("quickstart.py", tmp_path)
    assert "return of the escalating policy" in out
    assert "optimal expected return from the start" in out and "S=61, A=7, H=20" in out
    assert "vector env: CaresserVectorEnv" in out


@pytest.mark.slow
def test_learn_patient_policy_runs_the_offline_phase_and_one_update(tmp_path, run_here):
    out = run_here("learn_patient_policy.py", tmp_path)
    assert "6 therapist sessions" in out and "MCE-IRL: converged=True" in out
    assert "action match with the therapist's preference" in out
    assert "tracker mode" in out
    assert (tmp_path / "policy.json").is_file()


@pytest.mark.slow
def test_personalisation_compares_variants_on_the_same_virtual_people(tmp_path, run_here):
    out = run_here(
        "personalisation.py",
        tmp_path,
        "--replications",
        "1",
        "--mci",
        "1",
        "--mild-dementia",
        "0",
        "--sessions",
        "2",
        "--variants",
        "frozen,hybrid",
        "--csv",
        str(tmp_path / "rows.csv"),
    )
    assert "1 replications x 1 + 0 patients, world paper" in out
    assert "| agreement S2 |" in out and "hybrid" in out
    assert (tmp_path / "rows.csv").is_file()


@pytest.mark.slow
def test_cohort_study_runs_the_study_and_writes_the_figures(tmp_path, run_here):
    out = run_here("cohort_study.py", tmp_path)
    assert "| measure |" in out
    figures = sorted(p.name for p in (tmp_path / "runs" / "cohort-example" / "plots").iterdir())
    assert "fig8_ratings.png" in figures and len(figures) == out.count("wrote ")


@pytest.mark.slow
def test_irl_vs_rl_prints_the_comparison_and_writes_the_results(tmp_path):
    out = run_example("irl_vs_rl.py", tmp_path)
    assert "MCE-IRL" in out and "Q-learning" in out and "explored-model" in out
    assert "| 1,000 |" in out  # the small budget of environment steps
    assert (tmp_path / "runs" / "irl_vs_rl_small" / "results.csv").is_file()


def test_custom_learner_evaluates_a_learner_defined_outside_the_package(tmp_path, run_here):
    out = run_here("custom_learner.py", tmp_path)
    assert "count_soft_q      env-steps     300" in out
    assert "count_soft_q demonstrations      10" in out
