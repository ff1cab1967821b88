"""Tests of caresser_gym._sampling: the one inverse-CDF sampler."""

from __future__ import annotations

import numpy as np
from scipy.stats import chisquare

from caresser_gym._sampling import draw, draw_one, sampling_cdf


def test_draws_follow_the_probabilities():
    probs = np.array([0.1, 0.0, 0.6, 0.3])
    u = np.random.default_rng(0).random(50_000)
    cdf = np.broadcast_to(sampling_cdf(probs), (u.size, 4))
    counts = np.bincount(draw(cdf, u), minlength=4)
    assert counts[1] == 0
    assert chisquare(counts[[0, 2, 3]], probs[[0, 2, 3]] * u.size).pvalue > 1e-4


def test_a_trailing_zero_probability_category_is_never_drawn_despite_rounding():
    # The cumulative sum of the first ten is 0.9999999999999999 < 1: the largest uniform below
    # 1 lies above it and would draw the last, impossible category, had the CDF not been set
    # to 1 from the last positive category on (pinning only the last entry is not enough).
    probs = np.array([0.1] * 10 + [0.0])
    assert np.cumsum(probs)[-2] < 1.0
    cdf = sampling_cdf(probs)
    assert cdf[-1] == 1.0 and draw(cdf[None, :], np.array([np.nextafter(1.0, 0.0)]))[0] == 9


def test_the_category_axis_can_come_first_and_the_scalar_form_agrees():
    rng = np.random.default_rng(1)
    cdf = sampling_cdf(rng.dirichlet(np.ones(7), size=500))  # (N, C)
    u = rng.random(500)
    rows = draw(cdf, u)
    np.testing.assert_array_equal(draw(np.ascontiguousarray(cdf.T), u, axis=0), rows)
    assert [draw_one(c.tolist(), x) for c, x in zip(cdf, u, strict=True)] == rows.tolist()
