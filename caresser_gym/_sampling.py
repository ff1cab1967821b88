"""Inverse-CDF sampling of categorical distributions, the one sampler of the package.

The environments, GOAL's rollouts and the Monte-Carlo check all draw a category the same way:
with ``cdf`` the cumulative probabilities and ``u`` uniform in [0, 1), the category is the
number of CDF entries at or below ``u``. :func:`sampling_cdf` pins the last entry to exactly 1,
so a category of probability zero beyond the last positive one can never be drawn (the
rounding defect the original sampler had).
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence

import numpy as np


def sampling_cdf(probabilities: np.ndarray) -> np.ndarray:
    """Cumulative sums along the last axis, with the last entry exactly 1.

    Args:
        probabilities: (..., C) distributions over C categories along the last axis.

    Returns:
        (..., C) their CDFs.

    Example:
        >>> sampling_cdf(np.array([0.2, 0.3, 0.5])).tolist()
        [0.2, 0.5, 1.0]
    """
    cdf = np.cumsum(probabilities, axis=-1)
    cdf[..., -1] = 1.0
    return cdf


def draw(cdf: np.ndarray, u: np.ndarray, *, axis: int = -1) -> np.ndarray:
    """Categories drawn by inverse CDF: the number of entries of ``cdf`` at or below ``u``.

    Args:
        cdf: CDFs along ``axis`` (:func:`sampling_cdf`); e.g. (N, C), or (C, N) with
            ``axis=0``, a layout that the vector env gathers faster.
        u: (N,) uniforms in [0, 1), one per distribution.
        axis: the category axis of ``cdf``.

    Returns:
        (N,) category indices.

    Example:
        >>> cdf = sampling_cdf(np.array([[0.2, 0.3, 0.5], [1.0, 0.0, 0.0]]))
        >>> draw(cdf, np.array([0.25, 0.99])).tolist()
        [1, 0]
    """
    return (cdf <= np.expand_dims(u, axis)).sum(axis=axis)


def draw_one(cdf: Sequence[float], u: float) -> int:
    """:func:`draw` for one distribution given as a Python sequence (the single env's hot path:
    a bisection on a list is several times faster than numpy on seven numbers)."""
    return bisect.bisect_right(cdf, u)
