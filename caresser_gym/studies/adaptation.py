"""The measures of exercise adaptation in the replicated study (issue 28, item 3).

From a study's per-session tables (``therapist.csv``, ``sessions.csv``) of the ``caresser``
(fixed difficulty) and ``adapt`` variants, per replication and variant:

* ``robot_sd``: the per-patient SD of the robot sessions' attempts, averaged over patients
  (H5, Sect. 8.3.4; RQ1c asks for performance kept constant);
* ``near_target``: the share of robot sessions whose attempts lie within ``threshold`` of the
  patient's m_s (the therapist sessions' mean; the tracker's target), i.e. the time spent near
  the challenge point, and ``mean_gap``: the mean ``|attempts - m_s|``;
* ``attempts`` and ``rating`` (the therapist's mean rating, H1);
* ``moved``: the share of robot sessions played on another exercise than the patient's own;

each also per group (``_mci``, ``_mild_dementia``). :func:`paired_differences` pairs the
variants replication by replication (same people, same streams): the mean difference, its
95% t-interval and the paired t-test's p over replications.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from caresser_gym import stats
from caresser_gym._checks import check_number

MEASURES = ("robot_sd", "near_target", "mean_gap", "attempts", "rating", "moved")
"""The measures of :func:`adaptation_measures`, in the order of the tables."""


def _measures(s: pd.DataFrame) -> dict[str, float]:
    """The measures of one replication's sessions of one variant (and one group)."""
    sd = s.groupby("patient")["attempts"].std(ddof=1)
    return {
        "robot_sd": float(sd.mean()),
        "near_target": float(s["near"].mean()),
        "mean_gap": float(s["gap"].mean()),
        "attempts": float(s["attempts"].mean()),
        "rating": float(s["rating"].mean()),
        "moved": float(s["moved"].mean()),
    }


def adaptation_measures(
    therapist: pd.DataFrame, sessions: pd.DataFrame, *, threshold: float = 1.0
) -> pd.DataFrame:
    """One row per replication x variant: :data:`MEASURES`, overall and per group.

    Args:
        therapist: ``therapist.csv``: ``replication``, ``patient``, ``attempts`` per therapist
            session.
        sessions: ``sessions.csv``: ``replication``, ``variant``, ``patient``, ``group``,
            ``session``, ``attempts``, ``rating`` and, for an adapting variant, ``exercise``
            (absent or empty: the patient's own exercise throughout).
        threshold: thr, the half-width of "near the challenge point", in attempts (>= 0).

    Returns:
        Columns ``replication``, ``variant``, then each measure and ``<measure>_<group>``.
    """
    check_number("threshold", threshold, low=0, unit="attempts")
    target = therapist.groupby(["replication", "patient"])["attempts"].mean().rename("m_s")
    s = sessions.join(target, on=["replication", "patient"])
    if s["m_s"].isna().any():
        raise ValueError("sessions.csv has patients that therapist.csv does not")
    s["gap"] = (s["attempts"] - s["m_s"]).abs()
    s["near"] = s["gap"] <= threshold
    if "exercise" in s:
        first = s.sort_values("session").groupby(["replication", "variant", "patient"])["exercise"]
        own = first.transform("first").reindex(s.index)  # each patient's session-1 exercise
        s["moved"] = s["exercise"].notna() & (s["exercise"] != own)
    else:
        s["moved"] = False
    rows = []
    for (replication, variant), group in s.groupby(["replication", "variant"], sort=True):
        row = {"replication": replication, "variant": variant} | _measures(group)
        for name, part in group.groupby("group"):
            row |= {f"{k}_{name}": v for k, v in _measures(part).items()}
        rows.append(row)
    return pd.DataFrame(rows)


