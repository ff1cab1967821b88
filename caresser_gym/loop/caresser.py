"""The CARESSER loop (Alg. 3, Fig. 4): offline phase, then session after session online.

Offline (Steps 1-6): the questionnaire and the therapist-session logs build the patient and
therapist networks; GOAL simulates episodes; MCE-IRL learns a reward R(s, a) from them on the
exercise MDP; value iteration turns it into the robot's first policy.

Online (Steps 7, 3-6), after every robot session: the session log updates both networks
(Alg. 1, or the Dirichlet alternative); the performance tracker compares the session's score
c_s with the therapist-session average m_s; GOAL reruns in the tracker's mode with the
validation loop; a new reward and policy are learnt for the next session.

:class:`Caresser` holds that state and works with real logs: a deployment calls
:meth:`Caresser.update` with each session's log, and with the therapist's report sheet of the
session when there is one (Sect. 6.8: a 1-5 rating of every robot action and the level he deemed
correct). :mod:`caresser_gym.studies.rundir` plays the whole study in simulation with it.

Every choice of the loop is a switch of :class:`CaresserConfig` (issue 16):

* ``update``, the patient network's online rule: ``"blend"`` (Alg. 1; with
  ``log_prior_weight = 0`` the literal algorithm, 10 by default), ``"dirichlet"`` (counts on the
  questionnaire prior) or ``"frozen"`` (no update: the offline policy for every session, the
  counterfactual that isolates the online phase). :data:`UPDATE_RULES` names the four.
* ``therapist_update``: ``"robot-log"`` (Alg. 3 line 4: the robot's own log updates the
  therapist network), ``"none"``, or ``"corrections"`` (the therapist's labels from the report
  sheet, ``correction_weight`` observations each, counted on the questionnaire prior with his
  own sessions).
* ``validation``: the validation loop's criterion (:mod:`caresser_gym.sim.goal`): ``"episodes"``
  (the paper's: a quarter of GOAL's episodes within thr of m_s), ``"mean"`` (GOAL's mean within
  thr) or ``"policy"`` (the learnt policy's exact expected attempts on the patient model within
  thr: it validates what the robot will play; each try fits MCE-IRL).
* ``tracker``: False keeps GOAL neutral (no reshaping) after every session.
* ``learning.policy``: the played policy's form (greedy, Boltzmann or the MCE soft policy,
  :mod:`caresser_gym.learning.policy`).
* ``adaptation``: None (the paper's fixed exercise) or the settings of exercise adaptation
  (:mod:`caresser_gym.loop.adaptation`): after every robot session the result carries the
  tracker's saturation and the proposed exercise of the next session.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from caresser_gym._checks import SettingError, check_int, check_number
from caresser_gym.bn.inference import therapist_level_table
from caresser_gym.bn.learning import (
    DEFAULT_ALPHA,
    DirichletBelief,
    dirichlet_posterior,
    update_bn_model,
)
from caresser_gym.bn.models import TherapistModel
from caresser_gym.bn.questionnaire import MAX_SCORE, Questionnaire, questionnaire_cpds
from caresser_gym.learning.evaluation import expected_attempts
from caresser_gym.learning.policy import LearnedPolicy, LearningConfig, learn
from caresser_gym.loop.adaptation import (
    AdaptationConfig,
    ExerciseProposal,
    blend_on_exercise,
    log_exercise,
    propose_after,
)
from caresser_gym.patients.difficulty import ExerciseChoice, exercise_choice, outcome_table_on
from caresser_gym.patients.profile import (
    PatientProfile,
    profile_from_questionnaire,
    therapist_log_paths,
)
from caresser_gym.records.episodes import Episodes
from caresser_gym.records.logs import LogSource, SessionLog, session_log
from caresser_gym.sim.goal import (
    Criterion,
    EpisodesWithin,
    GoalConfig,
    LoggedTiming,
    MeanWithin,
    TimingRule,
    Tracker,
    Verdict,
    simulate,
    tracker_mode,
    validated_simulate,
)
from caresser_gym.sim.saturation import SaturationReport
from caresser_gym.task.exercise import DEFAULT_TIMEOUT
from caresser_gym.task.mdp import ExerciseMDP

CHOICES: dict[str, tuple[str, ...]] = {
    "offline": ("blend", "dirichlet"),
    "update": ("blend", "dirichlet", "frozen"),
    "therapist_update": ("robot-log", "none", "corrections"),
    "validation": ("episodes", "mean", "policy"),
}
"""The accepted values of :class:`CaresserConfig`'s string settings (the CLI's choices)."""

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
        update: how each robot session updates the patient network online: ``"blend"`` (Alg. 1,
            the paper's), ``"dirichlet"`` (see :mod:`caresser_gym.bn.learning`) or
            ``"frozen"`` (nothing is updated or relearnt: the offline policy plays every
            session).
        alpha: learning rate of Alg. 1.
        log_prior_weight: pseudo-observations of the current model in Alg. 1's session model
            (line 5; 0 = raw frequencies, the literal algorithm). Sessions have about ten moves, so
            raw frequencies are 0/1 in most columns and, blended at alpha = 0.6, drag the model
            away from the patient; 10 keeps single observations from dominating.
        confidence: the Dirichlet prior's pseudo-observations per CPD column.
        therapist_update: what updates the therapist network after a robot session:
            ``"robot-log"`` (the robot's own log, by ``update``'s rule: Alg. 3, line 4),
            ``"none"``, or ``"corrections"`` (the therapist's labels, see
            :meth:`Caresser.update`).
        correction_weight: observations each label of the therapist counts for (> 0).
        threshold: thr of the performance tracker, in attempts.
        tracker: run the performance tracker (False: GOAL stays neutral after every session).
        validation: the validation loop's criterion: ``"episodes"`` (the paper's, with
            ``min_episode_fraction``), ``"mean"`` or ``"policy"`` (module docstring).
        min_episode_fraction: the paper's criterion needs this fraction of GOAL's episodes
            within ``threshold`` of the expected score (n = fraction x N x M).
        max_retries: of the validation loop.
        sessions: robot sessions to simulate (0: the offline phase only, for a real patient
            whose sessions are folded in one log at a time).
        floor: uniform mixing applied to the questionnaire's CPDs.
        timeout: seconds (reaction-time bins and simulated logs).
        adaptation: exercise adaptation's settings (None: the exercise is fixed, the paper's
            loop); it needs ``update="blend"`` (the networks are moved between exercises).
    """

    goal: GoalConfig = dataclasses.field(default_factory=GoalConfig)
    learning: LearningConfig = dataclasses.field(default_factory=LearningConfig)
    offline: str = "dirichlet"
    update: str = "blend"
    alpha: float = DEFAULT_ALPHA
    log_prior_weight: float = 10.0
    confidence: float = 10.0
    therapist_update: str = "robot-log"
    correction_weight: float = 3.0
    threshold: float = 1.0
    tracker: bool = True
    validation: str = "episodes"
    min_episode_fraction: float = 0.25
    max_retries: int = 6
    sessions: int = 6
    floor: float = 0.0
    timeout: float = DEFAULT_TIMEOUT
    adaptation: AdaptationConfig | None = None

    def __post_init__(self) -> None:
        for name, allowed in CHOICES.items():
            if getattr(self, name) not in allowed:
                raise ValueError(
                    f"{name} must be one of {list(allowed)}, got {getattr(self, name)!r}"
                )
        if not isinstance(self.tracker, bool):
            raise SettingError("tracker", "True or False", self.tracker)
        check_number("correction_weight", self.correction_weight, low=0, low_open=True)
        check_number("alpha", self.alpha, low=0, high=1)
        check_number("log_prior_weight", self.log_prior_weight, low=0)
        check_number("confidence", self.confidence, low=0, low_open=True)
        check_number("threshold", self.threshold, low=0)
        check_number(
            "min_episode_fraction", self.min_episode_fraction, low=0, high=1, low_open=True
        )
        check_int("max_retries", self.max_retries, minimum=0)
        check_int("sessions", self.sessions, minimum=0)
        check_number("floor", self.floor, low=0, high=1, high_open=True)
        check_number("timeout", self.timeout, low=0, low_open=True, unit="seconds")
        if self.adaptation is not None:
            if not isinstance(self.adaptation, AdaptationConfig):
                raise TypeError(
                    "adaptation must be an AdaptationConfig or None, got "
                    f"{type(self.adaptation).__name__}"
                )
            if self.update != "blend":
                raise ValueError(
                    f"adaptation needs update='blend' (Alg. 1), got update={self.update!r}"
                )

    @property
    def min_episodes(self) -> int:
        return max(1, round(self.min_episode_fraction * self.goal.n_episodes))

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data["goal"]["mode"] = self.goal.mode.value
        if self.goal.timing is None:  # the level-only loop: the files of earlier versions
            del data["goal"]["timing"]
        if self.adaptation is None:  # a fixed exercise: the files of earlier versions
            del data["adaptation"]
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CaresserConfig:
        """The inverse of :meth:`to_dict`; also reads the settings of earlier versions
        (``update_therapist`` and the learning's ``deterministic``)."""
        data = dict(data)
        goal, learning = dict(data.pop("goal")), dict(data.pop("learning"))
        goal["mode"] = Tracker(goal["mode"])
        if goal.get("timing") is not None:
            goal["timing"] = TimingRule(**goal["timing"])
        if data.get("adaptation") is not None:
            data["adaptation"] = AdaptationConfig.from_dict(data["adaptation"])
        if "update_therapist" in data:
            data["therapist_update"] = "robot-log" if data.pop("update_therapist") else "none"
        if "deterministic" in learning:
            learning["policy"] = "greedy" if learning.pop("deterministic") else "boltzmann"
        return cls(goal=GoalConfig(**goal), learning=LearningConfig(**learning), **data)


