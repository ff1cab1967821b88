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
least ``n`` episodes must do so (:class:`EpisodesWithin`). Otherwise GOAL reruns with another
epsilon, moving it by bisection in the direction that brings the score toward ``m_s``, for a
bounded number of retries; :class:`ValidationReport` says what was tried and whether it
succeeded. The criterion is a callback (:data:`Criterion`): the paper's passes almost always
(a quarter of single exercises fall within one attempt of most targets), so
:class:`MeanWithin` (GOAL's mean within ``thr``) and criteria on the policy learnt from the
episodes (:mod:`caresser_gym.loop.caresser`) are offered beside it, on the same search.

Everything is vectorised over episodes in numpy: one array operation per move for all
episodes at once, tables compiled from the networks beforehand, no pgmpy call in the loop.
Departures from Alg. 2, as in the reference notes: the patient's action is sampled
(``patient_argmax=True`` restores the argmax of Alg. 2 line 28, which makes every rollout of a
state identical), and the state carries the tokens placed (see :mod:`caresser_gym.task.mdp`).
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from caresser_gym._checks import check_int, check_number
from caresser_gym._sampling import draw, sampling_cdf
from caresser_gym.bn.inference import (
    correct_probability,
    patient_outcome_table,
    preferred_levels,
    therapist_level_table,
)
from caresser_gym.bn.models import PatientModel, TherapistModel
from caresser_gym.records.episodes import Episodes
from caresser_gym.records.logs import SessionLog
from caresser_gym.task.exercise import (
    TASK_LENGTH,
)
from caresser_gym.task.mdp import N_PREVIOUS, StateLayout, outcome_probabilities
from caresser_gym.task.timing import N_MOMENTS, timed_outcome_probs

DEFAULT_EPSILON = 0.3
"""GOAL's reshaping probability in help / challenge mode (the original code's)."""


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
    level_table: np.ndarray, mode: Tracker = Tracker.NEUTRAL, epsilon: float = DEFAULT_EPSILON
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


@dataclasses.dataclass(frozen=True)
class TimingRule:
    """When a simulated therapist offers the level: later for a patient who succeeds alone.

    At every (ES, ATT) the therapist looks at the patient's chance of a correct move without
    help, ``p = P(correct | lev_0, ES, ATT)`` of the patient network, and waits::

        p <  fast                 offer now
        fast <= p < medium        offer after the fast bin (timeout / 3), if no move yet
        medium <= p               offer after the medium bin (2 timeout / 3), if no move yet

    The paper gives no numbers (its robot offered at the human therapist's average
    intervention time); the defaults split the bundled patient's unassisted chances (0.17 to
    0.43) into all three moments, and the rule is an assumption of the virtual world
    (``docs/design/timing.md``).

    Attributes:
        fast: the chance of success alone from which the therapist waits out the fast bin.
        medium: the chance from which they also wait out the medium bin (>= ``fast``).
    """

    fast: float = 0.25
    medium: float = 0.4

    def __post_init__(self) -> None:
        check_number("fast", self.fast, low=0, high=1)
        check_number("medium", self.medium, low=0, high=1)
        if self.medium < self.fast:
            raise ValueError(
                f"medium must be at least fast, got fast={self.fast!r}, medium={self.medium!r}"
            )

    def table(self, outcome_table: np.ndarray) -> np.ndarray:
        """(3, K) the moment (0 now, 1 after fast, 2 after medium) at every (ES, ATT).

        Args:
            outcome_table: (L, 3, K, 7) the patient's P(PA | TAB, ES, ATT).
        """
        alone = correct_probability(outcome_table)[0]  # (3, K) P(correct | lev_0, ES, ATT)
        return (alone >= self.fast).astype(np.int64) + (alone >= self.medium)

    def moments(self, outcome_table: np.ndarray) -> np.ndarray:
        """(S,) the moment in every MDP state ("now" in the terminal state: nothing is
        offered there), from :meth:`table`."""
        return _state_moments(self.table(outcome_table))

    @property
    def name(self) -> str:
        """``TimingRule(fast=0.25, medium=0.4)``."""
        return f"TimingRule(fast={self.fast:g}, medium={self.medium:g})"

    def describe(self) -> str:
        """What the runs record of the rule (``learned.json``'s ``goal_timing``)."""
        return f"{self.name} at every (ES, ATT)"


@dataclasses.dataclass(frozen=True, eq=False)
class LoggedTiming:
    """A therapist's waits as their session logs show them: the moment they chose most often
    at each (ES, ATT), as the therapist network holds the levels they chose.

    Build it with :meth:`from_logs`; it stands wherever a :class:`TimingRule` does in
    :func:`simulate` (``timing=``), so GOAL replays the demonstrated waits.

    Attributes:
        table: (3, K) the moment 0..2 at each (ES, ATT).
        logged: (3, K) True where the logs carry a wait at that (ES, ATT); None: everywhere.
        fallback: the rule where no wait is logged; None offers now there.
    """

    table: np.ndarray
    logged: np.ndarray | None = None
    fallback: TimingRule | None = None

    def __post_init__(self) -> None:
        table = np.array(self.table, dtype=np.int64)
        if table.ndim != 2 or table.shape[0] != 3 or table.min() < 0 or table.max() >= N_MOMENTS:
            raise ValueError(f"table must be (3, K) moments in 0..{N_MOMENTS - 1}")
        logged = np.ones(table.shape, dtype=bool) if self.logged is None else self.logged
        logged = np.array(logged)
        if logged.shape != table.shape or logged.dtype != bool:
            raise ValueError(f"logged must be a {table.shape} boolean array like table")
        if self.fallback is not None and not isinstance(self.fallback, TimingRule):
            raise TypeError(
                f"fallback must be a TimingRule or None, got {type(self.fallback).__name__}"
            )
        for array in (table, logged):
            array.flags.writeable = False
        object.__setattr__(self, "table", table)
        object.__setattr__(self, "logged", logged)

    @classmethod
    def from_logs(
        cls, logs: Sequence[SessionLog], fallback: TimingRule | None = None
    ) -> LoggedTiming:
        """The most frequent moment at each (ES, ATT) over the validated logs that carry
        waits (ties go to the earlier moment). A log without a ``wait`` column says nothing
        about the therapist's timing (he had no choice of moment then), so it is left out;
        an (ES, ATT) that no wait was logged at follows ``fallback`` (None: offers now).

        Raises:
            ValueError: no logs, or logs of different K.
        """
        if not logs:
            raise ValueError("LoggedTiming.from_logs needs at least one session log")
        k = logs[0].max_attempts
        counts = np.zeros((3, k, N_MOMENTS))
        for log in logs:
            if log.max_attempts != k:
                raise ValueError(f"logs of K={k} and K={log.max_attempts} attempts mixed")
            if log.moment is not None:
                np.add.at(counts, (log.es, log.att, log.moment), 1.0)
        return cls(counts.argmax(axis=-1), counts.sum(axis=-1) > 0, fallback)

    def at_es_att(self, outcome_table: np.ndarray) -> np.ndarray:
        """(3, K) the moment at every (ES, ATT): the logged one, the fallback's elsewhere."""
        if self.fallback is None:
            return np.where(self.logged, self.table, 0)
        return np.where(self.logged, self.table, self.fallback.table(outcome_table))

    def moments(self, outcome_table: np.ndarray) -> np.ndarray:
        """(S,) the moment in every MDP state ("now" in the terminal state); the patient's
        table fixes K and the fallback's moments."""
        return _state_moments(self.at_es_att(outcome_table))

    def describe(self) -> str:
        """What the runs record of the timing (``learned.json``'s ``goal_timing``)."""
        logged, cells = int(self.logged.sum()), self.logged.size
        rest = "offers now" if self.fallback is None else f"follows {self.fallback.name}"
        return (
            f"the therapist's logged waits at {logged} of {cells} (ES, ATT); at the other "
            f"{cells - logged} GOAL's therapist {rest}"
        )


def _state_moments(table: np.ndarray) -> np.ndarray:
    """(S,) int64 moments of the MDP states from a (3, K) table at (ES, ATT); "now" in the
    terminal state, where nothing is offered."""
    layout = StateLayout(table.shape[1])
    moments = layout.at_es_att(table)
    moments[layout.terminal] = 0
    return moments


def timed_policy(policy: np.ndarray, moments: np.ndarray) -> np.ndarray:
    """A level policy with the moment of each state's offer: the timed action ``m L + l``.

    Args:
        policy: (S, L) level probabilities.
        moments: (S,) the moment of the offer in each state (0..2).

    Returns:
        (S, 3 L) probabilities of the timed actions (:mod:`caresser_gym.task.timing`).
    """
    n_states, n_levels = policy.shape
    moments = np.asarray(moments)
    if moments.shape != (n_states,) or moments.min() < 0 or moments.max() >= N_MOMENTS:
        raise ValueError(f"moments must be ({n_states},) moments in 0..{N_MOMENTS - 1}")
    timed = np.zeros((n_states, N_MOMENTS, n_levels))
    timed[np.arange(n_states), moments] = policy
    return timed.reshape(n_states, N_MOMENTS * n_levels)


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
    epsilon: float = DEFAULT_EPSILON,
    patient_argmax: bool = False,
    timing: TimingRule | LoggedTiming | None = None,
) -> Episodes:
    """Alg. 2 on compiled tables: the GOAL therapist (:func:`therapist_policy`) and patient.

    With a ``timing`` rule the therapist also chooses when to offer the level (the timing
    model, :mod:`caresser_gym.task.timing`): the episodes' actions are the timed actions
    ``m L + l`` and their ``n_levels`` is 3 L.

    Args:
        outcome_table: (L, 3, K, 7) P(PA | TAB, ES, ATT) of the patient.
        level_table: (3, K, L) P(TAB | ES, ATT) of the therapist.
        n_episodes: E, the number of exercises (N x M in Alg. 2).
        rng: the source of randomness.
        mode: the performance tracker's mode.
        epsilon: probability of reshaping the level in help / challenge mode.
        patient_argmax: take the most likely patient action instead of sampling it.
        timing: the therapist's rule of when to offer (None: always now, the level-only model).
    """
    n_levels, _, k, _ = outcome_table.shape
    if level_table.shape != (3, k, n_levels):
        raise ValueError(f"level_table must have shape {(3, k, n_levels)}, got {level_table.shape}")
    outcome_probs = outcome_probabilities(StateLayout(k), outcome_table)
    policy = therapist_policy(level_table, mode, epsilon)
    if timing is not None:
        outcome_probs = timed_outcome_probs(outcome_probs)
        policy = timed_policy(policy, timing.moments(outcome_table))
    return rollout(outcome_probs, policy, n_episodes, rng, patient_argmax=patient_argmax)


