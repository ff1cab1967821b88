"""The CARESSER loop (Alg. 3, Fig. 4): offline phase, then session after session online.

Offline (Steps 1-6): the questionnaire and the therapist-session logs build the patient and
therapist networks; GOAL simulates episodes; MCE-IRL learns a reward R(s, a) from them on the
exercise MDP; value iteration turns it into the robot's first policy.

Online (Steps 7, 3-6), after every robot session: the session log updates both networks
(Alg. 1, or the Dirichlet alternative); the performance tracker compares the session's score
c_s with the therapist-session average m_s; GOAL reruns in the tracker's mode with the
validation loop; a new reward and policy are learnt for the next session.

:class:`Caresser` holds that state and works with real logs: a deployment calls
:meth:`Caresser.update` with each session's log. :mod:`caresser_gym.loop.study` plays the whole
study in simulation with it.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from caresser_gym._checks import SettingError, check_int, check_number
from caresser_gym.bn.learning import DEFAULT_ALPHA, dirichlet_posterior, update_bn_model
from caresser_gym.bn.questionnaire import Questionnaire, questionnaire_cpds
from caresser_gym.learning.policy import LearnedPolicy, LearningConfig, learn
from caresser_gym.patients.profile import (
    PatientProfile,
    profile_from_questionnaire,
    therapist_log_paths,
)
from caresser_gym.records.episodes import Episodes
from caresser_gym.records.logs import LogSource, SessionLog, session_log
from caresser_gym.sim.goal import (
    GoalConfig,
    Tracker,
    run_goal,
    tracker_mode,
    validated_goal,
)
from caresser_gym.task.exercise import DEFAULT_TIMEOUT
from caresser_gym.task.mdp import build_mdp

STAGES: dict[str, str] = {
    "networks": "the patient and therapist networks (Step 3: the questionnaire and the logs)",
    "goal": "GOAL's episodes in the tracker's mode, with its validation loop (Steps 4-5, Alg. 2)",
    "irl": "the MCE-IRL reward and the value-iteration policy (Step 6)",
}
"""The stages of one pass of Alg. 3, in order, as :meth:`Caresser.offline` and
:meth:`Caresser.update` report them to their ``progress`` callback."""

Progress = Callable[[str], None]
"""A progress callback: called with each stage's name (a key of ``STAGES``) as it starts."""


@dataclasses.dataclass(frozen=True)
class CaresserConfig:
    """Settings of the CARESSER loop (the inputs of Alg. 3).

    Attributes:
        goal: GOAL's epochs x runs, epsilon and patient sampling (its mode is set by the tracker).
        learning: MCE-IRL and value-iteration settings (horizon or discount, deterministic).
        offline: how the therapist sessions are folded into the questionnaire's networks:
            ``"dirichlet"`` counts all of them on the questionnaire prior (Sect. 5.1.1: "counting
            the occurrences"), ``"blend"`` applies Alg. 1 once per session.
        update: how each robot session updates the networks online: ``"blend"`` (Alg. 1, the
            paper's) or ``"dirichlet"`` (see :mod:`caresser_gym.bn.learning`).
        alpha: learning rate of Alg. 1.
        log_prior_weight: pseudo-observations of the current model in Alg. 1's session model
            (line 5; 0 = raw frequencies, the literal algorithm). Sessions have about ten moves, so
            raw frequencies are 0/1 in most columns and, blended at alpha = 0.6, drag the model
            away from the patient; 10 keeps single observations from dominating.
        confidence: the Dirichlet prior's pseudo-observations per CPD column.
        update_therapist: also fold robot sessions into the therapist network (Alg. 3, line 4).
        threshold: thr of the performance tracker, in attempts.
        min_episode_fraction: the validation loop needs this fraction of GOAL's episodes within
            ``threshold`` of the expected score (n = fraction x N x M).
        max_retries: of the validation loop.
        sessions: robot sessions to simulate (0: the offline phase only, for a real patient
            whose sessions are folded in one log at a time).
        floor: uniform mixing applied to the questionnaire's CPDs.
        timeout: seconds (reaction-time bins and simulated logs).
    """

    goal: GoalConfig = dataclasses.field(default_factory=GoalConfig)
    learning: LearningConfig = dataclasses.field(default_factory=LearningConfig)
    offline: str = "dirichlet"
    update: str = "blend"
    alpha: float = DEFAULT_ALPHA
    log_prior_weight: float = 10.0
    confidence: float = 10.0
    update_therapist: bool = True
    threshold: float = 1.0
    min_episode_fraction: float = 0.25
    max_retries: int = 6
    sessions: int = 6
    floor: float = 0.0
    timeout: float = DEFAULT_TIMEOUT

    def __post_init__(self) -> None:
        for name in ("offline", "update"):
            if getattr(self, name) not in ("blend", "dirichlet"):
                raise ValueError(
                    f"{name} must be 'blend' or 'dirichlet', got {getattr(self, name)!r}"
                )
        check_number("alpha", self.alpha, low=0, high=1)
        check_number("log_prior_weight", self.log_prior_weight, low=0)
        check_number("confidence", self.confidence, low=0, low_open=True)
        check_number("threshold", self.threshold, low=0)
        check_number(
            "min_episode_fraction", self.min_episode_fraction, low=0, high=1, low_open=True
        )
        if not isinstance(self.update_therapist, bool):
            raise SettingError("update_therapist", "True or False", self.update_therapist)
        check_int("max_retries", self.max_retries, minimum=0)
        check_int("sessions", self.sessions, minimum=0)
        check_number("floor", self.floor, low=0, high=1, high_open=True)
        check_number("timeout", self.timeout, low=0, low_open=True, unit="seconds")

    @property
    def min_episodes(self) -> int:
        return max(1, round(self.min_episode_fraction * self.goal.n_episodes))

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data["goal"]["mode"] = self.goal.mode.value
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CaresserConfig:
        data = dict(data)
        goal, learning = dict(data.pop("goal")), dict(data.pop("learning"))
        goal["mode"] = Tracker(goal["mode"])
        return cls(goal=GoalConfig(**goal), learning=LearningConfig(**learning), **data)


