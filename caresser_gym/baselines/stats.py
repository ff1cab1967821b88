"""Statistics over seeds: t-intervals, the summary of a comparison table, and result I/O."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from caresser_gym.baselines.protocol import RESULT_COLUMNS
from caresser_gym.records.io import write_atomic, write_json_atomic


def t_quantile_975(dof: int) -> float:
    """The 97.5% quantile of Student's t with ``dof`` degrees of freedom (scipy)."""
    from scipy.stats import t

    return float(t.ppf(0.975, dof))


def confidence_interval(values: Sequence[float]) -> tuple[float, float]:
    """Mean and 95% t-interval half-width of a sample (half-width NaN for one value).

    Args:
        values: (N,) the per-seed results.
    """
    data = np.asarray(values, dtype=np.float64)
    if data.ndim != 1 or data.size == 0:
        raise ValueError(f"values must be a non-empty 1-D sequence, got shape {data.shape}")
    if data.size == 1:
        return float(data[0]), float("nan")
    half = t_quantile_975(data.size - 1) * data.std(ddof=1) / np.sqrt(data.size)
    return float(data.mean()), float(half)


SUMMARY_KEYS = ["method", "kind", "budget"]
SUMMARY_MEANS = ["env_steps", "n_demonstrations", "demo_transitions"]
SUMMARY_VALUES = ["return", "normalised_return", "action_match", "wall_clock_s"]


def summarise(results: pd.DataFrame) -> pd.DataFrame:
    """Mean and 95% CI over seeds of each method x budget.

    Args:
        results: :func:`compare`'s table (or rows with its columns).

    Returns:
        One row per (method, kind, budget) with ``n_seeds``, the means of ``env_steps``,
        ``n_demonstrations`` and ``demo_transitions``, and, for each of return,
        normalised_return, action_match and wall_clock_s, ``<name>_mean`` and ``<name>_ci95``
        (the t-interval half-width), in the order the rows first appear.
    """
    missing = [c for c in RESULT_COLUMNS if c not in results.columns]
    if missing:
        raise ValueError(f"results lack the columns {missing}")
    out = []
    for key, group in results.groupby(SUMMARY_KEYS, sort=False):
        entry = dict(zip(SUMMARY_KEYS, key, strict=True))
        entry["n_seeds"] = int(group["seed"].nunique())
        for name in SUMMARY_MEANS:
            entry[name] = float(group[name].mean())
        for name in SUMMARY_VALUES:
            mean, half = confidence_interval(group[name].to_numpy())
            entry[f"{name}_mean"], entry[f"{name}_ci95"] = mean, half
        out.append(entry)
    return pd.DataFrame(out)


def to_records(table: pd.DataFrame) -> list[dict[str, Any]]:
    """A table as JSON-serialisable records (numpy scalars to Python, NaN to None)."""
    records = []
    for row in table.to_dict(orient="records"):
        clean = {}
        for name, value in row.items():
            if isinstance(value, np.generic):
                value = value.item()
            if isinstance(value, float) and not np.isfinite(value):
                value = None
            clean[name] = value
        records.append(clean)
    return records


def write_results(results: pd.DataFrame, folder: str | os.PathLike) -> list[Path]:
    """Write ``results.csv``, ``results.json`` (records and the run's attrs) and
    ``summary.csv`` into ``folder``, atomically."""
    folder = Path(folder)
    summary = summarise(results)
    paths = [
        write_atomic(folder / "results.csv", lambda tmp: results.to_csv(tmp, index=False)),
        write_json_atomic(
            folder / "results.json",
            {
                "attrs": {k: float(v) for k, v in results.attrs.items()},
                "rows": to_records(results),
            },
        ),
        write_atomic(folder / "summary.csv", lambda tmp: summary.to_csv(tmp, index=False)),
    ]
    return paths
