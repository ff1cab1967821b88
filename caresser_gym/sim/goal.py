"""GOAL, the patient-specific simulator (Sect. 5.2, Alg. 2).

GOAL plays N epochs x M runs of the exercise between a simulated therapist and a simulated
patient. At each move the therapist's level comes from the therapist network at (ES, ATT),
reshaped by the performance tracker; the patient's action comes from the patient network's
``P(PA | TAB, ES, ATT)``; the exercise rules give the next state.

The performance tracker (Sect. 5.2). The score of an exercise is its number of attempts
(patient moves, 5..5K; fewer is better, as in Sect. 8.3). With ``m_s`` the patient's average
score with the human therapist, ``c_s`` the current score and ``thr`` a threshold::

    |m_s - c_s| <= thr        -> neutral:   the network's most likely level
    c_s < m_s - thr (better)  -> challenge: with probability epsilon one level less assistive
    c_s > m_s + thr (worse)   -> help:      with probability epsilon one level more assistive

The validation loop (Sect. 5.2, last paragraph). The simulation should reproduce the expected
performance ``m_s``: an episode meets it when its score is within ``thr`` of ``m_s``, and at
least ``n`` episodes must do so. Otherwise GOAL reruns with another epsilon, moving it by
bisection in the direction that brings the mean score toward ``m_s``, for a bounded number of
retries; :class:`ValidationReport` says what was tried and whether it succeeded.

Everything is vectorised over episodes in numpy: one array operation per move for all
episodes at once, tables compiled from the networks beforehand, no pgmpy call in the loop.
Departures from Alg. 2, as in the reference notes: the patient's action is sampled
(``patient_argmax=True`` restores the argmax of Alg. 2 line 28, which makes every rollout of a
state identical), and the state carries the tokens placed (see :mod:`caresser_gym.task.mdp`).
"""

from __future__ import annotations

import dataclasses
import enum

import numpy as np

from caresser_gym._checks import check_int, check_number
from caresser_gym._sampling import draw, sampling_cdf
from caresser_gym.bn.inference import (
    patient_outcome_table,
    preferred_levels,
    therapist_level_table,
)
from caresser_gym.bn.models import PatientModel, TherapistModel
from caresser_gym.records.episodes import Episodes
from caresser_gym.task.exercise import (
    TASK_LENGTH,
)
from caresser_gym.task.mdp import N_PREVIOUS, StateLayout, outcome_probabilities


class Tracker(enum.Enum):
    """The performance tracker's mode (Alg. 2, ``performance_tracker``)."""

    NEUTRAL = "neutral"
    HELP = "help"
    CHALLENGE = "challenge"


def tracker_mode(mean_score: float, current_score: float, threshold: float) -> Tracker:
    """Sect. 5.2: compare the current score (attempts; fewer is better) with the average.

    Args:
        mean_score: m_s, the patient's average attempts per exercise with the therapist.
        current_score: c_s, the attempts in the latest session.
        threshold: thr >= 0.
    """
    check_number("threshold", threshold, low=0)
    check_number("mean_score", mean_score, unit="attempts")
    check_number("current_score", current_score, unit="attempts")
    if current_score < mean_score - threshold:
        return Tracker.CHALLENGE
    if current_score > mean_score + threshold:
        return Tracker.HELP
    return Tracker.NEUTRAL


