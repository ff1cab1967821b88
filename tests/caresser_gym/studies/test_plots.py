"""Tests of caresser_gym.studies.plots: every figure is a PNG, the same data give the same bytes."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from references import hand_results

from caresser_gym.figures import FigureOutput
from caresser_gym.studies.plots import (
    cohort_figures,
    plot_cohort,
    plot_run,
    plot_study,
    run_figure,
    study_figures,
)

PNG = b"\x89PNG\r\n\x1a\n"
MAGIC = {"png": PNG, "pdf": b"%PDF-", "svg": b"<?xml"}
ROOT = Path(__file__).resolve().parents[3]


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
            "policy_match_therapist": 0.7 + k / 10,
        }
        for k in (1, 2)
    ]
    return pd.DataFrame(therapist + robot)


def test_plot_run_writes_a_png_and_the_same_summary_gives_the_same_bytes(tmp_path):
    """The default output is a PNG, and asking for one by name writes the same file (the PNG
    case of the file-format test below)."""
    first = plot_run(run_summary(), tmp_path / "a" / "run.png")
    again = plot_run(run_summary(), tmp_path / "b" / "run.png", output=FigureOutput(format="png"))
    assert first.name == again.name == "run.png"
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["run.png"]
    assert first.read_bytes()[:8] == PNG
    assert first.read_bytes() == again.read_bytes()  # no date, no random ids


def panels(figure) -> dict[str, object]:
    """The data panels of a run figure by title (the legend panel has no axis)."""
    return {ax.get_title(): ax for ax in figure.axes if ax.axison}


def test_the_run_figure_draws_every_measure_on_axes_that_start_at_their_scales_bottom():
    axes = panels(run_figure(run_summary()))
    bottoms = {
        "Performance (fewer is better; 5 at best)": 0,
        "Assistance given (0 = turn taking)": 0,
        "Therapist's rating of the robot (H1)": 1,
        "Patient model vs. the true patient (lower is better)": 0,
        "Policy's action match with the therapist (Eq. 2)": 0,
    }
    assert set(axes) == set(bottoms)
    for title, bottom in bottoms.items():
        assert axes[title].get_ylim()[0] == bottom, title
    distance = axes["Patient model vs. the true patient (lower is better)"]
    (line,) = distance.get_lines()
    np.testing.assert_allclose(line.get_ydata(), [0.29, 0.28])
    assert distance.get_ylim()[1] < 0.35  # headroom, not a stretched scale
    (match,) = axes["Policy's action match with the therapist (Eq. 2)"].get_lines()
    np.testing.assert_allclose(match.get_xdata(), [7, 8])
    np.testing.assert_allclose(match.get_ydata(), [80, 90])  # percent of reachable states


def test_the_run_figures_legend_has_its_own_panel_and_covers_no_point():
    figure = run_figure(run_summary())
    figure.canvas.draw()
    renderer = figure.canvas.get_renderer()
    legends = [ax.get_legend() for ax in figure.axes if ax.get_legend() is not None]
    assert len(legends) == 1
    box = legends[0].get_window_extent(renderer)
    labels = [t.get_text() for t in legends[0].get_texts()]
    assert labels == [
        "therapist sessions",
        "robot sessions",
        "GOAL (simulated)",
        "5 attempts: the best (one per token)",  # the performance panel's dotted line
    ]
    for ax in panels(figure).values():
        assert ax.get_legend() is None
        for line in ax.get_lines():
            points = ax.transData.transform(np.column_stack(line.get_data()))
            assert not any(box.contains(x, y) for x, y in points), ax.get_title()


def test_replications_give_each_point_its_mean_and_95_percent_t_interval():
    # Three replications whose attempts differ: session 7 has 9, 10, 14 attempts, so the
    # point is their mean 11 and the interval t(0.975, 2) * sd / sqrt(3), with sd =
    # sqrt(((9-11)^2 + (10-11)^2 + (14-11)^2) / 2) = sqrt(7) and t(0.975, 2) = 4.302653.
    runs = []
    for r, attempts in enumerate([(9, 8), (10, 8), (14, 8)]):
        run = run_summary().assign(replication=r)
        run.loc[run["phase"] == "robot", "attempts"] = attempts
        runs.append(run)
    figure = run_figure(pd.concat(runs, ignore_index=True))
    ax = panels(figure)["Performance (fewer is better; 5 at best)"]
    robot = next(c for c in ax.containers if c.get_label() == "robot sessions")
    np.testing.assert_allclose(robot.lines[0].get_ydata(), [11, 8])
    (bars,) = robot.lines[2]
    (low, high), (low8, high8) = [segment[:, 1] for segment in bars.get_segments()]
    np.testing.assert_allclose(high - 11, 4.302653 * np.sqrt(7) / np.sqrt(3), rtol=1e-6)
    np.testing.assert_allclose([low, low8, high8], [11 - (high - 11), 8, 8])
    legend = next(a.get_legend() for a in figure.axes if a.get_legend() is not None)
    assert legend.get_title().get_text() == "mean and 95% t-interval over 3 replications"


def test_one_run_says_it_has_no_interval():
    figure = run_figure(run_summary())
    legend = next(a.get_legend() for a in figure.axes if a.get_legend() is not None)
    assert legend.get_title().get_text().startswith("one run: no interval")
    assert all(not ax.containers for ax in panels(figure).values())  # no error bars


@pytest.mark.parametrize("missing", ["rating", "policy_match_therapist", "goal_mean_attempts"])
def test_a_summary_without_a_measure_still_plots_the_others(missing, tmp_path):
    summary = run_summary().drop(columns=missing)
    assert plot_run(summary, tmp_path / "run.png").read_bytes()[:8] == PNG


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
    # Asked for by name, PNG writes the same files (the PNG case of the file-format test).
    again = plot_cohort(hand_results(), tmp_path / "again", output=FigureOutput(format="png"))
    assert [p.read_bytes() for p in paths] == [p.read_bytes() for p in again]


def three_patients() -> dict:
    """hand_results with a third patient, two MCI then one with mild dementia."""
    results = hand_results()
    for key in ("therapist_attempts", "robot_attempts", "goal_attempts", "ratings"):
        results[key] = [*results[key], results[key][0]]
    for key in ("therapist_sd", "robot_sd"):
        results[key] = [*results[key], 1.1]
    results["patients"] = ["mci-01", "mci-02", "mild_dementia-01"]
    results["groups"] = ["mci", "mci", "mild_dementia"]
    for key in ("therapist_match", "robot_match"):
        results[key] = np.eye(3).tolist()
    return results


def test_the_cohort_figures_label_both_axes_say_n_and_which_way_is_better():
    figures = cohort_figures(three_patients())
    (fig8,) = figures["fig8_ratings.png"].axes
    assert fig8.get_xlabel() == "robot session" and "n = 3 patients" in fig8.get_title()
    assert [t.get_text() for t in fig8.get_xticklabels()] == ["1", "2"]
    attempts, levels = figures["fig9_performance_levels.png"].axes
    assert "fewer is better" in attempts.get_ylabel() and "n = 3" in attempts.get_title()
    assert attempts.get_ylim()[0] == 0 and attempts.get_xlabel() == "who assists"
    assert levels.get_xlabel() == "assistance level" and "n = 3" in levels.get_title()
    (fig11,) = figures["fig11_sd.png"].axes
    assert "n = 3" in fig11.get_title() and fig11.get_ylim()[0] == 0


def test_fig12_ticks_the_patients_by_name_and_separates_the_groups():
    figure = cohort_figures(three_patients())["fig12_action_match.png"]
    names = ["mci-01", "mci-02", "mild_dementia-01"]
    for ax in figure.axes[:2]:  # the therapist's and the robot's (then the colour bars)
        assert [t.get_text() for t in ax.get_xticklabels()] == names
        assert [t.get_text() for t in ax.get_yticklabels()] == names
        assert ax.get_xlabel() == ax.get_ylabel() == "patient (MCI | mild dementia)"
        horizontal, vertical = ax.get_lines()  # one boundary: after the second patient
        np.testing.assert_allclose(horizontal.get_ydata(), [1.5, 1.5])
        np.testing.assert_allclose(vertical.get_xdata(), [1.5, 1.5])


def test_fig12_without_groups_takes_them_from_the_names():
    results = three_patients()
    del results["groups"]
    ax = cohort_figures(results)["fig12_action_match.png"].axes[0]
    assert ax.get_xlabel() == "patient (MCI | mild dementia)"


def test_the_assistance_panel_spans_every_level_of_the_scale():
    ax = panels(run_figure(run_summary()))["Assistance given (0 = turn taking)"]
    assert ax.get_ylim()[0] == 0 and 6 <= ax.get_ylim()[1] < 6.5  # lev_0..lev_6, the data ~2
    assert list(ax.get_yticks()) == list(range(7))
    six = panels(run_figure(run_summary(), n_levels=6))["Assistance given (0 = turn taking)"]
    assert 5 <= six.get_ylim()[1] < 5.5
    with pytest.raises(ValueError, match=r"n_levels must be an int >= 2, got 1"):
        run_figure(run_summary(), n_levels=1)


# --- file formats ---------------------------------------------------------------------------


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) in pixels, from the PNG's IHDR chunk."""
    return struct.unpack(">II", path.read_bytes()[16:24])


