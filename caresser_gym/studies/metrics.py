"""The paper's evaluation measures (Sect. 8.3), as pure functions over arrays.

* :func:`action_match_matrix` (Fig. 12): how often two patients' policies choose the same
  action (:func:`caresser_gym.learning.evaluation.action_match`, Eq. 2, for every pair).
* :func:`performance_sd` (Sect. 8.3.4, Fig. 11): each patient's standard deviation of their
  performance over the sessions; lower means the performance was kept more constant.
* :func:`level_distribution` (Fig. 9b): the share of each assistance level.
* :func:`compare_performance` (Fig. 9a): simulated versus actual performance.
* :func:`session_ratings` (Fig. 8): the therapist's mean rating per session.
* :func:`model_distance`: how far a learnt patient network is from the true one.
* :func:`expected_visits`: a policy's exact expected visits of each state in one exercise.
* :func:`paper_policy`: a policy on this project's token-count states moved onto the paper's
  36-state layout (27 of them reachable), for Eq. 2 and Fig. 12 as the paper computed them.
* :func:`visit_agreement`: the probability of playing a preferred level, weighted by visits.
* :func:`study_measures`: every measure of one replication of the study (Sect. 8.3, Figs. 8-12
  and the counterfactual ones), from its session tables.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from caresser_gym.learning.evaluation import action_match
from caresser_gym.task.mdp import ExerciseMDP, StateLayout
from caresser_gym.task.timing import N_MOMENTS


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


def expected_visits(outcome_table: np.ndarray, policy: np.ndarray) -> np.ndarray:
    """(S,) a policy's exact expected visits of each live state in one exercise (0 in the
    terminal state), through :func:`irl.occupancy_measures` on the exact MDP.

    Args:
        outcome_table: (L, 3, K, 7) the true patient's P(PA | TAB, ES, ATT).
        policy: (S, L) action probabilities, or (S, 3 L) timed ones (a level and a moment,
            :mod:`caresser_gym.task.timing`: the visits on the patient's timed dynamics).
    """
    import irl
    from caresser_gym.learning.policy import irl_mdp

    table = np.asarray(outcome_table, dtype=np.float64)
    policy = np.asarray(policy, dtype=np.float64)
    timed = policy.ndim == 2 and policy.shape[1] == N_MOMENTS * table.shape[0]
    mdp = ExerciseMDP.from_outcome_table(table, timing=timed)
    if policy.shape != (mdp.n_states, mdp.n_actions):
        raise ValueError(
            f"policy must have shape (S, L) = {(mdp.n_states, table.shape[0])} or (S, 3 L), "
            f"got {policy.shape}"
        )
    visits = np.array(irl.occupancy_measures(irl_mdp(mdp), policy).state, dtype=np.float64)
    visits[mdp.layout.terminal] = 0.0
    return visits


def paper_states(layout: StateLayout) -> np.ndarray:
    """The paper's states that some exercise can visit: the indices (27 for K = 4) of the
    36-state layout (:attr:`StateLayout.paper_index`) onto which a reachable state maps."""
    return np.unique(layout.paper_index[layout.reachable])


UNVISITED_WEIGHT = 1e-6
"""The weight of a token-count state that a policy never visits, in :func:`paper_policy`:
small enough never to outvote a visited state, so that a paper state nobody visits takes the
majority level of its token-count states."""


def paper_policy(
    levels: np.ndarray, visits: np.ndarray, layout: StateLayout, n_levels: int
) -> np.ndarray:
    """A policy moved onto the paper's 36-state layout, for Eq. 2 and Fig. 12.

    The paper's state (exercise state, attempt, previous outcome) gathers one or two of this
    project's token-count states (the exercise state is a function of the tokens placed). In
    each reachable paper state the aggregated policy takes the level with the largest total
    expected visits among its token-count states (each unvisited one counting
    :data:`UNVISITED_WEIGHT`, so an unvisited paper state takes the majority); ties go to the
    lowest level.

    Args:
        levels: (S,) the policy's level in every state of ``layout``.
        visits: (S,) its expected visits (:func:`expected_visits`).
        layout: the token-count layout.
        n_levels: L.

    Returns:
        (n_paper_states,) the level in each paper state, -1 in the unreachable ones and in the
        terminal state.
    """
    levels, visits = np.asarray(levels), np.asarray(visits, dtype=np.float64)
    if levels.shape != (layout.n_states,) or visits.shape != (layout.n_states,):
        raise ValueError(
            f"levels and visits must have shape ({layout.n_states},), got {levels.shape} and "
            f"{visits.shape}"
        )
    if levels.dtype.kind not in "iu" or levels.min() < 0 or levels.max() >= n_levels:
        raise ValueError(f"levels must be integers in 0..{n_levels - 1}")
    if not np.all(np.isfinite(visits)) or np.any(visits < 0):
        raise ValueError("visits must be finite and non-negative")
    live = np.flatnonzero(layout.reachable)
    votes = np.zeros((layout.n_paper_states, n_levels))
    np.add.at(votes, (layout.paper_index[live], levels[live]), visits[live] + UNVISITED_WEIGHT)
    out = np.full(layout.n_paper_states, -1)
    reachable = paper_states(layout)
    out[reachable] = votes[reachable].argmax(axis=1)
    return out


def visit_agreement(policy: np.ndarray, preferred: np.ndarray, visits: np.ndarray) -> float:
    """The probability that the policy plays the preferred level, weighted by visits.

    ``sum_s visits[s] pi(preferred[s] | s) / sum_s visits[s]``: the share of an exercise's
    moves at the preferred level, in expectation.

    Args:
        policy: (S, L) action probabilities; preferred: (S,) levels; visits: (S,).
    """
    policy, visits = np.asarray(policy, dtype=np.float64), np.asarray(visits, dtype=np.float64)
    preferred = np.asarray(preferred)
    if policy.ndim != 2 or preferred.shape != policy.shape[:1] or visits.shape != preferred.shape:
        raise ValueError(
            f"policy (S, L), preferred (S,) and visits (S,) disagree: {policy.shape}, "
            f"{preferred.shape}, {visits.shape}"
        )
    total = visits.sum()
    if not total > 0:
        raise ValueError("visits must have a positive total")
    return float(visits @ policy[np.arange(len(preferred)), preferred] / total)


def mean_off_diagonal(matrix: np.ndarray) -> float:
    """The mean of a (P, P) matrix off its diagonal (Fig. 12: the mean match between two
    different patients; lower is more personalised); NaN for P < 2."""
    matrix = np.asarray(matrix, dtype=np.float64)
    if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1]:
        raise ValueError(f"matrix must be square, got shape {matrix.shape}")
    if len(matrix) < 2:
        return math.nan
    return float(matrix[~np.eye(len(matrix), dtype=bool)].mean())


PAPER_MEASURES = {
    "therapist_mean_attempts": 11.55,
    "robot_mean_attempts": 9.42,
    "goal_mean_attempts": 10.68,
    "therapist_sd": 2.34,
    "robot_sd": 1.73,
    **{f"rating_S{k + 1}": v for k, v in enumerate([3.51, 4.13, 4.38, 4.46, 4.78, 4.77])},
    **{
        f"robot_share_lev_{k}": v
        for k, v in enumerate([0.234, 0.135, 0.287, 0.165, 0.090, 0.044, 0.044])
    },
    **{
        f"therapist_share_lev_{k}": v
        for k, v in enumerate([0.199, 0.125, 0.261, 0.199, 0.120, 0.059, 0.034])
    },
}
"""The paper's reported measures (Sect. 7.4, 8.3; Figs. 8, 9b, 11) by :func:`study_measures`
name."""


def _session_matrix(frame: pd.DataFrame, column: str) -> np.ndarray:
    """(P, N) one column of a per-patient, per-session table."""
    return frame.pivot(index="patient", columns="session", values=column).to_numpy(np.float64)


def _match(levels: np.ndarray, states: np.ndarray) -> float:
    """Eq. 2's mean between-patient match of (P, N, S') policies on the given states."""
    return mean_off_diagonal(action_match_matrix(list(levels[:, :, states])))


def study_measures(
    therapist: pd.DataFrame,
    sessions: pd.DataFrame,
    therapist_levels: np.ndarray,
    therapist_visits: np.ndarray,
    robot_levels: np.ndarray,
    robot_visits: np.ndarray,
    layout: StateLayout,
    n_levels: int,
) -> dict[str, float]:
    """Every measure of one replication of the study, for one way of running the robot.

    Args:
        therapist: one row per patient x therapist session (columns ``patient``, ``session``,
            ``attempts``, ``mean_level``, ``demo_agreement``, ``lev_0`` .. ``lev_{L-1}``).
        sessions: one row per patient x robot session (columns ``patient``, ``session``,
            ``attempts``, ``goal_mean``, ``rating``, ``agreement``, ``agreement_paper``,
            ``agreement_visit``, ``distance``, ``mode``, ``epsilon``, ``validated``,
            ``mean_level``, ``lev_*``; optionally ``irl_converged``).
        therapist_levels, therapist_visits: (P, N, S) Fig. 12a's policies (the therapist
            network's preferred level after each therapist session) and their expected visits.
        robot_levels, robot_visits: (P, N, S) the robot's greedy policies of each session and
            their expected visits on the true patient of that session.
        layout: the token-count layout; n_levels: L.

    Returns:
        Name -> value (NaN where undefined, e.g. the validation rate of a loop that never
        reshapes). Means over patients of: attempts (therapist, robot, GOAL), per-patient SD
        (Fig. 11), rating, agreement with the preference (on the 43 reachable token-count states,
        on the 27 reachable paper states, and visit-weighted), model distance and attempts per
        robot session ``S1..SN``; each level's share (Fig. 9b); the tracker's modes, epsilon
        and validation; and Eq. 2's mean between-patient match (Fig. 12) on both layouts.
    """
    t = therapist.sort_values(["patient", "session"])
    s = sessions.sort_values(["patient", "session"])
    t_attempts, r_attempts = _session_matrix(t, "attempts"), _session_matrix(s, "attempts")
    reshaping = s["mode"] != "neutral"
    m: dict[str, float] = {
        "therapist_mean_attempts": t_attempts.mean(),
        "robot_mean_attempts": r_attempts.mean(),
        "goal_mean_attempts": s["goal_mean"].mean(),
        "therapist_sd": performance_sd(t_attempts).mean(),
        "robot_sd": performance_sd(r_attempts).mean(),
        "therapist_mean_level": t["mean_level"].mean(),
        "robot_mean_level": s["mean_level"].mean(),
        "demo_agreement": t["demo_agreement"].mean(),
        "share_help": float((s["mode"] == "help").mean()),
        "share_challenge": float((s["mode"] == "challenge").mean()),
        "validation_rate": s.loc[reshaping, "validated"].mean() if reshaping.any() else math.nan,
        "mean_epsilon": s.loc[reshaping, "epsilon"].mean() if reshaping.any() else math.nan,
    }
    if "irl_converged" in s:
        m["irl_convergence_rate"] = s["irl_converged"].mean()
    per_session = ("rating", "agreement", "agreement_paper", "agreement_visit", "distance")
    for k, group in s.groupby("session"):
        for column in (*per_session, "attempts"):
            m[f"{column}_S{k}"] = group[column].mean()
    first, last = s["session"].min(), s["session"].max()
    for column in ("agreement", "distance", "rating"):
        m[f"{column}_change"] = m[f"{column}_S{last}"] - m[f"{column}_S{first}"]
    for who, frame in (("robot", s), ("therapist", t)):
        counts = frame[[f"lev_{k}" for k in range(n_levels)]].to_numpy(np.float64).sum(axis=0)
        for k, share in enumerate(counts / counts.sum()):
            m[f"{who}_share_lev_{k}"] = share
    live, paper = np.flatnonzero(layout.reachable), paper_states(layout)
    for who, levels, visits in (
        ("robot", robot_levels, robot_visits),
        ("therapist", therapist_levels, therapist_visits),
    ):
        m[f"eq2_{who}_43"] = _match(np.asarray(levels), live)
        on_paper = np.array(
            [
                [paper_policy(lv, vs, layout, n_levels) for lv, vs in zip(lp, vp, strict=True)]
                for lp, vp in zip(levels, visits, strict=True)
            ]
        )
        m[f"eq2_{who}_27"] = _match(on_paper, paper)
    return {name: float(value) for name, value in m.items()}


def hypothesis_tables(therapist: pd.DataFrame, sessions: pd.DataFrame) -> dict[str, dict[str, Any]]:
    """The paper's tests H1, H3, H4, H5 on one replication (:mod:`caresser_gym.stats`).

    H3 includes time of day when the therapist table has a ``morning`` column.
    """
    from caresser_gym import stats

    t = therapist.sort_values(["patient", "session"])
    s = sessions.sort_values(["patient", "session"])
    t_attempts, r_attempts = _session_matrix(t, "attempts"), _session_matrix(s, "attempts")
    morning = t.groupby("patient")["morning"].first().to_numpy() if "morning" in t else None
    return {
        "H1": stats.h1_ratings(_session_matrix(s, "rating")),
        "H3": stats.h3_therapist_type(t_attempts.mean(1), r_attempts.mean(1), morning),
        "H4": stats.h4_simulator(_session_matrix(s, "goal_mean").mean(1), r_attempts.mean(1)),
        "H5": stats.h5_stability(performance_sd(t_attempts), performance_sd(r_attempts)),
    }