@dataclasses.dataclass(frozen=True)
class GoalConfig:
    """Settings of a GOAL run (the inputs of Alg. 2 besides the networks).

    Attributes:
        epochs, runs: N and M; N x M exercises are simulated (defaults as the original code).
        epsilon: reshaping probability in help / challenge mode.
        mode: the performance tracker's mode (see :func:`tracker_mode`).
        patient_argmax: Alg. 2's argmax patient instead of sampling.
        timing: the therapist's rule of when to offer (:class:`TimingRule`); None offers now.
            A run's settings hold a rule; the loop runs GOAL with the therapist's logged waits
            in its place where his sessions carry them (:class:`LoggedTiming`).
    """

    epochs: int = 5
    runs: int = 50
    epsilon: float = DEFAULT_EPSILON
    mode: Tracker = Tracker.NEUTRAL
    patient_argmax: bool = False
    timing: TimingRule | LoggedTiming | None = None

    def __post_init__(self) -> None:
        check_int("epochs", self.epochs)
        check_int("runs", self.runs)
        check_number("epsilon", self.epsilon, low=0, high=1)
        object.__setattr__(self, "mode", Tracker(self.mode))
        if self.timing is not None and not isinstance(self.timing, TimingRule | LoggedTiming):
            raise TypeError(
                "timing must be a TimingRule, a LoggedTiming or None, got "
                f"{type(self.timing).__name__}"
            )

    @property
    def n_episodes(self) -> int:
        return self.epochs * self.runs