def therapist_policy(
    level_table: np.ndarray, mode: Tracker = Tracker.NEUTRAL, epsilon: float = 0.3
) -> np.ndarray:
    """The simulated therapist's policy over MDP states (Alg. 2, lines 9-20).

    Neutral takes the therapist network's most likely level at (ES, ATT); help (challenge)
    moves it one level up (down) with probability epsilon, within 0..L-1.

    Args:
        level_table: (3, K, L) P(TAB | ES, ATT) of the therapist network.

    Returns:
        (S, L) action probabilities, one row per MDP state (the terminal row is lev_0).
    """
    check_number("epsilon", epsilon, low=0, high=1)
    _, k, n_levels = level_table.shape
    layout = StateLayout(k)
    best = preferred_levels(level_table, layout)  # (S,)
    shift = {Tracker.NEUTRAL: 0, Tracker.HELP: 1, Tracker.CHALLENGE: -1}[Tracker(mode)]
    rows = np.arange(layout.n_states)
    policy = np.zeros((layout.n_states, n_levels))
    policy[rows, best] = 1.0 - epsilon if shift else 1.0
    if shift:
        policy[rows, np.clip(best + shift, 0, n_levels - 1)] += epsilon
    return policy


def rollout(
    outcome_probs: np.ndarray,
    policy: np.ndarray,
    n_episodes: int,
    rng: np.random.Generator,
    *,
    patient_argmax: bool = False,
) -> Episodes:
    """Play ``n_episodes`` exercises under ``policy``, all at once (the loop of Alg. 2).

    Each move draws the level from ``policy[s]`` and the patient action from
    ``outcome_probs[s, level]``; the exercise rules give the next state.

    Args:
        outcome_probs: (S, L, 7) P(PA | s, a) (:func:`caresser_gym.task.mdp.outcome_probabilities`).
        policy: (S, L) action probabilities, rows sum to 1 (a GOAL therapist, a learnt robot
            policy, ...).
        n_episodes: E.
        rng: the source of randomness.
        patient_argmax: take the most likely patient action instead of sampling it.
    """
    n_states, n_levels, _ = outcome_probs.shape
    layout = StateLayout((n_states - 1) // (TASK_LENGTH * N_PREVIOUS))
    if layout.n_states != n_states:
        raise ValueError(f"outcome_probs has {n_states} states, not a valid 15K + 1")
    if policy.shape != (n_states, n_levels):
        raise ValueError(f"policy must have shape {(n_states, n_levels)}, got {policy.shape}")
    if np.any(policy < 0) or np.max(np.abs(policy.sum(axis=1) - 1)) > 1e-6:
        raise ValueError(
            "policy rows must be probability distributions (non-negative, summing to 1)"
        )
    check_int("n_episodes", n_episodes)
    horizon = layout.horizon
    action_cdf = sampling_cdf(policy)
    outcome_cdf = sampling_cdf(outcome_probs)
    most_likely = outcome_probs.argmax(axis=-1)
    deterministic = bool(np.all(policy.max(axis=1) == 1.0))
    greedy = policy.argmax(axis=1)

    states = np.full((n_episodes, horizon), layout.terminal)
    actions = np.zeros((n_episodes, horizon), dtype=np.int64)
    next_states = np.full((n_episodes, horizon), layout.terminal)
    patient_actions = np.full((n_episodes, horizon), -1)
    placed_by_therapist = np.zeros((n_episodes, horizon), dtype=bool)
    mask = np.zeros((n_episodes, horizon), dtype=bool)

    state = np.full(n_episodes, layout.initial)
    live = np.arange(n_episodes)
    for t in range(horizon):
        if live.size == 0:
            break
        s = state[live]
        if deterministic:
            level = greedy[s]
        else:
            level = draw(action_cdf[s], rng.random(live.size))
        if patient_argmax:
            pa = most_likely[s, level]
        else:
            pa = draw(outcome_cdf[s, level], rng.random(live.size))
        nxt = layout.next_state[s, pa]
        states[live, t], actions[live, t], next_states[live, t] = s, level, nxt
        patient_actions[live, t], mask[live, t] = pa, True
        placed_by_therapist[live, t] = layout.therapist_placed[s, pa]
        state[live] = nxt
        live = live[nxt != layout.terminal]
    return Episodes(
        states, actions, next_states, patient_actions, mask, placed_by_therapist, n_levels
    )


def simulate(
    outcome_table: np.ndarray,
    level_table: np.ndarray,
    n_episodes: int,
    rng: np.random.Generator,
    *,
    mode: Tracker = Tracker.NEUTRAL,
    epsilon: float = 0.3,
    patient_argmax: bool = False,
) -> Episodes:
    """Alg. 2 on compiled tables: the GOAL therapist (:func:`therapist_policy`) and patient.

    Args:
        outcome_table: (L, 3, K, 7) P(PA | TAB, ES, ATT) of the patient.
        level_table: (3, K, L) P(TAB | ES, ATT) of the therapist.
        n_episodes: E, the number of exercises (N x M in Alg. 2).
        rng: the source of randomness.
        mode: the performance tracker's mode.
        epsilon: probability of reshaping the level in help / challenge mode.
        patient_argmax: take the most likely patient action instead of sampling it.
    """
    n_levels, _, k, _ = outcome_table.shape
    if level_table.shape != (3, k, n_levels):
        raise ValueError(f"level_table must have shape {(3, k, n_levels)}, got {level_table.shape}")
    outcome_probs = outcome_probabilities(StateLayout(k), outcome_table)
    policy = therapist_policy(level_table, mode, epsilon)
    return rollout(outcome_probs, policy, n_episodes, rng, patient_argmax=patient_argmax)


@dataclasses.dataclass(frozen=True)
class GoalConfig:
    """Settings of a GOAL run (the inputs of Alg. 2 besides the networks).

    Attributes:
        epochs, runs: N and M; N x M exercises are simulated (defaults as the original code).
        epsilon: reshaping probability in help / challenge mode.
        mode: the performance tracker's mode (see :func:`tracker_mode`).
        patient_argmax: Alg. 2's argmax patient instead of sampling.
    """

    epochs: int = 5
    runs: int = 50
    epsilon: float = 0.3
    mode: Tracker = Tracker.NEUTRAL
    patient_argmax: bool = False

    def __post_init__(self) -> None:
        check_int("epochs", self.epochs)
        check_int("runs", self.runs)
        check_number("epsilon", self.epsilon, low=0, high=1)
        object.__setattr__(self, "mode", Tracker(self.mode))

    @property
    def n_episodes(self) -> int:
        return self.epochs * self.runs


def run_goal(
    patient: PatientModel,
    therapist: TherapistModel,
    config: GoalConfig,
    rng: np.random.Generator,
) -> Episodes:
    """Run GOAL (Alg. 2) with the patient and therapist networks."""
    if patient.shape_key != therapist.shape_key:
        raise ValueError(
            f"patient (L={patient.n_levels}, K={patient.max_attempts}) and therapist "
            f"(L={therapist.n_levels}, K={therapist.max_attempts}) networks disagree"
        )
    return simulate(
        patient_outcome_table(patient),
        therapist_level_table(therapist),
        config.n_episodes,
        rng,
        mode=config.mode,
        epsilon=config.epsilon,
        patient_argmax=config.patient_argmax,
    )


@dataclasses.dataclass(frozen=True)
class ValidationReport:
    """What the validation loop tried and found.

    Attributes:
        success: at least ``min_episodes`` episodes scored within ``threshold`` of the target.
        epsilon: the epsilon of the returned episodes.
        target: the expected score m_s.
        tries: ``(epsilon, episodes meeting the target, mean score)`` of every run, in order.
        message: a readable summary.
    """

    success: bool
    epsilon: float
    target: float
    threshold: float
    min_episodes: int
    tries: tuple[tuple[float, int, float], ...]
    message: str


def validated_goal(
    patient: PatientModel,
    therapist: TherapistModel,
    config: GoalConfig,
    rng: np.random.Generator,
    *,
    target: float,
    threshold: float,
    min_episodes: int,
    max_retries: int = 8,
) -> tuple[Episodes, ValidationReport]:
    """GOAL with the validation loop of Sect. 5.2 (see the module docstring).

    In neutral mode epsilon has no effect, so a single run is made and reported. Otherwise
    the loop looks for an epsilon whose mean score crosses the target, without assuming which
    way reshaping moves the score (for some patients a "more assistive" level is less
    effective): it runs the configured epsilon, then the extremes 1 and 0 until the target is
    bracketed, then bisects the bracket. It stops as soon as ``min_episodes`` episodes score
    within ``threshold`` of the target, after ``max_retries`` reruns, or when the bracket is
    narrower than 1e-3.

    Returns:
        The episodes of the successful run (or, failing that, of the run with the most
        episodes meeting the target) and the report.
    """
    check_int("min_episodes", min_episodes, maximum=config.n_episodes)
    check_number("threshold", threshold, low=0)
    check_int("max_retries", max_retries, minimum=0)
    tables = patient_outcome_table(patient), therapist_level_table(therapist)
    runs: dict[float, tuple[int, float, Episodes]] = {}
    tries: list[tuple[float, int, float]] = []

    def run(epsilon: float) -> bool:
        """Simulate at ``epsilon``; True when the target is met."""
        episodes = simulate(
            *tables,
            config.n_episodes,
            rng,
            mode=config.mode,
            epsilon=epsilon,
            patient_argmax=config.patient_argmax,
        )
        scores = episodes.attempts
        meeting, mean = int(np.sum(np.abs(scores - target) <= threshold)), float(scores.mean())
        runs[epsilon] = (meeting, mean, episodes)
        tries.append((epsilon, meeting, mean))
        return meeting >= min_episodes

    def side(epsilon: float) -> bool:
        return runs[epsilon][1] > target

    budget = 1 if config.mode is Tracker.NEUTRAL else max_retries + 1
    met = run(config.epsilon)
    bracket = None
    for extreme in (1.0, 0.0):
        if met or bracket is not None or len(tries) >= budget or config.mode is Tracker.NEUTRAL:
            break
        if extreme not in runs:
            met = run(extreme)
        if side(extreme) != side(config.epsilon):
            bracket = sorted((config.epsilon, extreme))
    while (
        not met and bracket is not None and len(tries) < budget and bracket[1] - bracket[0] >= 1e-3
    ):
        middle = (bracket[0] + bracket[1]) / 2
        met = run(middle)
        bracket = [bracket[0], middle] if side(middle) != side(bracket[0]) else [middle, bracket[1]]
    epsilon = max(runs, key=lambda e: (runs[e][0], -abs(runs[e][1] - target)))
    meeting, _, episodes = runs[epsilon]
    success = meeting >= min_episodes
    if config.mode is Tracker.NEUTRAL:
        epsilon = 0.0  # no reshaping happens in neutral mode
    lowest, highest = TASK_LENGTH, episodes.states.shape[1]
    if success:
        message = (
            f"GOAL met the expected score {target:g} +/- {threshold:g} in {meeting} of "
            f"{config.n_episodes} episodes (needed {min_episodes}) with epsilon={epsilon:.3f} "
            f"after {len(tries)} run(s) in {config.mode.value} mode"
        )
    elif not lowest - threshold <= target <= highest + threshold:
        message = (
            f"GOAL could not reach the expected score {target:g} +/- {threshold:g}: an exercise "
            f"takes {lowest} to {highest} attempts, so no episode can meet it ({config.mode.value} mode)"
        )
    else:
        means = ", ".join(f"{m:.2f}" for _, _, m in tries)
        message = (
            f"GOAL could not reach the expected score {target:g} +/- {threshold:g} in "
            f"{min_episodes} of {config.n_episodes} episodes in {config.mode.value} mode: the best "
            f"run had {meeting} (epsilon={epsilon:.3f}); mean scores tried: {means}. Reshaping "
            "the therapist's levels cannot move this patient's performance enough (see Sect. 9.2 "
            "of the paper)."
        )
    report = ValidationReport(
        success, epsilon, float(target), float(threshold), min_episodes, tuple(tries), message
    )
    return episodes, report
