"""Simulated or logged exercises as padded arrays, and their conversions.

:class:`Episodes` holds E exercises padded to the horizon H = 5K moves: the MDP state, the
assistance level and the patient action of every move. It is the one place where episodes,
session logs (:mod:`caresser_gym.records.logs`) and :class:`irl.Demonstrations` meet:
:meth:`Episodes.to_log` writes simulated episodes in the session-log schema,
:meth:`Episodes.from_log` reads therapist demonstrations or robot sessions back, and
:meth:`Episodes.demonstrations` hands them to :func:`irl.mce_irl`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pandas as pd

from caresser_gym.records.logs import LogSource, make_log, session_log
from caresser_gym.task.exercise import (
    DEFAULT_MAX_ATTEMPTS,
    DEFAULT_N_LEVELS,
    DEFAULT_TIMEOUT,
    ES_NAMES,
    PA_NAMES,
    PA_TO_OUTCOME,
    TASK_LENGTH,
    Outcome,
    PatientAction,
    level_names,
)
from caresser_gym.task.mdp import StateLayout


class Episodes(NamedTuple):
    """Exercises, simulated or logged, padded to the horizon H = 5K moves.

    Shapes: E episodes, H moves, L levels. Padding steps have ``mask = False``, state and
    next state terminal, action 0 and patient action -1.
    """

    states: np.ndarray
    """(E, H) MDP state before each move."""
    actions: np.ndarray
    """(E, H) assistance level given before the move."""
    next_states: np.ndarray
    """(E, H) MDP state after the move."""
    patient_actions: np.ndarray
    """(E, H) the patient's action PA (0..6: outcome and reaction-time bin, Table 2), -1 on
    padding; ``PA_TO_OUTCOME`` collapses it to the 3-way :class:`Outcome`."""
    mask: np.ndarray
    """(E, H) True for real moves."""
    therapist_placed: np.ndarray
    """(E, H) True where the move's failure made the therapist place the token."""
    n_levels: int

    @property
    def n_episodes(self) -> int:
        return self.states.shape[0]

    @property
    def attempts(self) -> np.ndarray:
        """(E,) moves per exercise (the score)."""
        return self.mask.sum(axis=1)

    @property
    def mistakes(self) -> np.ndarray:
        """(E,) wrong moves per exercise."""
        return self._count(Outcome.WRONG)

    @property
    def timeouts(self) -> np.ndarray:
        """(E,) timeouts per exercise."""
        return self._count(Outcome.TIMEOUT)

    @property
    def tokens_by_therapist(self) -> np.ndarray:
        """(E,) tokens the therapist placed after the attempt limit."""
        return self.therapist_placed.sum(axis=1)

    @property
    def level_counts(self) -> np.ndarray:
        """(E, L) how often each assistance level was given."""
        one_hot = self.actions[..., None] == np.arange(self.n_levels)
        return (one_hot & self.mask[..., None]).sum(axis=1)

    def _count(self, outcome: Outcome) -> np.ndarray:
        collapsed = np.where(self.mask, PA_TO_OUTCOME[np.maximum(self.patient_actions, 0)], -1)
        return (collapsed == outcome).sum(axis=1)

    def to_log(
        self,
        rng: np.random.Generator,
        *,
        first_session: int = 0,
        timeout: float = DEFAULT_TIMEOUT,
    ) -> pd.DataFrame:
        """One session log per episode (sessions numbered from ``first_session``).

        Reaction times are drawn uniformly within each move's bin (a timeout takes exactly
        ``timeout``); the time from picking to placing a token is drawn in 1..4 s (0 for a
        timeout), since the networks do not model it. Times are in seconds, to the millisecond.
        """
        layout = StateLayout((self.states.shape[1]) // TASK_LENGTH)
        episode, step = np.nonzero(self.mask)
        state, pa = self.states[episode, step], self.patient_actions[episode, step]
        is_timeout = pa == PatientAction.TIMEOUT
        rt_bin = np.where(is_timeout, 3, pa % 3)
        # Times are logged to the millisecond and kept inside their bin [low, high): rounded
        # down, but never below the bin's first whole millisecond.
        low = np.ceil(rt_bin * timeout / 3 * 1000) / 1000
        drawn = np.floor((rt_bin + rng.random(len(pa))) * timeout / 3 * 1000) / 1000
        reaction = np.where(is_timeout, timeout, np.maximum(drawn, low))
        elapsed = np.where(is_timeout, 0.0, np.floor(rng.uniform(1.0, 4.0, len(pa)) * 1000) / 1000)
        levels = np.array(level_names(self.n_levels))
        return make_log(
            {
                "session": first_session + int(e),
                "step": int(t),
                "token": int(layout.tokens[s]),
                "exercise_state": ES_NAMES[layout.es[s]],
                "attempt": int(layout.attempt[s]),
                "assistance": levels[a],
                "outcome": PA_NAMES[p],
                "reaction_time": float(r),
                "elapsed_time": float(el),
            }
            for e, t, s, a, p, r, el in zip(
                episode,
                step,
                state,
                self.actions[episode, step],
                pa,
                reaction,
                elapsed,
                strict=True,
            )
        )

    @classmethod
    def from_log(
        cls,
        log: LogSource,
        *,
        n_levels: int = DEFAULT_N_LEVELS,
        max_attempts: int = DEFAULT_MAX_ATTEMPTS,
    ) -> Episodes:
        """Episodes from a session log (one episode per session), e.g. therapist demonstrations.

        The previous outcome of a session's first move is "correct" (nothing failed yet), as
        in the MDP's start state; a session that stopped early is an episode that never
        reaches the terminal state. Episodes are in the order of their session numbers.

        Args:
            log: a :class:`caresser_gym.records.logs.SessionLog`, or a DataFrame or CSV file
                (validated here).
            n_levels, max_attempts: L and K of the log.
        """
        moves = session_log(log, n_levels=n_levels, max_attempts=max_attempts)
        layout = StateLayout(max_attempts)
        sessions, episode = np.unique(moves.session, return_inverse=True)
        first = np.r_[True, episode[1:] != episode[:-1]]
        step = np.arange(len(episode)) - np.flatnonzero(first)[np.cumsum(first) - 1]
        previous = np.where(first, int(Outcome.CORRECT), np.r_[0, PA_TO_OUTCOME[moves.pa[:-1]]])
        states = layout.encode(moves.token, moves.att + 1, previous)
        next_states = layout.next_state[states, moves.pa]
        shape = (len(sessions), layout.horizon)
        arrays = {
            "states": np.full(shape, layout.terminal),
            "actions": np.zeros(shape, dtype=np.int64),
            "next_states": np.full(shape, layout.terminal),
            "patient_actions": np.full(shape, -1),
            "mask": np.zeros(shape, dtype=bool),
            "therapist_placed": np.zeros(shape, dtype=bool),
        }
        index = (episode, step)
        arrays["states"][index], arrays["actions"][index] = states, moves.tab
        arrays["next_states"][index], arrays["patient_actions"][index] = next_states, moves.pa
        arrays["mask"][index] = True
        arrays["therapist_placed"][index] = layout.therapist_placed[states, moves.pa]
        return cls(**arrays, n_levels=n_levels)

    def demonstrations(self):
        """The episodes as :class:`irl.Demonstrations` (states, actions and mask, (E, H) each)."""
        import irl

        return irl.Demonstrations(self.states, self.actions, self.mask)

    def concatenate(self, other: Episodes) -> Episodes:
        """These episodes followed by ``other``'s (same L and horizon)."""
        if other.n_levels != self.n_levels or other.states.shape[1] != self.states.shape[1]:
            raise ValueError("cannot concatenate episodes of different shapes")
        return Episodes(
            *(np.concatenate([a, b]) for a, b in zip(self[:-1], other[:-1], strict=True)),
            n_levels=self.n_levels,
        )