@pytest.mark.parametrize("fmt", ["pdf", "svg"])  # png: the two PNG tests above
def test_every_format_writes_its_file_type_and_the_same_data_give_the_same_bytes(fmt, tmp_path):
    output = FigureOutput(format=fmt)
    first = plot_run(run_summary(), tmp_path / "a" / "run.png", output=output)
    again = plot_run(run_summary(), tmp_path / "b" / "run.png", output=output)
    assert first.name == f"run.{fmt}"
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == [f"run.{fmt}"]
    assert first.read_bytes().startswith(MAGIC[fmt])
    assert first.read_bytes() == again.read_bytes()  # no date, no random ids
    paths = plot_cohort(hand_results(), tmp_path / "cohort", output=output)
    assert [p.suffix for p in paths] == [f".{fmt}"] * 4
    assert all(p.read_bytes().startswith(MAGIC[fmt]) for p in paths)


def test_dpi_sets_a_pngs_pixels(tmp_path):
    # The run figure is 14 x 7.5 inches: 1400 x 750 pixels at the default 100 dpi, 700 x 375
    # at 50 (a lower dpi than the default shows the option as well as a higher one, and a
    # quarter of the pixels is quicker to draw than nine times as many).
    default = plot_run(run_summary(), tmp_path / "default.png")
    low = plot_run(run_summary(), tmp_path / "low.png", output=FigureOutput(dpi=50))
    assert png_size(default) == (1400, 750)
    assert png_size(low) == (700, 375)


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"format": "jpg"}, ValueError, r"format must be one of png, pdf, svg, got 'jpg'"),
        ({"format": "PNG"}, ValueError, r"format must be one of png, pdf, svg, got 'PNG'"),
        ({"format": None}, TypeError, r"format must be a string, got NoneType"),
        ({"dpi": 0}, ValueError, r"dpi must be an int in 10\.\.2400, got 0"),
        ({"dpi": 10_000}, ValueError, r"dpi must be an int in 10\.\.2400, got 10000"),
        ({"dpi": 300.0}, TypeError, r"dpi must be an int, got float 300.0"),
        ({"dpi": True}, TypeError, r"dpi must be an int, got bool True"),
    ],
)
def test_a_bad_format_or_dpi_is_one_error_naming_it(kwargs, error, message):
    with pytest.raises(error, match=message):
        FigureOutput(**kwargs)


