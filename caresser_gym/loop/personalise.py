"""Personalisation beyond the paper: the hybrid loop of the research design (issue 16, design D4).

In a world where the patient changes and the therapist judges the patient's current state, the
paper's loop does not move toward the therapist: it folds the robot's own log into the therapist
network, and the tracker reshapes on one exercise's attempts. :class:`HybridCaresser` learns
from what the therapist says instead (the report sheet of Sect. 6.8) and models the patient so
that it generalises to states the robot has not visited:

**Patient model.** The additive-logit success model of :mod:`caresser_gym.bn.logistic`, fitted
on every logged move (therapist and robot sessions), its prior centred on the questionnaire
network; the session effect is a random walk with step SD ``walk_sd`` within a day and
``day_sd`` into the first robot session (the robot day, a week later, may start elsewhere).
GOAL and the MDP use the network's table with its P(correct) replaced by the fit's prediction
for the next session (:func:`~caresser_gym.bn.logistic.with_correct_probability`).

**Therapist model** (:func:`hybrid_level_table`), cell by cell at (ES, ATT):

* where the therapist has labelled robot actions (a correction, or a rating of 5), his most
  recent label there: the labels' counts decay by ``label_decay`` per session of age, so a
  newer correction wins;
* elsewhere the challenge point (:func:`caresser_gym.bn.inference.challenge_point`) of the fitted
  patient for the next session, with p* fitted to every label (:func:`fit_success_target`):
  his own levels in the therapist sessions and his robot-day labels, each against the fitted
  patient of its session;
* before any robot-day label (the offline phase), with ``start="counted"``, the counted
  therapist network (the research design's Sect. 12: a challenge point fitted on noisy
  demonstrations is a worse first policy than his counted choices); ``start="challenge"`` is
  the design's prototype.

GOAL then demonstrates that therapist and MCE-IRL and planning learn the robot's policy, as in
Alg. 3; the tracker is off by default (its signal, one exercise's attempts, is noise against a
threshold of one attempt).

Assumptions, candidly: the therapist is modelled as deciding by a challenge point, the family of
the virtual therapist of :mod:`caresser_gym.patients.world` (an optimistic case: a real
therapist's rule is unknown), and his corrections are taken as his preference.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from caresser_gym._checks import check_number
from caresser_gym.bn.inference import (
    challenge_point,
    correct_probability,
    patient_outcome_table,
    therapist_level_table,
)
from caresser_gym.bn.logistic import (
    LogisticFit,
    Moves,
    additive_logits,
    fit_logistic,
    with_correct_probability,
)
from caresser_gym.bn.questionnaire import Questionnaire, questionnaire_cpds
from caresser_gym.loop.caresser import Caresser, CaresserConfig
from caresser_gym.patients.profile import PatientProfile
from caresser_gym.records.logs import LogSource, SessionLog

TARGETS = tuple(float(t) for t in np.round(np.arange(0.1, 0.901, 0.025), 3))
"""The p* grid of :func:`fit_success_target`: 0.1 to 0.9 in steps of 0.025."""


@dataclasses.dataclass(frozen=True)
class PersonaliseConfig:
    """Settings of the hybrid loop (module docstring). Chosen once in the research design,
    not tuned.

    Attributes:
        prior_sd: SD of the prior on the level, state and attempt effects, in logits.
        walk_sd: the session effect's step SD within a day, in logits.
        day_sd: its step SD into the first robot session.
        label_decay: factor per session of age on the therapist's robot-day labels, in (0, 1].
        start: the offline therapist model in unlabelled cells: ``"counted"`` (the therapist
            network) or ``"challenge"`` (the challenge point).
        targets: the p* values :func:`fit_success_target` chooses from, each in (0, 1).
    """

    prior_sd: float = 1.0
    walk_sd: float = 0.3
    day_sd: float = 1.0
    label_decay: float = 0.5
    start: str = "counted"
    targets: tuple[float, ...] = TARGETS

    def __post_init__(self) -> None:
        for name in ("prior_sd", "walk_sd", "day_sd"):
            check_number(name, getattr(self, name), low=0, low_open=True, unit="logits")
        check_number("label_decay", self.label_decay, low=0, high=1, low_open=True)
        if self.start not in ("counted", "challenge"):
            raise ValueError(f"start must be 'counted' or 'challenge', got {self.start!r}")
        targets = tuple(self.targets)
        if not targets:
            raise ValueError("targets must hold at least one p*")
        for t in targets:
            check_number("a target p*", t, low=0, high=1, low_open=True, high_open=True)
        object.__setattr__(self, "targets", targets)


class Labels(NamedTuple):
    """The therapist's labelled choices: at (ES, ATT) in a session, the level he gave or deemed
    correct; (M,) each."""

    state: np.ndarray
    attempt: np.ndarray
    level: np.ndarray
    session: np.ndarray
    """0-based index of the session in the fit's order (therapist sessions first)."""

    @classmethod
    def gather(
        cls,
        therapist_logs: Sequence[SessionLog],
        robot_logs: Sequence[SessionLog],
        robot_labels: Sequence[np.ndarray],
    ) -> Labels:
        """The therapist's own levels in his sessions, then his robot-day labels (-1: none)."""
        parts = [(log.es, log.att, log.tab, i) for i, log in enumerate(therapist_logs)]
        for j, (log, label) in enumerate(zip(robot_logs, robot_labels, strict=True)):
            some = label >= 0
            parts.append((log.es[some], log.att[some], label[some], len(therapist_logs) + j))
        return cls(
            *(np.concatenate([p[f] for p in parts]).astype(np.int64) for f in range(3)),
            np.concatenate([np.full(len(p[0]), p[3], dtype=np.int64) for p in parts]),
        )


