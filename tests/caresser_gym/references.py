"""Helpers shared by test modules (imported by name: ``tests/caresser_gym`` is on the path).

Everything here is written independently of the package's vectorised code: the exercise rules
as plain if / else, the state index as the formula of the mdp docstring, and random patient
networks from Dirichlet draws.
"""

from __future__ import annotations

import numpy as np

from caresser_gym.bn.models import PatientModel, TherapistModel
from caresser_gym.bn.questionnaire import Questionnaire, questionnaire_cpds
from caresser_gym.records.episodes import Episodes

CORRECT, WRONG, TIMEOUT = 0, 1, 2
# The PA states of Table 2 in index order, written out.
PA_STATES = (
    "correct_fast",
    "correct_medium",
    "correct_slow",
    "wrong_fast",
    "wrong_medium",
    "wrong_slow",
    "timeout",
)
# PA index -> collapsed outcome, written out from Table 2: three correct bins, three wrong
# bins, then the timeout.
OUTCOME_OF_PA = (CORRECT, CORRECT, CORRECT, WRONG, WRONG, WRONG, TIMEOUT)
# ES of a token count: 0-1 beginning, 2-3 middle, 4 end.
ES_OF_TOKENS = (0, 0, 1, 1, 2)


def state_index(tokens: int, attempt: int, previous: int, max_attempts: int = 4) -> int:
    """The mdp docstring's formula ``(tokens * K + attempt - 1) * 3 + previous``."""
    return (tokens * max_attempts + attempt - 1) * 3 + previous


def live_states(max_attempts: int = 4):
    """``(index, tokens, attempt, previous)`` of every live state, by nested loops."""
    for tokens in range(5):
        for attempt in range(1, max_attempts + 1):
            for previous in (CORRECT, WRONG, TIMEOUT):
                yield (
                    state_index(tokens, attempt, previous, max_attempts),
                    tokens,
                    attempt,
                    previous,
                )


def reference_move(tokens: int, attempt: int, pa: int, max_attempts: int = 4):
    """``(next state index, therapist placed)`` after patient action ``pa``, by the rules of
    Sect. 3: a correct move places the token; a failure before the last attempt tries again;
    the last allowed failure makes the therapist place the token; five tokens end the game."""
    terminal = 15 * max_attempts
    outcome = OUTCOME_OF_PA[pa]
    if outcome == CORRECT:
        placed_by_therapist, tokens, attempt = False, tokens + 1, 1
    elif attempt == max_attempts:
        placed_by_therapist, tokens, attempt = True, tokens + 1, 1
    else:
        placed_by_therapist, attempt = False, attempt + 1
    if tokens == 5:
        return terminal, placed_by_therapist
    return state_index(tokens, attempt, outcome, max_attempts), placed_by_therapist


def reachable_states(max_attempts: int = 4) -> list[int]:
    """Live states an exercise can visit: attempt 1 after a correct move or a therapist
    placement (only the start for the first token), later attempts after a failure."""
    states = [state_index(0, 1, CORRECT, max_attempts)]
    for tokens in range(5):
        for attempt in range(1, max_attempts + 1):
            for previous in (CORRECT, WRONG, TIMEOUT):
                if attempt == 1 and tokens > 0:
                    states.append(state_index(tokens, 1, previous, max_attempts))
                elif attempt > 1 and previous != CORRECT:
                    states.append(state_index(tokens, attempt, previous, max_attempts))
    return sorted(set(states))


