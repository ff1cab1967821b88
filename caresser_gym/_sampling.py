"""Inverse-CDF sampling of categorical distributions, the one sampler of the package.

The environments, GOAL's rollouts and the Monte-Carlo check all draw a category the same way:
with ``cdf`` the cumulative probabilities and ``u`` uniform in [0, 1), the category is the
number of CDF entries at or below ``u``. :func:`sampling_cdf` sets the CDF to exactly 1 from
the last category of positive probability on: a rounded cumulative sum can end a hair below 1,
and a ``u`` in that gap would otherwise draw a category of probability zero beyond the last
positive one, or no category at all (the rounding defect the original sampler had).
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence

import numpy as np


def sampling_cdf(probabilities: np.ndarray) -> np.ndarray:
    """Cumulative sums along the last axis, exactly 1 from the last positive category on.

    Args:
        probabilities: (..., C) distributions over C categories along the last axis.

    Returns:
        (..., C) their CDFs.

    Example:
        >>> sampling_cdf(np.array([0.2, 0.3, 0.5, 0.0])).tolist()
        [0.2, 0.5, 1.0, 1.0]
    """
    probabilities = np.asarray(probabilities)
    cdf = np.cumsum(probabilities, axis=-1)
    n_categories = probabilities.shape[-1]
    last_positive = n_categories - 1 - np.argmax(probabilities[..., ::-1] > 0, axis=-1)
    cdf[np.arange(n_categories) >= last_positive[..., None]] = 1.0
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
    # u gets a length-1 axis where the categories are (indexing: cheaper than expand_dims in
    # the vector env's per-step call).
    categories = (slice(None),) * (axis % cdf.ndim) + (None,)
    return (cdf <= u[categories]).sum(axis=axis)


def draw_one(cdf: Sequence[float], u: float) -> int:
    """:func:`draw` for one distribution given as a Python sequence (the single env's hot path:
    a bisection on a list is several times faster than numpy on seven numbers)."""
    return bisect.bisect_right(cdf, u)