def fit_success_target(
    p_correct: np.ndarray, labels: Labels, targets: Sequence[float] = TARGETS
) -> float:
    """The p* whose challenge points agree with the most labels: the therapist's target.

    Args:
        p_correct: (N, L, 3, K) the patient's ``P(correct | TAB, ES, ATT)`` in each of N sessions.
        labels: the labelled choices; ``labels.session`` indexes the first axis.
        targets: the candidate p* values.

    Returns:
        The candidate with the most labels equal to its challenge point in their session (the
        smallest on ties).
    """
    p = np.asarray(p_correct, dtype=np.float64)
    if p.ndim != 4:
        raise ValueError(f"p_correct must have shape (N, L, 3, K), got {p.shape}")
    if len(labels.level) and labels.session.max() >= p.shape[0]:
        raise ValueError(
            f"labels refer to session {int(labels.session.max())} but p_correct has {p.shape[0]}"
        )
    targets = np.asarray(targets, dtype=np.float64)
    hits = [
        int(
            np.sum(
                challenge_point(p, t)[labels.session, labels.state, labels.attempt] == labels.level
            )
        )
        for t in targets
    ]
    return float(targets[int(np.argmax(hits))])


def decayed_label_counts(
    labels: Labels, first_robot_session: int, n_levels: int, max_attempts: int, decay: float
) -> np.ndarray:
    """(3, K, L) the robot-day labels counted per (ES, ATT) cell, each weighing
    ``decay ** age`` (age: sessions since the latest labelled session of the data)."""
    counts = np.zeros((3, max_attempts, n_levels))
    robot = labels.session >= first_robot_session
    if np.any(robot):
        age = labels.session[robot].max() - labels.session[robot]
        np.add.at(
            counts,
            (labels.state[robot], labels.attempt[robot], labels.level[robot]),
            decay**age,
        )
    return counts


def hybrid_level_table(
    challenge: np.ndarray, label_counts: np.ndarray, unlabelled: np.ndarray | None = None
) -> np.ndarray:
    """The hybrid therapist model: the latest label where there is one, else the challenge point.

    Args:
        challenge: (3, K) the challenge point of the patient model.
        label_counts: (3, K, L) decayed robot-day label counts (:func:`decayed_label_counts`).
        unlabelled: (3, K, L) the model of the unlabelled cells when no cell is labelled yet
            (e.g. the counted therapist network); None: the challenge point.

    Returns:
        (3, K, L) ``P(TAB | ES, ATT)``: one-hot at the chosen level (``unlabelled``'s rows as
        they are).
    """
    counts = np.asarray(label_counts, dtype=np.float64)
    n_levels = counts.shape[-1]
    labelled = counts.sum(axis=-1) > 0
    table = np.eye(n_levels)[np.asarray(challenge)]
    if unlabelled is not None and not labelled.any():
        table = np.asarray(unlabelled, dtype=np.float64).copy()
    return np.where(labelled[..., None], np.eye(n_levels)[counts.argmax(axis=-1)], table)


class HybridModel(NamedTuple):
    """What the hybrid loop fitted for its last policy."""

    fit: LogisticFit
    """The patient's success model over the sessions so far."""
    success_target: float
    """The therapist's fitted p*."""
    labelled: np.ndarray
    """(3, K) the cells that hold robot-day labels."""


class HybridCaresser(Caresser):
    """The CARESSER loop with the hybrid patient and therapist models (module docstring).

    Works like :class:`~caresser_gym.loop.caresser.Caresser` (offline, then :meth:`update`
    after every robot session, with the report sheet's ``ratings`` and ``corrections``);
    ``model`` holds the last fit.
    """

    def __init__(
        self,
        questionnaire: Questionnaire,
        therapist_logs: Sequence[LogSource],
        config: CaresserConfig = CaresserConfig(tracker=False),
        personalise: PersonaliseConfig = PersonaliseConfig(),
    ) -> None:
        super().__init__(questionnaire, therapist_logs, config)
        self.personalise = personalise
        prior_network, _ = questionnaire_cpds(questionnaire, floor=config.floor)
        self.prior = additive_logits(correct_probability(patient_outcome_table(prior_network)))
        self.model: HybridModel | None = None

    def _tables(
        self,
        profile: PatientProfile,
        robot_logs: Sequence[SessionLog],
        robot_labels: Sequence[np.ndarray],
    ) -> tuple[np.ndarray, np.ndarray]:
        pc = self.personalise
        logs = [*self.therapist_logs, *robot_logs]
        first_robot = len(self.therapist_logs)
        step_sd = np.full(len(logs), pc.walk_sd)
        if robot_logs:
            step_sd[first_robot] = pc.day_sd
        fit = fit_logistic(Moves.from_logs(logs), self.prior, step_sd, prior_sd=pc.prior_sd)
        per_session = np.stack([fit.p_correct(s) for s in range(len(logs))])
        labels = Labels.gather(self.therapist_logs, robot_logs, robot_labels)
        target = fit_success_target(per_session, labels, pc.targets)
        upcoming = fit.p_correct()  # the random walk's prediction: the last session's effect
        counts = decayed_label_counts(
            labels, first_robot, profile.n_levels, profile.max_attempts, pc.label_decay
        )
        counted = therapist_level_table(profile.therapist) if pc.start == "counted" else None
        level_table = hybrid_level_table(challenge_point(upcoming, target), counts, counted)
        self.model = HybridModel(fit, target, counts.sum(axis=-1) > 0)
        return with_correct_probability(profile.outcome_table, upcoming), level_table


__all__ = [
    "TARGETS",
    "HybridCaresser",
    "HybridModel",
    "Labels",
    "PersonaliseConfig",
    "decayed_label_counts",
    "fit_success_target",
    "hybrid_level_table",
]