def score(log: SessionLog) -> float:
    """A session's score: its number of attempts (patient moves); fewer is better."""
    return float(log.n_moves)


def mean_score(logs: Sequence[SessionLog]) -> float:
    """m_s: the average score over sessions."""
    if not logs:
        raise ValueError("the average score m_s needs at least one session log")
    return float(np.mean([score(log) for log in logs]))


@dataclasses.dataclass(frozen=True)
class SessionResult:
    """The outcome of one pass of Alg. 3."""

    profile: PatientProfile
    episodes: Episodes
    learned: LearnedPolicy
    mode: Tracker
    epsilon: float
    validation: str


class Caresser:
    """The CARESSER framework for one patient: its networks, its policy, its history.

    Example (offline, then one session with a real log)::

        caresser = Caresser.from_folder("caresser_gym/data/default_patient")
        first = caresser.offline(np.random.default_rng(0))
        ...the robot plays with first.learned.policy and logs the session...
        second = caresser.update(log, np.random.default_rng(1))
    """

    def __init__(
        self,
        questionnaire: Questionnaire,
        therapist_logs: Sequence[LogSource],
        config: CaresserConfig = CaresserConfig(),
    ) -> None:
        """Set up the loop for one patient before the offline phase.

        Args:
            questionnaire: the therapist's answers about the patient.
            therapist_logs: the therapist sessions in play order, as DataFrames, CSV files or
                :class:`~caresser_gym.records.logs.SessionLog`; each is validated here, once.
            config: the loop's settings.
        """
        self.questionnaire = questionnaire
        self.config = config
        self.therapist_logs: list[SessionLog] = [
            self._validated(log, f"therapist session log {i + 1}")
            for i, log in enumerate(therapist_logs)
        ]
        self.robot_logs: list[SessionLog] = []
        self.profile: PatientProfile | None = None
        self.expected_score = mean_score(self.therapist_logs)

    @classmethod
    def from_folder(
        cls, folder: str | os.PathLike, config: CaresserConfig = CaresserConfig()
    ) -> Caresser:
        """A patient folder: ``questionnaire.json`` and ``therapist_session_*.csv``."""
        folder = Path(folder)
        questionnaire = Questionnaire.load(folder / "questionnaire.json")
        paths = therapist_log_paths(folder)
        if not paths:
            raise ValueError(f"patient folder {str(folder)!r} has no therapist_session_*.csv logs")
        return cls(questionnaire, paths, config)

    def _validated(self, log: LogSource, source: str) -> SessionLog:
        """The one validation of a log (a file is named by its path in messages)."""
        q = self.questionnaire
        return session_log(
            log,
            n_levels=q.n_levels,
            max_attempts=q.max_attempts,
            timeout=self.config.timeout,
            source=source,
        )

    def offline_profile(self, logs: Sequence[SessionLog] | None = None) -> PatientProfile:
        """Step 3: the questionnaire's networks with therapist sessions folded in.

        Args:
            logs: the sessions to fold in, by ``config.offline`` (default: all of
                ``therapist_logs``).
        """
        c = self.config
        return profile_from_questionnaire(
            self.questionnaire,
            self.therapist_logs if logs is None else logs,
            floor=c.floor,
            method=c.offline,
            alpha=c.alpha,
            confidence=c.confidence,
            prior_weight=c.log_prior_weight,
        )

    def _prior(self) -> PatientProfile:
        q = self.questionnaire
        patient, therapist = questionnaire_cpds(q, floor=self.config.floor)
        return PatientProfile(patient, therapist, q.rule, q.digits, q.patient)

    def restore(self, profile: PatientProfile, robot_logs: Sequence[LogSource]) -> None:
        """Continue from a saved state: the networks after the last session and the robot
        sessions' logs so far (validated here, once), as a resumed run rebuilds them."""
        self.robot_logs = [
            self._validated(log, f"robot session log {i + 1}") for i, log in enumerate(robot_logs)
        ]
        self.profile = profile

    def _learn(
        self,
        profile: PatientProfile,
        mode: Tracker,
        rng: np.random.Generator,
        progress: Progress | None,
    ) -> SessionResult:
        config = self.config
        goal = dataclasses.replace(config.goal, mode=mode)
        _report(progress, "goal")
        if mode is Tracker.NEUTRAL:
            episodes = run_goal(profile.patient, profile.therapist, goal, rng)
            epsilon, validation = goal.epsilon, "neutral mode: no reshaping to validate"
        else:
            episodes, report = validated_goal(
                profile.patient,
                profile.therapist,
                goal,
                rng,
                target=self.expected_score,
                threshold=config.threshold,
                min_episodes=config.min_episodes,
                max_retries=config.max_retries,
            )
            epsilon, validation = report.epsilon, report.message
        _report(progress, "irl")
        learned = learn(build_mdp(profile), episodes, config.learning)
        self.profile = profile
        return SessionResult(profile, episodes, learned, mode, epsilon, validation)

    def offline(self, rng: np.random.Generator, progress: Progress | None = None) -> SessionResult:
        """Steps 1-6: networks from the questionnaire and therapist logs, GOAL, MCE-IRL, policy.

        Args:
            rng: the randomness of GOAL's episodes.
            progress: called with each stage's name as it starts (see ``STAGES``).
        """
        _report(progress, "networks")
        profile = self.offline_profile()
        self.robot_logs = []
        return self._learn(profile, Tracker.NEUTRAL, rng, progress)

    def update(
        self, log: LogSource, rng: np.random.Generator, progress: Progress | None = None
    ) -> SessionResult:
        """Steps 3-6 after a robot session: update the networks with its log, relearn.

        Args:
            log: the session's log (a DataFrame, a CSV file or a validated
                :class:`~caresser_gym.records.logs.SessionLog`). It is validated once, first:
                a bad log raises and leaves the current model untouched. Afterwards it is
                ``robot_logs[-1]``.
            rng: the randomness of GOAL's episodes.
            progress: called with each stage's name as it starts (see ``STAGES``), e.g. to
                show an update's progress while a patient waits.
        """
        if self.profile is None:
            raise ValueError("run offline() before update(): there is no model to update yet")
        c = self.config
        log = self._validated(log, "robot session log")
        _report(progress, "networks")
        robot_logs = [*self.robot_logs, log]
        if c.update == "blend":
            patient = update_bn_model(self.profile.patient, log, c.alpha, c.log_prior_weight)
            therapist = self.profile.therapist
            if c.update_therapist:
                therapist = update_bn_model(therapist, log, c.alpha, c.log_prior_weight)
        else:
            prior = self._prior()
            patient = dirichlet_posterior(
                prior.patient, [*self.therapist_logs, *robot_logs], c.confidence
            )
            therapist_history = [*self.therapist_logs, *(robot_logs if c.update_therapist else [])]
            therapist = dirichlet_posterior(prior.therapist, therapist_history, c.confidence)
        mode = tracker_mode(self.expected_score, score(log), c.threshold)
        result = self._learn(
            dataclasses.replace(self.profile, patient=patient, therapist=therapist),
            mode,
            rng,
            progress,
        )
        self.robot_logs = robot_logs
        return result


def _report(progress: Progress | None, stage: str) -> None:
    if progress is not None:
        progress(stage)


__all__ = [
    "STAGES",
    "Caresser",
    "CaresserConfig",
    "Progress",
    "SessionResult",
    "mean_score",
    "score",
]
