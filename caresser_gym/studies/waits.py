"""What the moment of the offer does in the study's robot sessions (the ``timing`` variant).

In a study with the ``timing`` variant (:mod:`caresser_gym.studies.replication`) the virtual
therapist waits before assisting by a :class:`~caresser_gym.sim.goal.TimingRule` on the
patient's true unassisted chances (``docs/design/timing.md``, A8), and every variant's robot
sessions are measured against that rule. A level-only robot (3 L = L: every variant but
``timing``) offers every level at the start of the move: its moment is ``now`` everywhere.

Per robot session (columns of ``sessions.csv``, :func:`session_waits`):

* ``wait_agreement``: the share of the reachable live states where the played policy's most
  likely moment is the therapist's moment that session;
* ``wait_agreement_moves``: the share of the session's moves whose moment is the therapist's
  moment at that move's state;
* ``wait_agreement_model``: the share of the reachable live states where the played policy's
  moment is the one GOAL's therapist demonstrated to it (the timed loop's waits,
  :meth:`~caresser_gym.loop.caresser.Caresser.goal_timing`: the therapist's logged moments,
  the rule on the loop's own patient model where none was logged; for a level-only loop the
  rule on its model): what MCE-IRL learnt, apart from how far those moments are from the true
  ones;
* ``offers_seen``: moves with an assistance offer (a level above lev_0) that the patient saw:
  they had not moved by the moment;
* ``offers_saved``: moves with an assistance offer planned that the patient did not need: they
  moved before its moment, unassisted (0 for a level-only robot).

Per replication (:func:`wait_measures`, study measures): their means over patients and
sessions, the share of the planned offers saved and the mean rating over all robot sessions.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from caresser_gym.records.episodes import Episodes
from caresser_gym.sim.goal import timed_policy
from caresser_gym.task.mdp import StateLayout
from caresser_gym.task.timing import N_MOMENTS, offer_made, split_action

SESSION_COLUMNS = (
    "wait_agreement",
    "wait_agreement_moves",
    "wait_agreement_model",
    "offers_seen",
    "offers_saved",
)
"""The columns :func:`session_waits` adds to a robot session's row."""


def as_timed(probabilities: np.ndarray, n_levels: int) -> np.ndarray:
    """(S, 3 L) a policy's timed action probabilities: a level-only (S, L) policy offers at
    once (moment ``now``), a timed one is returned as it is."""
    probabilities = np.asarray(probabilities, dtype=np.float64)
    if probabilities.shape[1] == N_MOMENTS * n_levels:
        return probabilities
    now = np.zeros(probabilities.shape[0], dtype=np.int64)
    return timed_policy(probabilities, now)


def level_probabilities(probabilities: np.ndarray, n_levels: int) -> np.ndarray:
    """(S, L) the probability of each level, whatever its moment (a level-only policy as it
    is): what the level measures (agreement with the preferred level) judge."""
    timed = as_timed(probabilities, n_levels)
    return timed.reshape(len(timed), N_MOMENTS, n_levels).sum(axis=1)


def policy_moments(probabilities: np.ndarray, n_levels: int) -> np.ndarray:
    """(S,) each state's most likely moment of the offer (the earliest on ties)."""
    timed = as_timed(probabilities, n_levels)
    return timed.reshape(len(timed), N_MOMENTS, n_levels).sum(axis=2).argmax(axis=1)


def session_waits(
    played: Episodes,
    probabilities: np.ndarray,
    therapist_moments: np.ndarray,
    model_moments: np.ndarray,
    layout: StateLayout,
    n_levels: int,
) -> dict[str, float]:
    """The module docstring's per-session columns of one played robot session.

    Args:
        played: the session as timed episodes (``Episodes.from_log(..., timing=True)``: a log
            without waits has every move at moment 0), one episode.
        probabilities: (S, L) or (S, 3 L) the policy the session was played with.
        therapist_moments: (S,) the therapist's moment in every state that session
            (:meth:`~caresser_gym.sim.goal.TimingRule.moments` on the true patient).
        model_moments: (S,) the same rule's moments on the loop's patient model that session.
        layout: the state layout; n_levels: L.
    """
    live = np.flatnonzero(layout.reachable)
    therapist_moments = np.asarray(therapist_moments)
    moments = policy_moments(probabilities, n_levels)[live]
    agreement = np.mean(moments == therapist_moments[live])
    real = played.mask[0]
    level, moment = split_action(played.actions[0, real], n_levels)
    states, pa = played.states[0, real], played.patient_actions[0, real]
    offered = level > 0
    seen = offer_made()[moment, pa]  # (M,) the patient had not moved by the moment
    return {
        "wait_agreement": float(agreement),
        "wait_agreement_moves": float(np.mean(moment == therapist_moments[states])),
        "wait_agreement_model": float(np.mean(moments == np.asarray(model_moments)[live])),
        "offers_seen": int(np.sum(offered & seen)),
        "offers_saved": int(np.sum(offered & ~seen)),
    }


def wait_measures(sessions: pd.DataFrame) -> dict[str, float]:
    """One replication's timing measures of one variant from its robot sessions' rows
    (:data:`SESSION_COLUMNS` and ``rating``): means over patients x sessions; ``share_offers_saved``
    pools the replication's planned offers (NaN where it planned none)."""
    planned = sessions["offers_seen"].sum() + sessions["offers_saved"].sum()
    return {
        **{name: float(sessions[name].mean()) for name in SESSION_COLUMNS},
        "share_offers_saved": float(sessions["offers_saved"].sum() / planned)
        if planned
        else float("nan"),
        "rating_mean": float(sessions["rating"].mean()),
    }


__all__ = [
    "SESSION_COLUMNS",
    "as_timed",
    "level_probabilities",
    "policy_moments",
    "session_waits",
    "wait_measures",
]