UPDATE_RULES: dict[str, dict[str, Any]] = {
    "frozen": {"update": "frozen"},
    "literal": {"update": "blend", "log_prior_weight": 0.0},
    "default": {"update": "blend", "log_prior_weight": 10.0},
    "dirichlet": {"update": "dirichlet"},
}
"""The update-rule counterfactuals of issue 16, as :class:`CaresserConfig` changes
(``dataclasses.replace(config, **UPDATE_RULES[name])``): the offline policy for every session;
Alg. 1 as printed (raw session frequencies blended at alpha); today's default (10
pseudo-observations of the current model in line 5); the Dirichlet posterior."""


def score(log: SessionLog) -> float:
    """A session's score: its number of attempts (patient moves); fewer is better."""
    return float(log.n_moves)


def mean_score(logs: Sequence[SessionLog]) -> float:
    """m_s: the average score over sessions."""
    if not logs:
        raise ValueError("the average score m_s needs at least one session log")
    return float(np.mean([score(log) for log in logs]))


@dataclasses.dataclass(frozen=True, eq=False)
class SessionResult:
    """The outcome of one pass of Alg. 3.

    Attributes:
        profile: the networks after this pass.
        episodes: GOAL's episodes the policy was learnt from.
        learned: the reward and the policy for the next session.
        mode: the tracker's mode GOAL ran in.
        epsilon: the reshaping probability of the returned episodes.
        validation: the validation loop's message.
        outcome_table: (L, 3, K, 7) the patient model GOAL and the MDP used (on the exercise
            of the session just played).
        level_table: (3, K, L) the therapist model GOAL used.
        timing: when GOAL's therapist offered (:meth:`Caresser.goal_timing`; None: at once).
        proposal: exercise adaptation's decision for the next session, with the tracker's
            saturation (None without ``config.adaptation``, and after the offline phase).
    """

    profile: PatientProfile
    episodes: Episodes
    learned: LearnedPolicy
    mode: Tracker
    epsilon: float
    validation: str
    outcome_table: np.ndarray | None = None
    level_table: np.ndarray | None = None
    timing: TimingRule | LoggedTiming | None = None
    proposal: ExerciseProposal | None = None

    @property
    def saturation(self) -> SaturationReport | None:
        """The tracker's saturation after the session this pass learnt from (exercise
        adaptation only; :mod:`caresser_gym.sim.saturation`)."""
        return None if self.proposal is None else self.proposal.saturation

    @property
    def planned_attempts(self) -> float:
        """The policy's exact expected attempts on the patient model (what the robot plans)."""
        table = self.profile.outcome_table if self.outcome_table is None else self.outcome_table
        timed = self.learned.policy.n_levels != table.shape[0]  # a timed policy has 3 L actions
        mdp = ExerciseMDP.from_outcome_table(table, timing=timed)
        return expected_attempts(mdp, self.learned.policy)


