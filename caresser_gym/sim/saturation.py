"""The performance tracker's saturation (Sect. 10, the first developmental limitation).

GOAL's tracker (:func:`caresser_gym.sim.goal.tracker_mode`) can only move the assistance: it
challenges a patient who scores better than expected (fewer attempts than ``m_s - thr``) with
less help and helps one who scores worse with more. The paper names where that ends: "we can
end up in a situation in which the robot therapist does not provide any help (lev_0) and the
patient still performs much better than expected. The same can happen when the patient
performs much worse than expected." This module detects it in a sequence of played sessions:

* **too easy**: the tracker asks to challenge (``c_s < m_s - thr``) although at least
  ``min_share`` of the session's moves were already at lev_0, the least assistance;
* **too hard**: the tracker asks to help (``c_s > m_s + thr``) although at least ``min_share``
  of the moves were already at lev_{L-1}, the most assistive level;

for each of the last ``patience`` sessions, in the same direction. Assumption S1: ``min_share``
= 0.5 (most of the session's moves at the end of the scale; 1.0 is the paper's literal "does not
provide any help") and ``patience`` = 1 (one session is enough evidence; the tracker itself
reacts to one session too).

Only the assistance is saturated: the exercise's difficulty is the one lever left, which
:mod:`caresser_gym.loop.adaptation` pulls.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from caresser_gym._checks import check_int, check_number
from caresser_gym.sim.goal import Tracker, tracker_mode

DEFAULT_MIN_SHARE = 0.5
"""S1: the share of a session's moves at the end of the scale that counts as "already there"."""


class Saturation(enum.Enum):
    """Whether the tracker has run out of assistance levels, and in which direction."""

    NONE = "none"
    TOO_EASY = "too_easy"
    TOO_HARD = "too_hard"


class SaturationReport(NamedTuple):
    """What :func:`tracker_saturation` found, for the loop's result and the therapist.

    Attributes:
        state: the saturation of the latest session (NONE unless the last ``patience``
            sessions all saturate in one direction).
        mode: the tracker's mode after the latest session.
        score: c_s, the latest session's attempts.
        target: m_s.
        threshold: thr.
        extreme_share: the share of the latest session's moves at the level the tracker
            cannot pass (lev_0 when it challenges, lev_{L-1} when it helps; 0 when neutral).
        sessions: how many sessions in a row, back from the latest, saturate in its direction.
        message: the finding in words.
    """

    state: Saturation
    mode: Tracker
    score: float
    target: float
    threshold: float
    extreme_share: float
    sessions: int
    message: str

    @property
    def saturated(self) -> bool:
        return self.state is not Saturation.NONE

    def to_dict(self) -> dict[str, object]:
        return {
            "state": self.state.value,
            "mode": self.mode.value,
            "score": self.score,
            "target": self.target,
            "threshold": self.threshold,
            "extreme_share": self.extreme_share,
            "sessions": self.sessions,
            "message": self.message,
        }


def _session_saturation(
    score: float, levels: np.ndarray, target: float, threshold: float, n_levels: int, share: float
) -> tuple[Saturation, Tracker, float]:
    """One session's (state, tracker mode, share of moves at the extreme level)."""
    mode = tracker_mode(target, score, threshold)
    if mode is Tracker.NEUTRAL or levels.size == 0:
        return Saturation.NONE, mode, 0.0
    extreme = 0 if mode is Tracker.CHALLENGE else n_levels - 1
    at_extreme = float(np.mean(levels == extreme))
    if at_extreme < share:
        return Saturation.NONE, mode, at_extreme
    state = Saturation.TOO_EASY if mode is Tracker.CHALLENGE else Saturation.TOO_HARD
    return state, mode, at_extreme


def tracker_saturation(
    scores: Sequence[float],
    levels: Sequence[np.ndarray],
    *,
    target: float,
    threshold: float,
    n_levels: int,
    min_share: float = DEFAULT_MIN_SHARE,
    patience: int = 1,
) -> SaturationReport:
    """Whether the tracker is saturated after the latest of a patient's sessions.

    Args:
        scores: (R,) the attempts c_s of the sessions so far, in play order (R >= 1).
        levels: R arrays, the (M_r,) assistance levels 0..L-1 given at each move of session r.
        target: m_s, the expected score.
        threshold: thr >= 0.
        n_levels: L.
        min_share: the share of moves at the end of the scale that saturates, in (0, 1].
        patience: sessions in a row that must saturate in one direction (>= 1).

    Returns:
        The :class:`SaturationReport` of the latest session.

    Raises:
        ValueError: no session, ``levels`` of another length than ``scores``, a level outside
            0..L-1, or a bad setting (named).
    """
    check_number("threshold", threshold, low=0)
    check_number("min_share", min_share, low=0, high=1, low_open=True)
    check_int("patience", patience)
    check_int("n_levels", n_levels, minimum=2)
    scores = [float(s) for s in scores]
    if not scores:
        raise ValueError("tracker_saturation needs at least one session's score")
    if len(levels) != len(scores):
        raise ValueError(
            f"levels must hold one array per session ({len(scores)}), got {len(levels)}"
        )
    found = []
    for r, (score, given) in enumerate(zip(scores, levels, strict=True)):
        given = np.asarray(given)
        if given.size and (given.min() < 0 or given.max() >= n_levels):
            raise ValueError(
                f"levels of session {r + 1} must lie in 0..{n_levels - 1}, got "
                f"{given.min()}..{given.max()}"
            )
        found.append(_session_saturation(score, given, target, threshold, n_levels, min_share))
    last, mode, share = found[-1]
    run = 0
    for state, *_ in reversed(found):
        if last is Saturation.NONE or state is not last:
            break
        run += 1
    state = last if run >= patience else Saturation.NONE
    message = _message(state, last, mode, scores[-1], target, threshold, share, run, patience)
    return SaturationReport(
        state, mode, scores[-1], float(target), float(threshold), share, run, message
    )


def _message(
    state: Saturation,
    last: Saturation,
    mode: Tracker,
    score: float,
    target: float,
    threshold: float,
    share: float,
    run: int,
    patience: int,
) -> str:
    where = f"{score:g} attempts against the expected {target:g} +/- {threshold:g}"
    if mode is Tracker.NEUTRAL:
        return f"not saturated: {where}, the tracker is neutral"
    level = "lev_0 (no help)" if mode is Tracker.CHALLENGE else "the most assistive level"
    if last is Saturation.NONE:
        return (
            f"not saturated: {where}, the tracker would {mode.value}, and "
            f"{share:.0%} of the moves were at {level}"
        )
    if state is Saturation.NONE:
        return (
            f"not yet saturated: {where} with {share:.0%} of the moves at {level}, "
            f"{run} session(s) in a row of the {patience} needed"
        )
    better = "better" if state is Saturation.TOO_EASY else "worse"
    return (
        f"{state.value.replace('_', ' ')}: {where}, {better} than expected with {share:.0%} of "
        f"the moves already at {level} ({run} session(s) in a row)"
    )


__all__ = [
    "DEFAULT_MIN_SHARE",
    "Saturation",
    "SaturationReport",
    "tracker_saturation",
]
