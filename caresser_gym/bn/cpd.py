"""Conditional probability tables as numpy arrays, with strict validation.

A CPD for ``P(X | Y1, ..., Yn)`` is an array of shape ``(|X|, |Y1|, ..., |Yn|)``: axis 0 is
the child, one axis per parent, and every column ``values[:, y1, ..., yn]`` sums to 1. This is
pgmpy's ``TabularCPD`` layout with the parent axes unflattened (the last parent varies
fastest when flattened in C order).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

SUM_TOLERANCE = 1e-6
"""Largest accepted deviation of a column sum from 1."""


def check_cpd(
    values: np.ndarray,
    *,
    variable: str,
    states: Sequence[str],
    parents: Sequence[tuple[str, Sequence[str]]] = (),
) -> np.ndarray:
    """Validate a CPD and return it as a read-only float64 array.

    Args:
        values: ``(|X|, |Y1|, ..., |Yn|)`` probabilities.
        variable: the child's name, used in messages.
        states: the child's state names.
        parents: ``(name, state names)`` of each parent, in axis order.

    Raises:
        ValueError: wrong shape, a non-finite or negative entry, or a column whose sum is not
            1 within ``SUM_TOLERANCE``; the message names the CPD, the column and the value.
    """
    label = f"P({variable} | {', '.join(p for p, _ in parents)})" if parents else f"P({variable})"
    try:
        array = np.array(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"CPD {label} must be an array of numbers") from None
    expected = (len(states), *(len(s) for _, s in parents))
    if array.shape != expected:
        raise ValueError(f"CPD {label} must have shape {expected}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        index = tuple(int(i) for i in np.argwhere(~np.isfinite(array))[0])
        raise ValueError(
            f"CPD {label} has a non-finite entry at {_where(index, variable, states, parents)}"
        )
    if np.any(array < 0):
        index = tuple(int(i) for i in np.argwhere(array < 0)[0])
        raise ValueError(
            f"CPD {label} has a negative probability {float(array[index])!r} at "
            f"{_where(index, variable, states, parents)}"
        )
    sums = array.sum(axis=0)
    error = np.abs(sums - 1.0)
    if error.size and error.max() > SUM_TOLERANCE:
        worst = np.unravel_index(int(np.argmax(error)), error.shape)
        column = ", ".join(
            f"{name}={names[i]}" for (name, names), i in zip(parents, worst, strict=True)
        )
        where = f" in column {column}" if column else ""
        raise ValueError(f"CPD {label} does not sum to 1{where}: the sum is {float(sums[worst])!r}")
    array.flags.writeable = False
    return array


def normalise(counts: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Turn counts ``(|X|, ...)`` into a CPD; columns with no counts take ``fallback``'s.

    Args:
        counts: non-negative counts, child on axis 0.
        fallback: a CPD of the same shape, used where a parent configuration was never seen.
    """
    counts = np.asarray(counts, dtype=np.float64)
    totals = counts.sum(axis=0, keepdims=True)
    seen = totals > 0
    return np.where(seen, counts / np.where(seen, totals, 1.0), fallback)


def uniform(shape: tuple[int, ...]) -> np.ndarray:
    """A CPD of the given shape whose columns are uniform."""
    return np.full(shape, 1.0 / shape[0])


def smooth(values: np.ndarray, floor: float) -> np.ndarray:
    """Mix each column with the uniform distribution: ``(1 - floor) p + floor / |X|``."""
    if not 0.0 <= floor < 1.0:
        raise ValueError(f"floor must be in [0, 1), got {floor!r}")
    values = np.asarray(values, dtype=np.float64)
    return (1.0 - floor) * values + floor / values.shape[0]


def _where(index: tuple[int, ...], variable: str, states: Sequence[str], parents) -> str:
    parts = [f"{variable}={states[index[0]]}"]
    parts += [f"{name}={names[i]}" for (name, names), i in zip(parents, index[1:], strict=True)]
    return ", ".join(parts)