@dataclasses.dataclass(frozen=True, eq=False)
class PolicyWithin:
    """The validation criterion ``"policy"``: MCE-IRL on the run's episodes, then the learnt
    policy's exact expected attempts on the patient model must lie within ``threshold`` of the
    target. It judges what the robot will play; the learnt policy comes back as the verdict's
    detail, so the chosen run is not fitted twice."""

    mdp: ExerciseMDP
    learning: LearningConfig
    target: float
    threshold: float

    @property
    def description(self) -> str:
        return f"the learnt policy's expected attempts within {self.threshold:g} of {self.target:g}"

    def __call__(self, episodes: Episodes) -> Verdict:
        learned = learn(self.mdp, episodes, self.learning)
        value = expected_attempts(self.mdp, learned.policy)
        gap = abs(value - self.target)
        met = gap <= self.threshold
        return Verdict(met, value, (float(met), -gap), f"expected attempts {value:.2f}", learned)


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
        self.robot_ratings: list[np.ndarray] = []
        self.robot_labels: list[np.ndarray] = []
        self.profile: PatientProfile | None = None
        self.last: SessionResult | None = None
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

    @property
    def own_exercise(self) -> ExerciseChoice:
        """The patient's own exercise: the questionnaire's, which the networks describe."""
        return exercise_choice(self.questionnaire.rule, self.questionnaire.digits)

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

    def restore(
        self,
        profile: PatientProfile,
        robot_logs: Sequence[LogSource],
        *,
        labels: Sequence[np.ndarray | None] | None = None,
        last: SessionResult | None = None,
    ) -> None:
        """Continue from a saved state: the networks after the last session and the robot
        sessions' logs so far (validated here, once), as a resumed run rebuilds them.

        Args:
            profile: the networks after the last session.
            robot_logs: the robot sessions' logs, in order.
            labels: the therapist's labels of each robot session, one (M,) array per log (see
                :meth:`update`; -1: none), which ``therapist_update="corrections"`` goes on
                counting; None (for all sessions or for one) means the session had none.
            last: the last session's result; a ``"frozen"`` loop needs it (its policy).

        Raises:
            ValueError: a bad log, or labels of another number, length or range (nothing is
                changed then).
        """
        logs = [
            self._validated(log, f"robot session log {i + 1}") for i, log in enumerate(robot_logs)
        ]
        labels = [None] * len(logs) if labels is None else list(labels)
        if len(labels) != len(logs):
            raise ValueError(
                f"labels must hold one entry per robot session log ({len(logs)}), got {len(labels)}"
            )
        self.robot_labels = [
            _session_labels(log, x, f"labels of robot session {k}")
            for k, (log, x) in enumerate(zip(logs, labels, strict=True), start=1)
        ]
        self.robot_logs = logs
        self.robot_ratings = []
        self.profile = profile
        self.last = last

    def _tables(
        self,
        profile: PatientProfile,
        robot_logs: Sequence[SessionLog],
        robot_labels: Sequence[np.ndarray],
    ) -> tuple[np.ndarray, np.ndarray]:
        """The (L, 3, K, 7) patient and (3, K, L) therapist tables GOAL and the MDP use, given
        the networks and the robot sessions so far: here the networks compiled (with exercise
        adaptation, the patient's moved to the exercise of the latest session); a subclass
        (:class:`caresser_gym.loop.personalise.HybridCaresser`) models them otherwise."""
        table = profile.outcome_table
        adaptation, own = self.config.adaptation, self.own_exercise
        if adaptation is not None and robot_logs:
            played = log_exercise(robot_logs[-1], own)
            table = outcome_table_on(profile.patient, played, own, adaptation.response)
        return table, therapist_level_table(profile.therapist)

    def criterion(self, mdp: ExerciseMDP) -> Criterion:
        """The validation loop's criterion of ``config.validation`` for a patient model."""
        c, target = self.config, self.expected_score
        if c.validation == "episodes":
            return EpisodesWithin(target, c.threshold, c.min_episodes)
        if c.validation == "mean":
            return MeanWithin(target, c.threshold)
        return PolicyWithin(mdp, c.learning, target, c.threshold)

    def goal_timing(self) -> TimingRule | LoggedTiming | None:
        """When GOAL's therapist offers the level: None in a level-only loop; else the waits
        of the therapist's own sessions where they carry them (his most frequent moment at
        each (ES, ATT), :class:`LoggedTiming`), and the settings' :class:`TimingRule` at the
        (ES, ATT) where no wait was logged (all of them when no session logs waits, as the
        bundled patient's)."""
        rule = self.config.goal.timing
        timed = [log for log in self.therapist_logs if log.moment is not None]
        if rule is None or not timed:
            return rule
        return LoggedTiming.from_logs(timed, fallback=rule)

    def _learn(
        self,
        profile: PatientProfile,
        mode: Tracker,
        rng: np.random.Generator,
        robot_logs: Sequence[SessionLog] = (),
        robot_labels: Sequence[np.ndarray] = (),
        progress: Progress | None = None,
    ) -> SessionResult:
        config = self.config
        goal = dataclasses.replace(config.goal, mode=mode, timing=self.goal_timing())
        outcome_table, level_table = self._tables(profile, robot_logs, robot_labels)
        # With GOAL's timing rule the robot learns the moment of the offer too (task.timing).
        mdp = ExerciseMDP.from_outcome_table(outcome_table, timing=goal.timing is not None)
        learned = None
        _report(progress, "goal")
        if mode is Tracker.NEUTRAL:
            episodes = simulate(
                outcome_table,
                level_table,
                goal.n_episodes,
                rng,
                mode=mode,
                epsilon=goal.epsilon,
                patient_argmax=goal.patient_argmax,
                timing=goal.timing,
            )
            epsilon, validation = goal.epsilon, "neutral mode: no reshaping to validate"
        else:
            episodes, report = validated_simulate(
                outcome_table,
                level_table,
                goal,
                rng,
                target=self.expected_score,
                threshold=config.threshold,
                max_retries=config.max_retries,
                criterion=self.criterion(mdp),
            )
            epsilon, validation = report.epsilon, report.message
            learned = report.detail  # the policy criterion's fit of the chosen run
        _report(progress, "irl")
        if learned is None:
            learned = learn(mdp, episodes, config.learning)
        self.profile = profile
        self.last = SessionResult(
            profile,
            episodes,
            learned,
            mode,
            epsilon,
            validation,
            outcome_table,
            level_table,
            goal.timing,
        )
        return self.last

    def offline(self, rng: np.random.Generator, progress: Progress | None = None) -> SessionResult:
        """Steps 1-6: networks from the questionnaire and therapist logs, GOAL, MCE-IRL, policy.

        Args:
            rng: the randomness of GOAL's episodes.
            progress: called with each stage's name as it starts (see ``STAGES``).
        """
        _report(progress, "networks")
        profile = self.offline_profile()
        self.robot_logs, self.robot_ratings, self.robot_labels = [], [], []
        return self._learn(profile, Tracker.NEUTRAL, rng, progress=progress)

    def update(
        self,
        log: LogSource,
        rng: np.random.Generator,
        progress: Progress | None = None,
        *,
        ratings: Sequence[float] | np.ndarray | None = None,
        corrections: Sequence[float] | np.ndarray | None = None,
    ) -> SessionResult:
        """Steps 3-6 after a robot session: update the networks with its log, relearn.

        Args:
            log: the session's log (a DataFrame, a CSV file or a validated
                :class:`~caresser_gym.records.logs.SessionLog`). It is validated once, first:
                a bad log raises and leaves the current model untouched. Afterwards it is
                ``robot_logs[-1]``.
            rng: the randomness of GOAL's episodes.
            ratings: the therapist's report sheet (Sect. 6.8), one entry per logged move: his
                rating 1..5 of the level the robot gave, NaN where he did not rate it.
            corrections: one entry per logged move: the level he deemed correct, NaN or -1
                where he noted none. A move rated 5 without a correction counts as a correction
                to the level given. These labels update the therapist network when
                ``therapist_update="corrections"``; they are kept in ``robot_labels``
                (-1: none) and the ratings in ``robot_ratings`` either way.
            progress: called with each stage's name as it starts (see ``STAGES``), e.g. to
                show an update's progress while a patient waits.

        Raises:
            ValueError: a bad log, or ratings / corrections of another length or out of range
                (nothing is updated then).
        """
        if self.profile is None:
            raise ValueError("run offline() before update(): there is no model to update yet")
        c = self.config
        log = self._validated(log, "robot session log")
        rated, labels = report_sheet(log, ratings, corrections)
        if c.update == "frozen" and self.last is None:
            raise ValueError(
                "a frozen loop restored without its last result cannot play the offline policy "
                "again: pass restore(..., last=...)"
            )
        _report(progress, "networks")
        robot_logs = [*self.robot_logs, log]
        robot_labels = [*self.robot_labels, labels]
        if c.update == "frozen":
            self.robot_logs, self.robot_labels = robot_logs, robot_labels
            self.robot_ratings = [*self.robot_ratings, rated]
            self.last = dataclasses.replace(
                self.last, validation="frozen: the offline policy plays every session"
            )
            return self.last
        if c.adaptation is not None:  # the log in its exercise's terms (loop.adaptation)
            own = self.own_exercise
            played = log_exercise(log, own)
            patient = blend_on_exercise(
                self.profile.patient,
                log,
                played,
                own,
                c.adaptation.response,
                c.alpha,
                c.log_prior_weight,
            )
        elif c.update == "blend":
            patient = update_bn_model(self.profile.patient, log, c.alpha, c.log_prior_weight)
        else:
            prior = self._prior()
            patient = dirichlet_posterior(
                prior.patient, [*self.therapist_logs, *robot_logs], c.confidence
            )
        therapist = self._therapist_after(log, robot_logs, robot_labels)
        mode = Tracker.NEUTRAL
        if c.tracker:
            mode = tracker_mode(self.expected_score, score(log), c.threshold)
        result = self._learn(
            dataclasses.replace(self.profile, patient=patient, therapist=therapist),
            mode,
            rng,
            robot_logs,
            robot_labels,
            progress,
        )
        if c.adaptation is not None:
            proposal = propose_after(
                result.profile.patient,
                result.learned.policy,
                robot_logs,
                self.own_exercise,
                target=self.expected_score,
                threshold=c.threshold,
                config=c.adaptation,
            )
            result = self.last = dataclasses.replace(result, proposal=proposal)
        self.robot_logs, self.robot_labels = robot_logs, robot_labels
        self.robot_ratings = [*self.robot_ratings, rated]
        return result

    def _therapist_after(
        self,
        log: SessionLog,
        robot_logs: Sequence[SessionLog],
        robot_labels: Sequence[np.ndarray],
    ) -> TherapistModel:
        """The therapist network after a robot session, by ``config.therapist_update``."""
        c = self.config
        current = self.profile.therapist
        if c.therapist_update == "robot-log":
            if c.update == "blend":
                return update_bn_model(current, log, c.alpha, c.log_prior_weight)
            history = [*self.therapist_logs, *robot_logs]
            return dirichlet_posterior(self._prior().therapist, history, c.confidence)
        if c.therapist_update == "none":
            if c.update == "blend":
                return current
            return dirichlet_posterior(self._prior().therapist, self.therapist_logs, c.confidence)
        # "corrections": the therapist's own sessions and his labels, counted on the prior.
        belief = DirichletBelief(self._prior().therapist, c.confidence)
        for therapist_log in self.therapist_logs:
            belief = belief.update(therapist_log)
        counts = dict(belief.counts)
        counts["tab_given_es_att"] = counts["tab_given_es_att"] + c.correction_weight * (
            label_counts(robot_logs, robot_labels, current.n_levels, current.max_attempts)
        )
        return DirichletBelief(belief.prior, c.confidence, counts).model