def compiled_tables(
    patient: PatientModel, therapist: TherapistModel
) -> tuple[np.ndarray, np.ndarray]:
    """GOAL's tables from the networks: (L, 3, K, 7) P(PA | TAB, ES, ATT) and (3, K, L)
    P(TAB | ES, ATT), after checking that the networks have the same L and K."""
    if patient.shape_key != therapist.shape_key:
        raise ValueError(
            f"patient (L={patient.n_levels}, K={patient.max_attempts}) and therapist "
            f"(L={therapist.n_levels}, K={therapist.max_attempts}) networks disagree"
        )
    return patient_outcome_table(patient), therapist_level_table(therapist)


def run_goal(
    patient: PatientModel,
    therapist: TherapistModel,
    config: GoalConfig,
    rng: np.random.Generator,
) -> Episodes:
    """Run GOAL (Alg. 2) with the patient and therapist networks."""
    return simulate(
        *compiled_tables(patient, therapist),
        config.n_episodes,
        rng,
        mode=config.mode,
        epsilon=config.epsilon,
        patient_argmax=config.patient_argmax,
        timing=config.timing,
    )


class Verdict(NamedTuple):
    """What a validation criterion says about one GOAL run.

    Attributes:
        met: the run meets the criterion.
        value: the run's measure in attempts (e.g. its mean score); its side of the target
            tells the search which way to move epsilon.
        rank: orders the runs when none meets the criterion: the largest is returned.
        note: the measure in words, for the report's message.
        detail: anything the criterion computed that the caller wants back with the chosen run
            (e.g. the policy learnt from it).
    """

    met: bool
    value: float
    rank: tuple[float, ...]
    note: str
    detail: Any = None