def _dirichlet_cpd(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    columns = rng.dirichlet(np.ones(shape[0]), size=shape[1:])  # (*parents, child)
    return np.moveaxis(np.atleast_2d(columns), -1, 0).reshape(shape)


def random_networks(seed: int, n_levels: int = 7, max_attempts: int = 4):
    """A patient and a therapist network with every CPD a random Dirichlet(1) draw."""
    rng = np.random.default_rng(seed)
    patient = PatientModel(
        tab=_dirichlet_cpd(rng, (n_levels,)),
        pa_given_tab=_dirichlet_cpd(rng, (7, n_levels)),
        att_given_pa=_dirichlet_cpd(rng, (max_attempts, 7)),
        es_given_pa=_dirichlet_cpd(rng, (3, 7)),
    )
    therapist = TherapistModel(
        es=_dirichlet_cpd(rng, (3,)),
        att=_dirichlet_cpd(rng, (max_attempts,)),
        tab_given_es_att=_dirichlet_cpd(rng, (n_levels, 3, max_attempts)),
    )
    return patient, therapist


def scripted_outcome_probs(
    script: dict[tuple[int, int], int], n_levels: int = 3, max_attempts: int = 4
):
    """(S, L, 7) P(PA | s, a) of a patient who plays ``script[(tokens, attempt)]`` (a PA
    index) whatever the level; unscripted states play correct_fast. The terminal row is the
    module's convention (all mass on correct_fast)."""
    n_states = 15 * max_attempts + 1
    probs = np.zeros((n_states, n_levels, 7))
    probs[..., 0] = 1.0
    for index, tokens, attempt, _ in live_states(max_attempts):
        pa = script.get((tokens, attempt), 0)
        probs[index] = 0.0
        probs[index, :, pa] = 1.0
    return probs


def value_iteration(transition: np.ndarray, reward: np.ndarray, *, sweeps: int = 200):
    """Undiscounted Bellman optimality backups ``Q = R + T V``, ``V = max_a Q``.

    The state graph is acyclic apart from the absorbing, zero-reward terminal state, so the
    backups are exact after at most ``horizon + 1`` sweeps; returns ``(V, Q, sweeps used)``.
    """
    value = np.zeros(transition.shape[0])
    for sweep in range(1, sweeps + 1):
        q = reward + transition @ value
        new = q.max(axis=1)
        if np.array_equal(new, value):
            return value, q, sweep
        value = new
    raise AssertionError(f"value iteration did not converge in {sweeps} sweeps")


# --- a scripted patient --------------------------------------------------------------------

SCRIPT = {
    (0, 1): 3,
    (0, 2): 3,
    (0, 3): 3,
    (0, 4): 3,  # wrong_fast x 4
    (1, 1): 6,
    (1, 2): 2,  # timeout, correct_slow
    (2, 1): 4,
    (2, 2): 1,  # wrong_medium, correct_medium
    (3, 1): 0,  # correct_fast
    (4, 1): 5,
    (4, 2): 6,
    (4, 3): 0,  # wrong_slow, timeout, correct_fast
}


SCRIPTED_MOVES = [
    (state_index(0, 1, 0), 0, 3, state_index(0, 2, 1)),
    (state_index(0, 2, 1), 1, 3, state_index(0, 3, 1)),
    (state_index(0, 3, 1), 2, 3, state_index(0, 4, 1)),
    (state_index(0, 4, 1), 3, 3, state_index(1, 1, 1)),  # the therapist places token 0
    (state_index(1, 1, 1), 0, 6, state_index(1, 2, 2)),
    (state_index(1, 2, 2), 1, 2, state_index(2, 1, 0)),
    (state_index(2, 1, 0), 0, 4, state_index(2, 2, 1)),
    (state_index(2, 2, 1), 1, 1, state_index(3, 1, 0)),
    (state_index(3, 1, 0), 0, 0, state_index(4, 1, 0)),
    (state_index(4, 1, 0), 0, 5, state_index(4, 2, 1)),
    (state_index(4, 2, 1), 1, 6, state_index(4, 3, 2)),
    (state_index(4, 3, 2), 2, 0, 60),
]


def attempt_policy(n_levels: int = 4) -> np.ndarray:
    """(S, L) deterministic: level = attempt - 1."""
    attempt = [attempt for _, _, attempt, _ in live_states()] + [1]  # the terminal state last
    return np.eye(n_levels)[np.minimum(np.array(attempt) - 1, n_levels - 1)]


def scripted_episodes_by_hand(n_episodes: int, n_levels: int = 4) -> Episodes:
    """``n_episodes`` copies of ``SCRIPTED_MOVES`` under ``attempt_policy``, padded to 20 moves
    by hand (terminal state 60, level 0, PA -1)."""
    horizon, n = 20, len(SCRIPTED_MOVES)
    states = np.full((n_episodes, horizon), 60)
    actions = np.zeros((n_episodes, horizon), dtype=np.int64)
    next_states = np.full((n_episodes, horizon), 60)
    patient_actions = np.full((n_episodes, horizon), -1)
    mask = np.zeros((n_episodes, horizon), dtype=bool)
    placed = np.zeros((n_episodes, horizon), dtype=bool)
    for t, (s, a, pa, s_next) in enumerate(SCRIPTED_MOVES):
        states[:, t], actions[:, t], patient_actions[:, t], next_states[:, t] = s, a, pa, s_next
    mask[:, :n] = True
    placed[:, 3] = True  # the fourth failure on token 0
    return Episodes(states, actions, next_states, patient_actions, mask, placed, n_levels)


def scripted_log(moves: str, *, session: int = 0, level: str = "lev_2"):
    """A session log of moves written as letters, C correct, W wrong, T timeout, applied by
    ``reference_move``'s rules (K = 4) with the same assistance level before every move."""
    import pandas as pd

    code = {"C": 0, "W": 3, "T": 6}  # correct_fast, wrong_fast, timeout
    rows, tokens, attempt = [], 0, 1
    for step, letter in enumerate(moves):
        pa = code[letter]
        rows.append(
            {
                "session": session,
                "step": step,
                "token": tokens,
                "exercise_state": ("beginning", "middle", "end")[ES_OF_TOKENS[tokens]],
                "attempt": attempt,
                "assistance": level,
                "outcome": PA_STATES[pa],
                "reaction_time": 15.0 if letter == "T" else 2.0,
                "elapsed_time": 0.0 if letter == "T" else 1.0,
            }
        )
        if OUTCOME_OF_PA[pa] == CORRECT or attempt == 4:
            tokens, attempt = tokens + 1, 1
        else:
            attempt += 1
    return pd.DataFrame(rows)


def hand_results() -> dict:
    """Two patients, six therapist and two robot sessions, eight levels (one beyond Table 1)."""
    return {
        "patients": ["a", "b"],
        "therapist_attempts": [[10, 12, 11, 9, 13, 11], [8, 8, 9, 10, 7, 8]],
        "robot_attempts": [[9, 11], [7, 9]],
        "goal_attempts": [[10.5, 10.0], [8.0, 8.5]],
        "ratings": [[4.0, 5.0], [3.0, 4.5]],
        "therapist_sd": [1.4, 1.0],
        "robot_sd": [1.2, 1.6],
        "level_shares": [[0.125] * 8, [0.5, 0.5, 0, 0, 0, 0, 0, 0]],
        "therapist_match": [[1.0, 0.5], [0.5, 1.0]],
        "robot_match": [[1.0, 0.25], [0.25, 1.0]],
    }


def uniform_policy(mdp) -> np.ndarray:
    """(S, A) every level equally likely in every state."""
    return np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)