def paired_differences(
    measures: pd.DataFrame,
    variant: str = "adapt",
    baseline: str = "caresser",
    names: Sequence[str] | None = None,
) -> pd.DataFrame:
    """``variant - baseline`` paired over replications, one row per measure.

    Args:
        measures: :func:`adaptation_measures`'s rows.
        variant, baseline: the two variants (both in every replication).
        names: the measures (default: every measure column).

    Returns:
        Columns ``measure``, ``baseline``, ``variant`` (means over replications), ``difference``,
        ``ci_low``, ``ci_high`` (95% t-interval), ``p`` (paired t-test), ``n`` (replications).

    Raises:
        ValueError: a variant missing from some replication.
    """
    a = measures[measures["variant"] == variant].set_index("replication").sort_index()
    b = measures[measures["variant"] == baseline].set_index("replication").sort_index()
    if a.empty or b.empty or not a.index.equals(b.index):
        raise ValueError(
            f"variants {variant!r} and {baseline!r} must both be in every replication, got "
            f"{sorted(measures['variant'].unique())}"
        )
    names = [c for c in a.columns if c != "variant"] if names is None else list(names)
    rows = []
    for name in names:
        x, y = a[name].to_numpy(np.float64), b[name].to_numpy(np.float64)
        test = stats.paired_difference(x, y)
        rows.append(
            {
                "measure": name,
                "baseline": float(y.mean()),
                "variant": float(x.mean()),
                "difference": test.difference,
                "ci_low": test.ci_low,
                "ci_high": test.ci_high,
                "p": test.p_value,
                "n": int(x.size),
            }
        )
    return pd.DataFrame(rows)


def exercises_played(sessions: pd.DataFrame, variant: str = "adapt") -> pd.DataFrame:
    """How often each exercise was played by ``variant``, per group and robot session:
    columns ``group``, ``exercise``, ``S1`` .. ``SN`` (counts over replications and patients)."""
    s = sessions[sessions["variant"] == variant]
    if "exercise" not in s or s["exercise"].isna().all():
        raise ValueError(f"variant {variant!r} records no exercise (it does not adapt)")
    counts = s.groupby(["group", "exercise", "session"]).size().unstack("session", fill_value=0)
    counts.columns = [f"S{k}" for k in counts.columns]
    return counts.reset_index()


def _markdown(frame: pd.DataFrame, digits: int = 2) -> str:
    """A plain markdown table (no extra dependency)."""

    def cell(value: object) -> str:
        if isinstance(value, float):
            return "-" if np.isnan(value) else f"{value:.{digits}f}"
        return str(value)

    lines = ["| " + " | ".join(frame.columns) + " |", "|" + "---|" * len(frame.columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(False)]
    return "\n".join(lines)


def report(
    folder: str | os.PathLike,
    variant: str = "adapt",
    baseline: str = "caresser",
    *,
    threshold: float = 1.0,
) -> str:
    """The results page's tables from a study folder of ``caresser study --variants
    caresser,adapt`` (its ``therapist.csv`` and ``sessions.csv``): the paired differences
    ``variant - baseline`` overall and per group (p to 3 decimals), then the exercises
    ``variant`` played."""
    folder = Path(folder)
    therapist = pd.read_csv(folder / "therapist.csv")
    sessions = pd.read_csv(folder / "sessions.csv")
    measures = adaptation_measures(therapist, sessions, threshold=threshold)
    table = paired_differences(measures, variant, baseline)
    table["95% CI"] = [
        f"[{lo:+.2f}, {hi:+.2f}]" for lo, hi in zip(table.ci_low, table.ci_high, strict=True)
    ]
    table["p"] = [f"{p:.3f}" for p in table["p"]]
    shown = table[["measure", "baseline", "variant", "difference", "95% CI", "p", "n"]]
    shown = shown.rename(
        columns={"baseline": baseline, "variant": variant, "difference": f"{variant} - {baseline}"}
    )
    played = exercises_played(sessions, variant)
    return (
        f"{_markdown(shown)}\n\nExercises played by {variant} (sessions, over replications and "
        f"patients):\n\n{_markdown(played)}\n"
    )


if __name__ == "__main__":  # python -m caresser_gym.studies.adaptation STUDY [VARIANT [BASE]]
    import sys

    print(report(*sys.argv[1:4]))


__all__ = ["MEASURES", "adaptation_measures", "exercises_played", "paired_differences", "report"]
