"""Tests of caresser_gym.loop.plots: every figure is a PNG, the same data give the same bytes."""

from __future__ import annotations

import pandas as pd
import pytest
from references import hand_results

from caresser_gym.loop.plots import plot_cohort, plot_run

PNG = b"\x89PNG\r\n\x1a\n"


def run_summary() -> pd.DataFrame:
    therapist = [
        {"phase": "therapist", "session": k, "attempts": 9 + k % 3, "mean_level": 2.0}
        for k in range(1, 7)
    ]
    robot = [
        {
            "phase": "robot",
            "session": 6 + k,
            "attempts": 10 - k,
            "mean_level": 1.5,
            "rating": 4.0 + k / 10,
            "goal_mean_attempts": 9.5,
            "model_distance_to_truth": 0.3 - k / 100,
        }
        for k in (1, 2)
    ]
    return pd.DataFrame(therapist + robot)


def test_plot_run_writes_a_png_and_the_same_summary_gives_the_same_bytes(tmp_path):
    first = plot_run(run_summary(), tmp_path / "a" / "run.png")
    again = plot_run(run_summary(), tmp_path / "b" / "run.png")
    assert first.read_bytes()[:8] == PNG
    assert first.read_bytes() == again.read_bytes()


def test_plot_run_shows_an_in_situ_run_by_the_model_change_of_each_update(tmp_path):
    summary = run_summary().drop(columns="model_distance_to_truth")
    summary.loc[summary["phase"] == "robot", "model_change"] = [0.05, 0.02]
    summary.loc[summary["session"] == 8, "rating"] = float("nan")  # no rating given
    path = plot_run(summary, tmp_path / "run.png", model="model_change")
    assert path.read_bytes()[:8] == PNG
    truth = plot_run(run_summary(), tmp_path / "truth.png")
    assert path.read_bytes() != truth.read_bytes()
    with pytest.raises(ValueError, match=r"model must be one of .*, got 'rating'"):
        plot_run(summary, tmp_path / "bad.png", model="rating")


def test_plot_cohort_writes_figures_8_9_11_and_12(tmp_path):
    paths = plot_cohort(hand_results(), tmp_path / "plots")
    assert [p.name for p in paths] == [
        "fig8_ratings.png",
        "fig9_performance_levels.png",
        "fig11_sd.png",
        "fig12_action_match.png",
    ]
    for path in paths:
        assert path.read_bytes()[:8] == PNG and path.stat().st_size > 5_000
    again = plot_cohort(hand_results(), tmp_path / "again")
    assert [p.read_bytes() for p in paths] == [p.read_bytes() for p in again]