# --- the replicated study's figures (the committed study in docs/study) ------------------------


def committed_study():
    folder = ROOT / "docs" / "study"
    study = json.loads((folder / "study.json").read_text())
    return study, pd.read_csv(folder / "therapist.csv"), pd.read_csv(folder / "sessions.csv")


def covers(legend, ax, renderer) -> bool:
    return legend.get_window_extent(renderer).overlaps(ax.get_window_extent(renderer))


def test_fig8_draws_the_variants_apart_and_the_legends_cover_no_bar_or_point():
    study, therapist, sessions = committed_study()
    figures = study_figures(study, therapist, sessions, None)
    assert list(figures) == [
        "fig8_ratings.png",
        "fig9a_performance.png",
        "fig9b_levels.png",
        "fig11_sd.png",
    ]  # no policies: no Fig. 12
    (fig8,) = figures["fig8_ratings.png"].axes
    variants = list(study["variants"])
    series = [c for c in fig8.containers if c.get_label() in variants]
    assert [c.get_label() for c in series] == variants
    # In every session the variants sit at distinct x, at least 0.1 of a session apart, and
    # each has its own marker: variants with equal ratings (caresser, frozen, dirichlet and
    # literal all near 4.52) stay visible.
    xs = np.array([c.lines[0].get_xdata() for c in series])  # (variants, sessions)
    gaps = np.diff(np.sort(xs, axis=0), axis=0)
    assert gaps.min() >= 0.1 and np.abs(xs - np.round(xs)).max() <= 0.25
    markers = [c.lines[0].get_marker() for c in series]
    assert len(set(markers)) == len(markers)
    for name in ("fig8_ratings.png", "fig9b_levels.png"):
        figure = figures[name]
        figure.canvas.draw()
        (ax,) = figure.axes
        assert not covers(ax.get_legend(), ax, figure.canvas.get_renderer()), name
    cohort = cohort_figures(hand_results())["fig9_performance_levels.png"]
    cohort.canvas.draw()
    levels = cohort.axes[1]
    assert not covers(levels.get_legend(), levels, cohort.canvas.get_renderer())


def test_plot_study_writes_the_format_asked_for(tmp_path):
    study, therapist, sessions = committed_study()
    paths = plot_study(
        study, therapist, sessions, None, tmp_path, output=FigureOutput(format="pdf", dpi=72)
    )
    assert [p.name for p in paths] == [
        "fig8_ratings.pdf",
        "fig9a_performance.pdf",
        "fig9b_levels.pdf",
        "fig11_sd.pdf",
    ]
    assert all(p.read_bytes().startswith(b"%PDF-") for p in paths)
