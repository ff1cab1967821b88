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


RUN_STYLE = {
    "therapist": {"color": "tab:blue", "marker": "o", "label": "therapist sessions"},
    "robot": {"color": "tab:orange", "marker": "s", "label": "robot sessions"},
    "goal": {"color": "tab:gray", "marker": "^", "linestyle": "--", "label": "GOAL (simulated)"},
}


MODEL_PANELS: dict[str, str] = {
    "model_distance_to_truth": "Patient model vs. the true patient (lower is better)",
    "model_change": "Patient model change per update",
}
"""What the run figure's patient-model panel can show (a summary column, in mean TV
distance): in simulation, how far the learnt patient model is from the true patient; in situ
(there is no true patient), how far each update moved the model."""


def plot_run(
    summary: pd.DataFrame, path: str | os.PathLike, *, model: str = "model_distance_to_truth"
) -> Path:
    """Write :func:`run_figure` of a study summary as a PNG file (``plots/run.png``)."""
    return save_png(run_figure(summary, model=model), path)


def run_figure(summary: pd.DataFrame, *, model: str = "model_distance_to_truth"):
    """One patient's study, session by session: performance, assistance, the therapist's
    rating, the patient model's distance to the true patient and the policy's action match
    with the therapist (a matplotlib Figure).

    Every axis starts at its scale's bottom (0 attempts, level 0, rating 1, distance 0, 0%
    match), so that the changes are drawn to scale. The legend has a panel of its own and
    hides no point. With several replications (a ``replication`` column: one
    :func:`caresser_gym.loop.study.study_summary` per seed, concatenated) each point is
    their mean with a 95% Student-t interval, and the legend says n; one run has no interval.

    Args:
        summary: the rows of :func:`caresser_gym.loop.study.study_summary` (one per
            session; ``phase`` therapist or robot). A NaN rating (none given) is a gap.
        model: the patient-model panel's column, a key of ``MODEL_PANELS``.

    Raises:
        ValueError: ``model`` is not a key of ``MODEL_PANELS``.
    """
    if model not in MODEL_PANELS:
        raise ValueError(f"model must be one of {sorted(MODEL_PANELS)}, got {model!r}")
    figure, axes = new_figure(2, 3, (14, 7.5))
    replicated = "replication" in summary and summary["replication"].nunique() > 1
    phase = {name: summary[summary["phase"] == name] for name in ("therapist", "robot")}

    def draw(ax, rows: pd.DataFrame, column: str, style: str, scale: float = 1.0):
        if column not in rows or rows[column].isna().all():
            return
        stats = _by_session(rows, column)
        x, mean = stats.index.to_numpy(float), scale * stats["mean"].to_numpy(float)
        kw = RUN_STYLE[style] | {"markersize": 6}
        if replicated:
            ax.errorbar(x, mean, yerr=scale * stats["half"].to_numpy(float), capsize=3, **kw)
        else:
            ax.plot(x, mean, **kw)

    ax = axes[0, 0]
    draw(ax, phase["therapist"], "attempts", "therapist")
    draw(ax, phase["robot"], "attempts", "robot")
    draw(ax, phase["robot"], "goal_mean_attempts", "goal")
    ax.axhline(5, color="0.6", linewidth=0.8, linestyle=":")  # five tokens: the fewest moves
    _session_axes(ax, "attempts per exercise", "Performance (fewer is better; 5 at best)")
    ax = axes[0, 1]
    draw(ax, phase["therapist"], "mean_level", "therapist")
    draw(ax, phase["robot"], "mean_level", "robot")
    _session_axes(ax, "mean assistance level", "Assistance given (0 = turn taking)")
    ax = axes[0, 2]
    draw(ax, phase["robot"], "rating", "robot")
    _session_axes(ax, "rating (1-5)", "Therapist's rating of the robot (H1)", bottom=1, top=5.2)
    ax = axes[1, 0]
    draw(ax, phase["robot"], model, "robot")
    _session_axes(ax, "mean TV distance", MODEL_PANELS[model])
    ax = axes[1, 1]
    draw(ax, phase["robot"], "policy_match_therapist", "robot", scale=100)
    _session_axes(
        ax,
        "% of reachable states",
        "Policy's action match with the therapist (Eq. 2)",
        top=105,
    )
    ax = axes[1, 2]
    ax.set_axis_off()
    handles, labels = _legend_entries(axes)
    n = summary["replication"].nunique() if replicated else 1
    note = (
        f"mean and 95% t-interval over {n} replications"
        if replicated
        else "one run: no interval (replications give one)"
    )
    ax.legend(handles, labels, loc="upper left", title=note, frameon=False, fontsize=11)
    ax.text(
        0.0,
        0.35,
        "Sessions 1-6: the therapist (demonstrations);\nthen the robot, relearning after each.\n"
        "GOAL: the mean over the simulated episodes\nthat the session's policy was learnt from.\n"
        "Action match: of the policy played in\nthat session.",
        transform=ax.transAxes,
        va="top",
        fontsize=10,
        color="0.25",
    )
    return figure


def _by_session(rows: pd.DataFrame, column: str) -> pd.DataFrame:
    """Mean and 95% t-interval half-width of ``column`` per session (half-width 0 with one
    value), indexed by session."""
    from scipy import stats

    groups = pd.to_numeric(rows[column]).astype(float).groupby(rows["session"])
    mean, sem, count = groups.mean(), groups.sem(), groups.count()
    half = stats.t.ppf(0.975, np.maximum(count - 1, 1)) * sem.fillna(0.0)
    return pd.DataFrame({"mean": mean, "half": half.where(count > 1, 0.0)})