Criterion = Callable[[Episodes], Verdict]
"""A validation criterion: a GOAL run's episodes in, its :class:`Verdict` out. A
``description`` attribute, when present, names it in messages."""


@dataclasses.dataclass(frozen=True)
class EpisodesWithin:
    """The paper's criterion (Sect. 5.2): at least ``min_episodes`` episodes score within
    ``threshold`` of the target. It validates GOAL's demonstrator, and a single exercise varies
    by about 2 attempts, so a quarter of the episodes lie within 1 attempt of almost any target
    (issue 16: it passed at epsilon 0.3 in 94% of the reshaping sessions)."""

    target: float
    threshold: float
    min_episodes: int

    def __post_init__(self) -> None:
        check_number("target", self.target, unit="attempts")
        check_number("threshold", self.threshold, low=0)
        check_int("min_episodes", self.min_episodes)

    @property
    def description(self) -> str:
        return f"at least {self.min_episodes} episodes within {self.threshold:g} of {self.target:g}"

    def __call__(self, episodes: Episodes) -> Verdict:
        scores = episodes.attempts
        meeting = int(np.sum(np.abs(scores - self.target) <= self.threshold))
        mean = float(scores.mean())
        note = f"{meeting} of {episodes.n_episodes} episodes within the threshold"
        return Verdict(
            meeting >= self.min_episodes, mean, (meeting, -abs(mean - self.target)), note
        )


@dataclasses.dataclass(frozen=True)
class MeanWithin:
    """GOAL's mean score lies within ``threshold`` of the target: a criterion that can fail
    (the mean of 250 exercises has a standard error of about 0.15 attempts), at no extra cost."""

    target: float
    threshold: float

    def __post_init__(self) -> None:
        check_number("target", self.target, unit="attempts")
        check_number("threshold", self.threshold, low=0)

    @property
    def description(self) -> str:
        return f"GOAL's mean score within {self.threshold:g} of {self.target:g}"

    def __call__(self, episodes: Episodes) -> Verdict:
        mean = float(episodes.attempts.mean())
        gap = abs(mean - self.target)
        met = gap <= self.threshold
        return Verdict(met, mean, (float(met), -gap), f"mean score {mean:.2f}")