def report_sheet(
    log: SessionLog,
    ratings: Sequence[float] | np.ndarray | None,
    corrections: Sequence[float] | np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """The therapist's report sheet of a session, checked: (M,) ratings (NaN: not rated) and
    (M,) labels, the level he deemed correct at each move (-1: none).

    A move rated 5 (the right level) without a correction is labelled with the level given.

    Raises:
        ValueError: an entry count other than the log's moves, a rating outside 1..5, or a
            correction that is not a level of the log.
    """
    moves = log.n_moves
    rated = np.full(moves, np.nan)
    if ratings is not None:
        rated = np.asarray(ratings, dtype=np.float64).ravel()
        if rated.shape != (moves,):
            raise ValueError(
                f"ratings must have one entry per logged move ({moves}), got {rated.size}"
            )
        given = rated[~np.isnan(rated)]
        if np.any((given < 1) | (given > MAX_SCORE)) or np.any(~np.isfinite(given)):
            raise ValueError(f"ratings must lie in 1..5 (NaN: not rated), got {rated.tolist()}")
    labels = np.full(moves, -1, dtype=np.int64)
    if corrections is not None:
        noted = np.asarray(corrections, dtype=np.float64).ravel()
        if noted.shape != (moves,):
            raise ValueError(
                f"corrections must have one entry per logged move ({moves}), got {noted.size}"
            )
        some = ~np.isnan(noted) & (noted != -1)
        bad = some & ((noted < 0) | (noted >= log.n_levels) | (noted != np.round(noted)))
        if np.any(bad):
            raise ValueError(
                f"corrections must be levels 0..{log.n_levels - 1} (NaN or -1: none), got "
                f"{noted[bad].tolist()}"
            )
        labels[some] = noted[some].astype(np.int64)
    right = (labels < 0) & (rated == MAX_SCORE)
    labels[right] = log.tab[right]
    return rated, labels


def _session_labels(log: SessionLog, labels: np.ndarray | None, source: str) -> np.ndarray:
    """(M,) int64 labels of a session's moves (-1: none), checked against its log."""
    if labels is None:
        return np.full(log.n_moves, -1, dtype=np.int64)
    raw = np.asarray(labels)
    if raw.shape != (log.n_moves,) or not np.issubdtype(raw.dtype, np.integer):
        raise ValueError(
            f"{source} must be {log.n_moves} integers (one per logged move), got an array of "
            f"shape {raw.shape} and dtype {raw.dtype}"
        )
    raw = raw.astype(np.int64)
    bad = (raw < -1) | (raw >= log.n_levels)
    if bad.any():
        raise ValueError(
            f"{source} must be levels 0..{log.n_levels - 1} (-1: none), got {int(raw[bad][0])} "
            f"at move {int(np.flatnonzero(bad)[0])}"
        )
    return raw


def label_counts(
    logs: Sequence[SessionLog], labels: Sequence[np.ndarray], n_levels: int, max_attempts: int
) -> np.ndarray:
    """(L, 3, K) the therapist's labels (-1: none) counted at the (ES, ATT) of their moves, the
    layout of the therapist network's ``P(TAB | ES, ATT)``."""
    counts = np.zeros((n_levels, 3, max_attempts))
    for log, label in zip(logs, labels, strict=True):
        some = label >= 0
        np.add.at(counts, (label[some], log.es[some], log.att[some]), 1.0)
    return counts


def _report(progress: Progress | None, stage: str) -> None:
    if progress is not None:
        progress(stage)


__all__ = [
    "CHOICES",
    "STAGES",
    "UPDATE_RULES",
    "Caresser",
    "CaresserConfig",
    "PolicyWithin",
    "Progress",
    "SessionResult",
    "label_counts",
    "mean_score",
    "report_sheet",
    "score",
]