def _session_axes(ax, ylabel: str, title: str, *, bottom: float = 0, top: float | None = None):
    ax.set(xlabel="session", ylabel=ylabel, title=title)
    ax.set_ylim(bottom=bottom, top=top)
    if top is None:
        ax.set_ylim(top=max(ax.get_ylim()[1], bottom + 1e-9) * 1.08)
    ax.xaxis.get_major_locator().set_params(integer=True)


def _legend_entries(axes) -> tuple[list, list[str]]:
    """One legend entry per style drawn anywhere in the figure."""
    entries: dict[str, object] = {}
    for ax in axes.ravel():
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            entries.setdefault(label, handle)
    return list(entries.values()), list(entries)


def _patient_axes(ax, names: list[str], groups: list[str]) -> None:
    """Label a patient-by-patient matrix with the patients' names, and draw a line between
    two groups (MCI, mild dementia), each named once on the axis labels."""
    ticks = np.arange(len(names))
    ax.set_xticks(ticks, names, rotation=90, fontsize=7)
    ax.set_yticks(ticks, names, fontsize=7)
    for k in range(1, len(groups)):
        if groups[k] != groups[k - 1]:
            ax.axhline(k - 0.5, color="white", linewidth=1.5)
            ax.axvline(k - 0.5, color="white", linewidth=1.5)
    order = list(dict.fromkeys(groups))  # the groups in the cohort's order
    label = " | ".join(GROUP_NAMES.get(g, g) for g in order)
    ax.set(xlabel=f"patient ({label})", ylabel=f"patient ({label})")


GROUP_NAMES = {"mci": "MCI", "mild_dementia": "mild dementia"}


def plot_cohort(results: dict, folder: str | os.PathLike) -> list[Path]:
    """Write :func:`cohort_figures` as PNG files in ``folder``; their paths."""
    return [
        save_png(figure, Path(folder) / name) for name, figure in cohort_figures(results).items()
    ]


def cohort_figures(results: dict) -> dict:
    """The cohort figures by file name: Fig. 8 (ratings), 9a (attempts), 9b (levels), 11
    (SD), 12 (action match, patients by name and group); each title says n.

    Args:
        results: the dictionary returned by :func:`caresser_gym.loop.cohort.run_cohort`
            (``groups`` may be missing in results written before it: the name's prefix).
    """
    figures = {}
    ratings = np.asarray(results["ratings"])  # (P, N)
    n = f"n = {ratings.shape[0]} patients"
    figure, axes = new_figure(1, 1, (6, 4))
    axes[0, 0].boxplot(ratings, tick_labels=[str(k + 1) for k in range(ratings.shape[1])])
    axes[0, 0].set(
        xlabel="robot session",
        ylabel="therapist's rating (1-5, higher is better)",
        ylim=(0.8, 5.2),
        title=f"Fig. 8: rating of the robot per session ({n})",
    )
    figures["fig8_ratings.png"] = figure

    figure, axes = new_figure(1, 2, (11, 4))
    attempts = [
        np.asarray(results[k]).mean(axis=1)
        for k in ("therapist_attempts", "goal_attempts", "robot_attempts")
    ]
    axes[0, 0].boxplot(attempts, tick_labels=["therapist", "GOAL", "robot"])
    axes[0, 0].set_ylim(bottom=0, top=1.08 * max(max(a) for a in attempts))
    axes[0, 0].set(
        xlabel="who assists",
        ylabel="mean attempts per session (fewer is better)",
        title=f"Fig. 9a: performance by who assists ({n})",
    )
    shares = np.asarray(results["level_shares"])  # (2, L): therapist, robot
    x = np.arange(shares.shape[1])
    axes[0, 1].bar(x - 0.2, 100 * shares[0], 0.4, label="therapist")
    axes[0, 1].bar(x + 0.2, 100 * shares[1], 0.4, label="robot")
    axes[0, 1].set(
        xticks=x,
        xticklabels=[f"lev_{k}" for k in x],
        xlabel="assistance level",
        ylabel="% of actions",
        title=f"Fig. 9b: assistance levels ({n})",
    )
    axes[0, 1].legend()
    figures["fig9_performance_levels.png"] = figure

    figure, axes = new_figure(1, 1, (5, 4))
    axes[0, 0].boxplot(
        [results["therapist_sd"], results["robot_sd"]], tick_labels=["therapist", "robot"]
    )
    axes[0, 0].set_ylim(bottom=0)
    axes[0, 0].set(
        xlabel="who assists",
        ylabel="SD of attempts over sessions (lower is steadier)",
        title=f"Fig. 11: keeping performance constant ({n})",
    )
    figures["fig11_sd.png"] = figure

    names = list(results["patients"])
    groups = results.get("groups") or [name.rsplit("-", 1)[0] for name in names]
    figure, axes = new_figure(1, 2, (13, 6))
    for ax, key, title in zip(
        axes[0], ("therapist_match", "robot_match"), ("therapist", "robot"), strict=True
    ):
        image = ax.imshow(np.asarray(results[key]), vmin=0, vmax=1, cmap="viridis")
        _patient_axes(ax, names, groups)
        ax.set_title(f"Fig. 12: action match, {title}'s policies ({len(names)} patients)")
        figure.colorbar(image, ax=ax, shrink=0.8, label="action match (Eq. 2)")
    figures["fig12_action_match.png"] = figure
    return figures