@dataclasses.dataclass(frozen=True)
class ValidationReport:
    """What the validation loop tried and found.

    Attributes:
        success: the returned run meets the criterion.
        epsilon: the epsilon of the returned episodes.
        target: the expected score m_s.
        threshold: thr.
        min_episodes: n of the paper's criterion (None for another criterion).
        tries: ``(epsilon, episodes within threshold of the target, mean score)`` of every run,
            in order.
        message: a readable summary.
        criterion: the criterion's description.
        verdicts: every run's :class:`Verdict`, in the order of ``tries``.
        detail: the returned run's ``Verdict.detail``.
    """

    success: bool
    epsilon: float
    target: float
    threshold: float
    min_episodes: int | None
    tries: tuple[tuple[float, int, float], ...]
    message: str
    criterion: str = ""
    verdicts: tuple[Verdict, ...] = ()
    detail: Any = None


def validated_goal(
    patient: PatientModel,
    therapist: TherapistModel,
    config: GoalConfig,
    rng: np.random.Generator,
    *,
    target: float,
    threshold: float,
    min_episodes: int | None = None,
    max_retries: int = 8,
    criterion: Criterion | None = None,
) -> tuple[Episodes, ValidationReport]:
    """GOAL with the validation loop of Sect. 5.2, on the networks (see
    :func:`validated_simulate`)."""
    return validated_simulate(
        *compiled_tables(patient, therapist),
        config,
        rng,
        target=target,
        threshold=threshold,
        min_episodes=min_episodes,
        max_retries=max_retries,
        criterion=criterion,
    )


def validated_simulate(
    outcome_table: np.ndarray,
    level_table: np.ndarray,
    config: GoalConfig,
    rng: np.random.Generator,
    *,
    target: float,
    threshold: float,
    min_episodes: int | None = None,
    max_retries: int = 8,
    criterion: Criterion | None = None,
) -> tuple[Episodes, ValidationReport]:
    """GOAL with the validation loop of Sect. 5.2 on compiled tables (see the module docstring).

    In neutral mode epsilon has no effect, so a single run is made and reported. Otherwise
    the loop looks for an epsilon whose score crosses the target, without assuming which
    way reshaping moves the score (for some patients a "more assistive" level is less
    effective): it runs the configured epsilon, then the extremes 1 and 0 until the target is
    bracketed by the criterion's values, then bisects the bracket. It stops as soon as a run
    meets the criterion, after ``max_retries`` reruns, or when the bracket is narrower than
    1e-3.

    Args:
        outcome_table: (L, 3, K, 7) P(PA | TAB, ES, ATT) of the patient model.
        level_table: (3, K, L) P(TAB | ES, ATT) of the therapist model.
        config: GOAL's settings (its mode and starting epsilon).
        rng: the source of randomness.
        target: m_s, the expected score.
        threshold: thr.
        min_episodes: n of the paper's criterion (:class:`EpisodesWithin`), used when no
            ``criterion`` is given.
        max_retries: reruns allowed after the first run.
        criterion: what a run must meet (:class:`EpisodesWithin`, :class:`MeanWithin`, or any
            :data:`Criterion`, e.g. on the policy learnt from the episodes); its values are
            compared with ``target`` to steer the search.

    Returns:
        The episodes of the first run that meets the criterion (or, failing that, of the run
        of the largest rank) and the report.
    """
    check_number("threshold", threshold, low=0)
    check_int("max_retries", max_retries, minimum=0)
    if criterion is None:
        if min_episodes is None:
            raise ValueError("pass min_episodes (the paper's criterion) or a criterion")
        check_int("min_episodes", min_episodes, maximum=config.n_episodes)
        criterion = EpisodesWithin(float(target), float(threshold), int(min_episodes))
    elif min_episodes is not None:
        raise ValueError("pass min_episodes or a criterion, not both")
    elif not callable(criterion):
        raise TypeError(f"criterion must be callable, got {type(criterion).__name__}")
    runs: dict[float, tuple[Verdict, Episodes]] = {}
    tries: list[tuple[float, int, float]] = []

    def run(epsilon: float) -> bool:
        """Simulate at ``epsilon``; True when the criterion is met."""
        episodes = simulate(
            outcome_table,
            level_table,
            config.n_episodes,
            rng,
            mode=config.mode,
            epsilon=epsilon,
            patient_argmax=config.patient_argmax,
            timing=config.timing,
        )
        verdict = criterion(episodes)
        if not isinstance(verdict, Verdict):
            raise TypeError(f"criterion must return a Verdict, got {type(verdict).__name__}")
        scores = episodes.attempts
        meeting = int(np.sum(np.abs(scores - target) <= threshold))
        runs[epsilon] = (verdict, episodes)
        tries.append((epsilon, meeting, float(scores.mean())))
        return bool(verdict.met)

    def side(epsilon: float) -> bool:
        return runs[epsilon][0].value > target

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
    met_runs = [e for e in runs if runs[e][0].met]
    epsilon = met_runs[0] if met_runs else max(runs, key=lambda e: runs[e][0].rank)
    verdict, episodes = runs[epsilon]
    success = bool(verdict.met)
    if config.mode is Tracker.NEUTRAL:
        epsilon = 0.0  # no reshaping happens in neutral mode
    message = _validation_message(
        criterion,
        verdict,
        success,
        epsilon,
        target,
        threshold,
        tries,
        config,
        horizon=episodes.states.shape[1],
    )
    report = ValidationReport(
        success,
        epsilon,
        float(target),
        float(threshold),
        criterion.min_episodes if isinstance(criterion, EpisodesWithin) else None,
        tuple(tries),
        message,
        getattr(criterion, "description", repr(criterion)),
        tuple(runs[e][0] for e, *_ in tries),
        verdict.detail,
    )
    return episodes, report