def helpful_patient():
    """A patient who mostly fails up to lev_3 and mostly succeeds from lev_4 on, with a
    therapist whose most likely level is always lev_3: help's epsilon sets the score, from
    about 17 attempts (epsilon 0) to about 5.5 (epsilon 1)."""
    questionnaire = Questionnaire(
        correct_at_attempt=[3, 3, 3, 3],
        correct_at_state=[3, 3, 3],
        correct_after_level=[0.5, 0.5, 0.5, 0.5, 4.5, 4.5, 4.5],
        offer_level=[[0, 1, 3, 5, 3, 1, 0]] * 4,
    )
    return questionnaire_cpds(questionnaire)


def outgrowing_patient(folder):
    """A patient folder (questionnaire, six therapist sessions, truth/) of a patient who
    outgrows their exercise: a therapist who gives lev_0 almost everywhere (he deems the
    patient able) and a patient of middling ability who improves by 0.4 logits a session, so
    that the robot sessions beat m_s with no help (exercise adaptation's tests; seed 1 is
    one where they do)."""
    from caresser_gym.patients.virtual import (
        VirtualPatient,
        VirtualTherapist,
        true_patient,
        true_therapist,
        write_study_folder,
    )

    rng = np.random.default_rng(1)
    patient = VirtualPatient(
        model=true_patient(rng, ability=0.5),
        drift=0.4,
        name="outgrowing",
        rule="sort_descending_odd",
        digits=3,
    )
    therapist = VirtualTherapist(true_therapist(rng, 0.97))
    return write_study_folder(folder, patient, therapist, rng)
