"""The paper's evaluation measures (Sect. 8.3), as pure functions over arrays.

* :func:`action_match` (Eq. 2) and :func:`action_match_matrix` (Fig. 12): how often two policies
  choose the same action.
* :func:`performance_sd` (Sect. 8.3.4, Fig. 11): each patient's standard deviation of their
  performance over the sessions; lower means the performance was kept more constant.
* :func:`level_distribution` (Fig. 9b): the share of each assistance level.
* :func:`compare_performance` (Fig. 9a): simulated versus actual performance.
* :func:`session_ratings` (Fig. 8): the therapist's mean rating per session.
* :func:`model_distance`: how far a learnt patient network is from the true one.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


def _greedy(policies: np.ndarray, name: str) -> np.ndarray:
    """(N, S) greedy actions from (S,) / (N, S) actions or (S, A) / (N, S, A) Q-values or policies."""
    array = np.asarray(policies)
    if array.dtype.kind in "iu":
        if array.ndim not in (1, 2):
            raise ValueError(
                f"{name}: integer actions must have shape (S,) or (N, S), got {array.shape}"
            )
        return np.atleast_2d(array)
    if array.dtype.kind != "f" or array.ndim not in (2, 3):
        raise ValueError(
            f"{name}: expected integer actions (S,) / (N, S) or values (S, A) / (N, S, A), got {array.dtype} {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} holds NaN or infinite values")
    return (array[None] if array.ndim == 2 else array).argmax(axis=-1)


def action_match(
    policy_x: np.ndarray, policy_y: np.ndarray, states: np.ndarray | None = None
) -> float:
    """Eq. 2: the fraction of (session, state) pairs where two policies pick the same action.

    ``a_match = 1 / (N |S|) sum_r sum_s [argmax_a Q_x^r[s, a] = argmax_a Q_y^r[s, a]]``

    Args:
        policy_x, policy_y: one policy per session, as greedy actions (S,) or (N, S), or as
            Q-values / action probabilities (S, A) or (N, S, A) (argmax taken, first on ties).
        states: optional (S,) boolean mask or index array of the states to compare (e.g. the live,
            reachable ones); default all.

    Returns:
        A number in [0, 1].
    """
    x, y = _greedy(policy_x, "policy_x"), _greedy(policy_y, "policy_y")
    if x.shape != y.shape:
        raise ValueError(
            f"policies must cover the same sessions and states, got {x.shape} and {y.shape}"
        )
    if states is not None:
        states = np.asarray(states)
        x, y = x[:, states], y[:, states]
        if x.shape[1] == 0:
            raise ValueError("states selects no state to compare")
    return float(np.mean(x == y))


def action_match_matrix(
    policies: list[np.ndarray] | np.ndarray, states: np.ndarray | None = None
) -> np.ndarray:
    """Fig. 12: the (P, P) matrix of :func:`action_match` between every pair of P patients.

    Args:
        policies: per patient, their policies over the sessions (any form :func:`action_match`
            accepts); all of the same shape.
    """
    count = len(policies)
    matrix = np.ones((count, count))
    for i in range(count):
        for j in range(i + 1, count):
            matrix[i, j] = matrix[j, i] = action_match(policies[i], policies[j], states)
    return matrix


def performance_sd(scores: np.ndarray) -> np.ndarray:
    """Sect. 8.3.4: each patient's sample standard deviation of performance over sessions.

    Args:
        scores: (P, N) performance (e.g. attempts per exercise) of P patients in N >= 2 sessions.

    Returns:
        (P,) standard deviations (ddof = 1).
    """
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim != 2 or scores.shape[1] < 2:
        raise ValueError(
            f"scores must have shape (patients, sessions) with >= 2 sessions, got {scores.shape}"
        )
    if not np.all(np.isfinite(scores)):
        raise ValueError("scores hold NaN or infinite values")
    return scores.std(axis=1, ddof=1)


def level_distribution(levels: np.ndarray, n_levels: int) -> np.ndarray:
    """Fig. 9b: the share (L,) of each assistance level among the given actions."""
    levels = np.asarray(levels).ravel()
    if levels.size == 0:
        raise ValueError("level_distribution needs at least one action")
    if levels.dtype.kind not in "iu" or levels.min() < 0 or levels.max() >= n_levels:
        raise ValueError(
            f"levels must be integers in 0..{n_levels - 1}, got {levels.min()}..{levels.max()}"
        )
    return np.bincount(levels, minlength=n_levels) / levels.size


class PerformanceComparison(NamedTuple):
    """Means and SDs of two sets of scores, their difference and Cohen's d."""

    mean_a: float
    sd_a: float
    mean_b: float
    sd_b: float
    difference: float
    cohens_d: float


def compare_performance(scores_a: np.ndarray, scores_b: np.ndarray) -> PerformanceComparison:
    """Fig. 9a: compare e.g. simulated (GOAL) with actual (robot) attempts per session.

    ``difference`` is ``mean_a - mean_b``; ``cohens_d`` divides it by the pooled SD (0 when
    both sets are constant).
    """
    a, b = (np.asarray(s, dtype=np.float64).ravel() for s in (scores_a, scores_b))
    if a.size < 2 or b.size < 2:
        raise ValueError("compare_performance needs at least two scores on each side")
    pooled = np.sqrt(
        ((a.size - 1) * a.var(ddof=1) + (b.size - 1) * b.var(ddof=1)) / (a.size + b.size - 2)
    )
    diff = float(a.mean() - b.mean())
    return PerformanceComparison(
        float(a.mean()),
        float(a.std(ddof=1)),
        float(b.mean()),
        float(b.std(ddof=1)),
        diff,
        diff / pooled if pooled > 0 else 0.0,
    )


def session_ratings(ratings: np.ndarray) -> np.ndarray:
    """Fig. 8: the mean rating per session over patients.

    Args:
        ratings: (P, N) each patient's mean rating (1..5) of the robot in each session.

    Returns:
        (N,) means over patients.
    """
    ratings = np.asarray(ratings, dtype=np.float64)
    if ratings.ndim != 2:
        raise ValueError(f"ratings must have shape (patients, sessions), got {ratings.shape}")
    if np.any((ratings < 1) | (ratings > 5)):
        raise ValueError("ratings must lie in 1..5")
    return ratings.mean(axis=0)


def model_distance(table_a: np.ndarray, table_b: np.ndarray) -> float:
    """Mean total-variation distance between two compiled ``P(PA | TAB, ES, ATT)`` tables.

    Args:
        table_a, table_b: (L, 3, K, 7) tables (:func:`caresser_gym.bn.patient_outcome_table`).

    Returns:
        ``mean over (TAB, ES, ATT) of 1/2 sum_PA |a - b|``, in [0, 1]; 0 for identical patients.
    """
    a, b = np.asarray(table_a, dtype=np.float64), np.asarray(table_b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 4:
        raise ValueError(f"tables must both have shape (L, 3, K, 7), got {a.shape} and {b.shape}")
    return float(0.5 * np.abs(a - b).sum(axis=-1).mean())
