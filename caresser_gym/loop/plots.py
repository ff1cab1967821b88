"""Figures of a run and of the cohort study (Figs. 8, 9, 11, 12 of the paper), as PNG files.

matplotlib is used through its object API with the Agg canvas: no window, no global state.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from caresser_gym.records.io import write_atomic


def new_figure(rows: int, cols: int, size: tuple[float, float]):
    """A matplotlib Figure on an Agg canvas and its (rows, cols) axes grid."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=size, dpi=100, layout="constrained")
    FigureCanvasAgg(figure)
    return figure, figure.subplots(rows, cols, squeeze=False)


def save_png(figure, path: str | os.PathLike) -> Path:
    """Write a figure as PNG, atomically."""
    # A fixed Software tag keeps the bytes independent of the matplotlib version's default.
    return write_atomic(
        path, lambda tmp: figure.savefig(tmp, format="png", metadata={"Software": "caresser-gym"})
    )


MODEL_PANELS: dict[str, str] = {
    "model_distance_to_truth": "Patient model vs. the true patient",
    "model_change": "Patient model change per update",
}
"""What :func:`plot_run`'s fourth panel can show (a summary column, in mean TV distance): in
simulation, how far the learnt patient model is from the true patient; in situ (there is no
true patient), how far each update moved the model."""


def plot_run(
    summary: pd.DataFrame, path: str | os.PathLike, *, model: str = "model_distance_to_truth"
) -> Path:
    """One patient's run: attempts (with GOAL's expectation), the therapist's ratings, the
    assistance given and the patient model, per session.

    Args:
        summary: one row per session with ``phase`` (``therapist`` / ``robot``),
            ``session``, ``attempts``, ``mean_level``, and for robot rows ``rating``,
            ``goal_mean_attempts`` and the ``model`` column (e.g. the summary of
            :func:`caresser_gym.loop.study.run_study`). A NaN rating (none given) is a gap.
        path: the PNG file.
        model: the fourth panel's column, a key of ``MODEL_PANELS``.
    """
    if model not in MODEL_PANELS:
        raise ValueError(f"model must be one of {sorted(MODEL_PANELS)}, got {model!r}")
    figure, axes = new_figure(2, 2, (10, 7))
    therapist = summary[summary["phase"] == "therapist"]
    robot = summary[summary["phase"] == "robot"]
    ax = axes[0, 0]
    _by_phase(ax, therapist, robot, "attempts", " sessions")
    if "goal_mean_attempts" in robot:
        ax.plot(robot["session"], robot["goal_mean_attempts"], "^--", label="GOAL (simulated)")
    ax.set(xlabel="session", ylabel="attempts", title="Performance (fewer is better)")
    ax.legend()
    ax = axes[0, 1]
    if len(robot):
        ax.plot(robot["session"], robot["rating"], "s-", color="tab:orange")
    ax.set(
        xlabel="session",
        ylabel="rating (1-5)",
        ylim=(0.8, 5.2),
        title="Therapist's rating of the robot (Fig. 8)",
    )
    ax = axes[1, 0]
    _by_phase(ax, therapist, robot, "mean_level")
    ax.set(xlabel="session", ylabel="mean assistance level", title="Assistance given")
    ax.legend()
    ax = axes[1, 1]
    if len(robot):
        ax.plot(robot["session"], robot[model], "s-", color="tab:green")
    ax.set(xlabel="session", ylabel="mean TV distance", title=MODEL_PANELS[model])
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    return save_png(figure, path)


def _by_phase(ax, therapist: pd.DataFrame, robot: pd.DataFrame, column: str, suffix: str = ""):
    """One column against the session number, therapist sessions then robot sessions."""
    ax.plot(therapist["session"], therapist[column], "o-", label=f"therapist{suffix}")
    ax.plot(robot["session"], robot[column], "s-", label=f"robot{suffix}")


def plot_cohort(results: dict, folder: str | os.PathLike) -> list[Path]:
    """The cohort figures: Fig. 8 (ratings), 9a (attempts), 9b (levels), 11 (SD), 12 (match).

    Args:
        results: the dictionary returned by :func:`caresser_gym.loop.cohort.run_cohort`.
    """
    folder = Path(folder)
    paths = []
    ratings = np.asarray(results["ratings"])  # (P, N)
    figure, axes = new_figure(1, 1, (6, 4))
    axes[0, 0].boxplot(ratings, tick_labels=[f"S{k + 1}" for k in range(ratings.shape[1])])
    axes[0, 0].set(
        ylabel="therapist's rating", ylim=(1, 5.2), title="Fig. 8: rating of the robot per session"
    )
    paths.append(save_png(figure, folder / "fig8_ratings.png"))

    figure, axes = new_figure(1, 2, (11, 4))
    attempts = [
        np.asarray(results[k]).mean(axis=1)
        for k in ("therapist_attempts", "goal_attempts", "robot_attempts")
    ]
    axes[0, 0].boxplot(attempts, tick_labels=["therapist", "GOAL", "robot"])
    axes[0, 0].set(ylabel="mean attempts per session", title="Fig. 9a: performance by who assists")
    shares = np.asarray(results["level_shares"])  # (2, L): therapist, robot
    x = np.arange(shares.shape[1])
    axes[0, 1].bar(x - 0.2, 100 * shares[0], 0.4, label="therapist")
    axes[0, 1].bar(x + 0.2, 100 * shares[1], 0.4, label="robot")
    axes[0, 1].set(
        xticks=x,
        xticklabels=[f"lev_{k}" for k in x],
        ylabel="% of actions",
        title="Fig. 9b: assistance levels",
    )
    axes[0, 1].legend()
    paths.append(save_png(figure, folder / "fig9_performance_levels.png"))

    figure, axes = new_figure(1, 1, (5, 4))
    axes[0, 0].boxplot(
        [results["therapist_sd"], results["robot_sd"]], tick_labels=["therapist", "robot"]
    )
    axes[0, 0].set(
        ylabel="SD of attempts over sessions", title="Fig. 11: keeping performance constant"
    )
    paths.append(save_png(figure, folder / "fig11_sd.png"))

    figure, axes = new_figure(1, 2, (11, 5))
    for ax, key, title in zip(
        axes[0], ("therapist_match", "robot_match"), ("therapist", "robot"), strict=True
    ):
        image = ax.imshow(np.asarray(results[key]), vmin=0, vmax=1, cmap="viridis")
        ax.set(title=f"Fig. 12: action match, {title}", xlabel="patient", ylabel="patient")
        figure.colorbar(image, ax=ax, shrink=0.8)
    paths.append(save_png(figure, folder / "fig12_action_match.png"))
    return paths