def _validation_message(
    criterion: Criterion,
    verdict: Verdict,
    success: bool,
    epsilon: float,
    target: float,
    threshold: float,
    tries: list[tuple[float, int, float]],
    config: GoalConfig,
    *,
    horizon: int,
) -> str:
    mode, runs = config.mode.value, len(tries)
    paper = isinstance(criterion, EpisodesWithin)
    lowest, highest = TASK_LENGTH, horizon
    if success and paper:
        meeting = int(verdict.rank[0])
        return (
            f"GOAL met the expected score {target:g} +/- {threshold:g} in {meeting} of "
            f"{config.n_episodes} episodes (needed {criterion.min_episodes}) with "
            f"epsilon={epsilon:.3f} after {runs} run(s) in {mode} mode"
        )
    if success:
        return (
            f"GOAL met the validation criterion ({getattr(criterion, 'description', criterion)})"
            f" with epsilon={epsilon:.3f} after {runs} run(s) in {mode} mode: {verdict.note}"
        )
    if not lowest - threshold <= target <= highest + threshold:
        return (
            f"GOAL could not reach the expected score {target:g} +/- {threshold:g}: an exercise "
            f"takes {lowest} to {highest} attempts, so no episode can meet it ({mode} mode)"
        )
    means = ", ".join(f"{m:.2f}" for _, _, m in tries)
    if paper:
        return (
            f"GOAL could not reach the expected score {target:g} +/- {threshold:g} in "
            f"{criterion.min_episodes} of {config.n_episodes} episodes in {mode} mode: the best "
            f"run had {int(verdict.rank[0])} (epsilon={epsilon:.3f}); mean scores tried: "
            f"{means}. Reshaping the therapist's levels cannot move this patient's performance "
            "enough (see Sect. 9.2 of the paper)."
        )
    return (
        f"GOAL could not meet the validation criterion "
        f"({getattr(criterion, 'description', criterion)}) in {mode} mode: the best run had "
        f"{verdict.note} (epsilon={epsilon:.3f}); mean scores tried: {means}. Reshaping the "
        "therapist's levels cannot move this patient's performance enough (see Sect. 9.2 of "
        "the paper)."
    )
