"""The CARESSER loop (Alg. 3, Fig. 4): offline phase, then session after session online.

Offline (Steps 1-6): the questionnaire and the therapist-session logs build the patient and
therapist networks; GOAL simulates episodes; MCE-IRL learns a reward R(s, a) from them on the
exercise MDP; value iteration turns it into the robot's first policy.

Online (Steps 7, 3-6), after every robot session: the session log updates both networks
(Alg. 1, or the Dirichlet alternative); the performance tracker compares the session's score
c_s with the therapist-session average m_s; GOAL reruns in the tracker's mode with the
validation loop; a new reward and policy are learnt for the next session.

:class:`Caresser` holds that state and works with real logs (a deployment calls
:meth:`Caresser.update` with each session's log). :func:`run_study` plays the whole study in
simulation against a virtual patient and therapist (:mod:`caresser_gym.virtual`), writing every
session's artefacts to a run directory, and resumes an interrupted run from its last completed
session with the same result as an uninterrupted one (each session's randomness is derived from
the seed and the session number only).

Run directory::

    config.json                the settings (a resumed run must match them)
    session_00/                offline phase
    session_<k>/               after robot session k = 1..sessions
        log.csv                the robot session's log (not in session_00)
        patient.bif, therapist.bif, profile.json   the networks after the update
        episodes.csv           GOAL's episodes, in the session-log schema
        reward.csv             the learnt R(s, a)
        policy.json            the policy for the next session
        metrics.json           the session's measures; written last, it marks completion
    summary.csv                one row per session (therapist and robot)
    plots/*.png
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from caresser_gym._io import read_json, write_atomic, write_json_atomic
from caresser_gym.bn.inference import patient_outcome_table
from caresser_gym.bn.learning import DEFAULT_ALPHA, dirichlet_posterior, update_bn_model
from caresser_gym.bn.questionnaire import Questionnaire, questionnaire_cpds
from caresser_gym.env import build_mdp
from caresser_gym.exercise import DEFAULT_TIMEOUT
from caresser_gym.goal import Episodes, GoalConfig, Tracker, run_goal, tracker_mode, validated_goal
from caresser_gym.logs import read_log, validate_log, write_log
from caresser_gym.metrics import action_match, level_distribution, model_distance
from caresser_gym.patients import (
    PatientProfile,
    load_profile_folder,
    profile_from_questionnaire,
    save_profile,
    therapist_session_logs,
)
from caresser_gym.policy import LearnedPolicy, LearningConfig, Policy, learn
from caresser_gym.virtual import VirtualPatient, VirtualTherapist, load_virtual

RUN_FORMAT = "caresser-run/1"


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
      sessions: robot sessions to play.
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
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f"alpha must be in [0, 1], got {self.alpha!r}")
        if not self.log_prior_weight >= 0:
            raise ValueError(f"log_prior_weight must be >= 0, got {self.log_prior_weight!r}")
        if not self.confidence > 0:
            raise ValueError(f"confidence must be > 0, got {self.confidence!r}")
        if not self.threshold >= 0:
            raise ValueError(f"threshold must be >= 0, got {self.threshold!r}")
        if not 0.0 < self.min_episode_fraction <= 1.0:
            raise ValueError(
                f"min_episode_fraction must be in (0, 1], got {self.min_episode_fraction!r}"
            )
        if (
            isinstance(self.sessions, bool)
            or not isinstance(self.sessions, int)
            or self.sessions < 1
        ):
            raise ValueError(f"sessions must be a positive int, got {self.sessions!r}")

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


def score(log: pd.DataFrame) -> float:
    """A session's score: its number of attempts (patient moves); fewer is better."""
    return float(len(log))


def mean_score(logs: list[pd.DataFrame]) -> float:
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
        therapist_logs: list[pd.DataFrame],
        config: CaresserConfig = CaresserConfig(),
    ) -> None:
        self.questionnaire = questionnaire
        self.config = config
        kw = {"n_levels": questionnaire.n_levels, "max_attempts": questionnaire.max_attempts}
        self.therapist_logs = [
            validate_log(log, source=f"therapist session log {i + 1}", **kw)
            for i, log in enumerate(therapist_logs)
        ]
        self.robot_logs: list[pd.DataFrame] = []
        self.profile: PatientProfile | None = None
        self.expected_score = mean_score(self.therapist_logs)

    @classmethod
    def from_folder(
        cls, folder: str | os.PathLike, config: CaresserConfig = CaresserConfig()
    ) -> Caresser:
        """A patient folder: ``questionnaire.json`` and ``therapist_session_*.csv``."""
        folder = Path(folder)
        questionnaire = Questionnaire.load(folder / "questionnaire.json")
        kw = {"n_levels": questionnaire.n_levels, "max_attempts": questionnaire.max_attempts}
        logs = [read_log(path, **kw) for path in therapist_session_logs(folder)]
        if not logs:
            raise ValueError(f"patient folder {str(folder)!r} has no therapist_session_*.csv logs")
        return cls(questionnaire, logs, config)

    def _prior(self) -> PatientProfile:
        q = self.questionnaire
        patient, therapist = questionnaire_cpds(q, floor=self.config.floor)
        return PatientProfile(patient, therapist, q.rule, q.digits, q.patient)

    def _learn(
        self, profile: PatientProfile, mode: Tracker, rng: np.random.Generator
    ) -> SessionResult:
        config = self.config
        goal = dataclasses.replace(config.goal, mode=mode)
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
        learned = learn(build_mdp(profile), episodes, config.learning)
        self.profile = profile
        return SessionResult(profile, episodes, learned, mode, epsilon, validation)

    def offline(self, rng: np.random.Generator) -> SessionResult:
        """Steps 1-6: networks from the questionnaire and therapist logs, GOAL, MCE-IRL, policy."""
        c = self.config
        profile = profile_from_questionnaire(
            self.questionnaire,
            self.therapist_logs,
            floor=c.floor,
            method=c.offline,
            alpha=c.alpha,
            confidence=c.confidence,
            prior_weight=c.log_prior_weight,
        )
        self.robot_logs = []
        return self._learn(profile, Tracker.NEUTRAL, rng)

    def update(self, log: pd.DataFrame, rng: np.random.Generator) -> SessionResult:
        """Steps 3-6 after a robot session: update the networks with its log, relearn.

        The log is validated first: a bad log raises and leaves the current model untouched.
        """
        if self.profile is None:
            raise ValueError("run offline() before update(): there is no model to update yet")
        q, c = self.questionnaire, self.config
        log = validate_log(
            log, n_levels=q.n_levels, max_attempts=q.max_attempts, source="robot session log"
        )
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
            dataclasses.replace(self.profile, patient=patient, therapist=therapist), mode, rng
        )
        self.robot_logs = robot_logs
        return result


# --- the simulated study ------------------------------------------------------------------------


def session_rng(seed: int, session: int, stream: int) -> np.random.Generator:
    """The generator of one session's stream (0 = learning, 1 = the played session)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(session), int(stream)]))


def session_dir(run_dir: Path, session: int) -> Path:
    return run_dir / f"session_{session:02d}"


def _write_session(
    folder: Path,
    result: SessionResult,
    metrics: dict[str, Any],
    log: pd.DataFrame | None,
    rng: np.random.Generator,
    timeout: float,
) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    if log is not None:
        write_log(
            log,
            folder / "log.csv",
            n_levels=result.profile.n_levels,
            max_attempts=result.profile.max_attempts,
        )
    save_profile(result.profile, folder)
    episodes_log = result.episodes.to_log(rng, timeout=timeout)
    write_log(
        episodes_log,
        folder / "episodes.csv",
        n_levels=result.profile.n_levels,
        max_attempts=result.profile.max_attempts,
    )
    reward = pd.DataFrame(
        result.learned.reward, columns=[f"lev_{a}" for a in range(result.profile.n_levels)]
    )
    reward.index.name = "state"
    write_atomic(folder / "reward.csv", lambda tmp: reward.to_csv(tmp))
    result.learned.policy.save(folder / "policy.json")
    write_json_atomic(folder / "metrics.json", metrics)  # last: marks the session complete


def _session_metrics(
    session: int,
    result: SessionResult,
    truth: VirtualPatient,
    therapist: VirtualTherapist,
    played: Episodes | None,
    log: pd.DataFrame | None,
) -> dict[str, Any]:
    profile = result.profile
    layout = result.learned.policy.layout
    live = np.flatnonzero(layout.reachable)
    truth_table = patient_outcome_table(truth.at_session(max(session, 1)))
    metrics: dict[str, Any] = {
        "session": session,
        "tracker_mode": result.mode.value,
        "epsilon": result.epsilon,
        "validation": result.validation,
        "goal_mean_attempts": float(result.episodes.attempts.mean()),
        "irl_converged": result.learned.converged,
        "irl_iterations": result.learned.iterations,
        "irl_feature_gap": result.learned.feature_gap,
        "policy_match_therapist": action_match(
            result.learned.policy.levels, therapist.preferred_levels(layout), live
        ),
        "model_distance_to_truth": model_distance(
            patient_outcome_table(profile.patient), truth_table
        ),
    }
    if played is not None and log is not None:
        real = played.mask[0]
        ratings = therapist.rate(layout, played.states[0, real], played.actions[0, real])
        metrics |= {
            "attempts": int(played.attempts[0]),
            "mistakes": int(played.mistakes[0]),
            "timeouts": int(played.timeouts[0]),
            "tokens_by_therapist": int(played.tokens_by_therapist[0]),
            "rating": float(ratings.mean()),
            "level_counts": played.level_counts[0].tolist(),
        }
    return metrics


def _check_run_dir(run_dir: Path, meta: dict[str, Any], resume: bool) -> None:
    config_file = run_dir / "config.json"
    if config_file.is_file():
        existing = read_json(config_file, "run configuration")
        if existing != meta:
            raise ValueError(
                f"run directory {str(run_dir)!r} holds a run with other settings; pass another "
                "directory or overwrite=True"
            )
        if not resume:
            raise ValueError(
                f"run directory {str(run_dir)!r} already holds a run; resume it or pass overwrite=True"
            )
    run_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(config_file, meta)


def completed_sessions(run_dir: str | os.PathLike) -> int:
    """The number of the last completed session in a run directory (-1 if none)."""
    last = -1
    run_dir = Path(run_dir)
    while (session_dir(run_dir, last + 1) / "metrics.json").is_file():
        last += 1
    return last


def run_study(
    patient_dir: str | os.PathLike,
    run_dir: str | os.PathLike,
    *,
    seed: int = 0,
    config: CaresserConfig = CaresserConfig(),
    truth: tuple[VirtualPatient, VirtualTherapist] | None = None,
    resume: bool = True,
    overwrite: bool = False,
    stop_after: int | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> pd.DataFrame:
    """Play the study for one patient in simulation: offline phase, then ``config.sessions``.

    Args:
      patient_dir: the patient's folder: questionnaire.json, therapist_session_*.csv, and the
        hidden truth in ``truth/`` (unless ``truth`` is given).
      run_dir: where the artefacts go.
      seed: the run's seed; the same seed gives byte-identical policies and logs.
      resume: continue from the last completed session of an existing run with the same
        settings.
      overwrite: delete an existing run directory first.
      stop_after: stop after this session (for tests of interruption).
      progress: called with each session's metrics.

    Returns:
      The summary table, one row per session (therapist sessions, then robot sessions).
    """
    patient_dir, run_dir = Path(patient_dir), Path(run_dir)
    if overwrite and run_dir.exists():
        shutil.rmtree(run_dir)
    caresser = Caresser.from_folder(patient_dir, config)
    virtual_patient, virtual_therapist = (
        truth if truth is not None else load_virtual(patient_dir / "truth")
    )
    meta = {
        "format": RUN_FORMAT,
        "patient": str(patient_dir),
        "seed": int(seed),
        "config": config.to_dict(),
    }
    meta = json.loads(json.dumps(meta))
    _check_run_dir(run_dir, meta, resume)
    done = completed_sessions(run_dir)
    last = config.sessions if stop_after is None else min(stop_after, config.sessions)
    q = caresser.questionnaire
    kw = {"n_levels": q.n_levels, "max_attempts": q.max_attempts}
    # Rebuild the state of a resumed run from its saved artefacts.
    if done >= 0:
        caresser.profile = load_profile_folder(session_dir(run_dir, done))
        caresser.robot_logs = [
            read_log(session_dir(run_dir, k) / "log.csv", **kw) for k in range(1, done + 1)
        ]
        policy = Policy.load(session_dir(run_dir, done) / "policy.json")
    for session in range(done + 1, last + 1):
        if session == 0:
            result = caresser.offline(session_rng(seed, 0, 0))
            played = log = None
        else:
            played, log = virtual_patient.play(
                policy.probabilities,
                session_rng(seed, session, 1),
                session=len(caresser.therapist_logs) + session,
                timeout=config.timeout,
            )
            result = caresser.update(log, session_rng(seed, session, 0))
        metrics = _session_metrics(session, result, virtual_patient, virtual_therapist, played, log)
        _write_session(
            session_dir(run_dir, session),
            result,
            metrics,
            log,
            session_rng(seed, session, 2),
            config.timeout,
        )
        policy = result.learned.policy
        if progress is not None:
            progress(metrics)
    summary = study_summary(
        run_dir, caresser.therapist_logs, virtual_therapist, caresser.questionnaire.max_attempts
    )
    write_atomic(run_dir / "summary.csv", lambda tmp: summary.to_csv(tmp, index=False))
    return summary


def study_summary(
    run_dir: str | os.PathLike,
    therapist_logs: list[pd.DataFrame],
    therapist: VirtualTherapist,
    max_attempts: int,
) -> pd.DataFrame:
    """One row per session: the therapist sessions from their logs, the robot's from metrics."""
    rows = []
    layout_kw = {"n_levels": therapist.model.n_levels, "max_attempts": max_attempts}
    for i, log in enumerate(therapist_logs, start=1):
        episodes = Episodes.from_log(log, **layout_kw)
        rows.append(
            {
                "phase": "therapist",
                "session": i,
                "attempts": int(episodes.attempts[0]),
                "mistakes": int(episodes.mistakes[0]),
                "timeouts": int(episodes.timeouts[0]),
                "tokens_by_therapist": int(episodes.tokens_by_therapist[0]),
                "mean_level": float(episodes.actions[episodes.mask].mean()),
            }
        )
    run_dir = Path(run_dir)
    for k in range(1, completed_sessions(run_dir) + 1):
        m = read_json(session_dir(run_dir, k) / "metrics.json", "session metrics")
        prev = read_json(session_dir(run_dir, k - 1) / "metrics.json", "session metrics")
        counts = np.asarray(m["level_counts"])
        rows.append(
            {
                "phase": "robot",
                "session": len(therapist_logs) + k,
                "attempts": m["attempts"],
                "mistakes": m["mistakes"],
                "timeouts": m["timeouts"],
                "tokens_by_therapist": m["tokens_by_therapist"],
                "mean_level": float(counts @ np.arange(len(counts)) / counts.sum()),
                "rating": m["rating"],
                "goal_mean_attempts": prev["goal_mean_attempts"],
                "policy_match_therapist": prev["policy_match_therapist"],
                "model_distance_to_truth": m["model_distance_to_truth"],
                "tracker_mode": m["tracker_mode"],
            }
        )
    return pd.DataFrame(rows)


__all__ = [
    "Caresser",
    "CaresserConfig",
    "SessionResult",
    "completed_sessions",
    "mean_score",
    "run_study",
    "score",
    "session_rng",
    "study_summary",
]


# --- the cohort study ---------------------------------------------------------------------------

PAPER = {
    "therapist_mean_attempts": 11.55,
    "robot_mean_attempts": 9.42,
    "goal_mean_attempts": 10.68,
    "therapist_sd": 2.34,
    "robot_sd": 1.73,
    "ratings": [3.51, 4.13, 4.38, 4.46, 4.78, 4.77],
    "robot_level_shares": [0.234, 0.135, 0.287, 0.165, 0.090, 0.044, 0.044],
    "therapist_level_shares": [0.199, 0.125, 0.261, 0.199, 0.120, 0.059, 0.034],
}
"""The paper's reported measures (Sect. 7.4, 8.3; Figs. 8, 9b, 11)."""


def run_cohort(
    out_dir: str | os.PathLike,
    *,
    seed: int = 0,
    config: CaresserConfig = CaresserConfig(),
    size: dict[str, int] | None = None,
    progress: Callable[[str, dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """The study of Sect. 7-8 in simulation: every patient of :func:`caresser_gym.virtual.cohort`.

    For each patient the virtual therapist answers the questionnaire and plays the therapist
    sessions (``out_dir/patients/<name>``), then :func:`run_study` plays the robot sessions
    (``out_dir/runs/<name>``, resumable). The measures of the paper are aggregated into the
    returned dictionary, which is also written to ``out_dir/results.json``.
    """
    from caresser_gym.metrics import action_match_matrix, performance_sd
    from caresser_gym.virtual import cohort, write_study_folder

    out_dir = Path(out_dir)
    people = cohort(np.random.default_rng(np.random.SeedSequence([int(seed), 0])), size=size)
    therapist_attempts, robot_attempts, goal_attempts, ratings = [], [], [], []
    therapist_levels, robot_counts, therapist_policies, robot_policies = [], [], [], []
    names = []
    for i, (patient, therapist) in enumerate(people):
        folder = out_dir / "patients" / patient.name
        if not (folder / "truth" / "virtual.json").is_file():
            write_study_folder(
                folder,
                patient,
                therapist,
                np.random.default_rng(np.random.SeedSequence([int(seed), 1, i])),
            )
        callback = None if progress is None else (lambda m, name=patient.name: progress(name, m))
        summary = run_study(
            folder,
            out_dir / "runs" / patient.name,
            seed=seed,
            config=config,
            truth=(patient, therapist),
            progress=callback,
        )
        names.append(patient.name)
        t_rows, r_rows = (
            summary[summary["phase"] == "therapist"],
            summary[summary["phase"] == "robot"],
        )
        therapist_attempts.append(t_rows["attempts"].to_list())
        robot_attempts.append(r_rows["attempts"].to_list())
        goal_attempts.append(r_rows["goal_mean_attempts"].to_list())
        ratings.append(r_rows["rating"].to_list())
        run = out_dir / "runs" / patient.name
        robot_counts.append(
            np.sum(
                [
                    read_json(session_dir(run, k) / "metrics.json", "metrics")["level_counts"]
                    for k in range(1, config.sessions + 1)
                ],
                axis=0,
            )
        )
        robot_policies.append(
            np.stack(
                [
                    Policy.load(session_dir(run, k) / "policy.json").levels
                    for k in range(config.sessions)
                ]
            )
        )
        caresser = Caresser.from_folder(folder, config)
        therapist_levels.append(
            np.concatenate(
                [
                    log["assistance"].str.removeprefix("lev_").astype(int).to_numpy()
                    for log in caresser.therapist_logs
                ]
            )
        )
        therapist_policies.append(_therapist_policies(caresser))
    n_levels = people[0][0].model.n_levels
    layout_live = np.flatnonzero(
        Policy.uniform(n_levels, people[0][0].model.max_attempts).layout.reachable
    )
    therapist_shares = level_distribution(np.concatenate(therapist_levels), n_levels)
    robot_total = np.sum(robot_counts, axis=0)
    results = {
        "patients": names,
        "therapist_attempts": therapist_attempts,
        "robot_attempts": robot_attempts,
        "goal_attempts": goal_attempts,
        "ratings": ratings,
        "therapist_sd": performance_sd(np.array(therapist_attempts)).tolist(),
        "robot_sd": performance_sd(np.array(robot_attempts)).tolist(),
        "level_shares": [therapist_shares.tolist(), (robot_total / robot_total.sum()).tolist()],
        "therapist_match": action_match_matrix(therapist_policies, layout_live).tolist(),
        "robot_match": action_match_matrix(robot_policies, layout_live).tolist(),
    }
    write_json_atomic(out_dir / "results.json", results)
    return results


def _therapist_policies(caresser: Caresser) -> np.ndarray:
    """(N, S) the therapist's policy after each therapist session: the greedy level of the
    therapist network fitted on the sessions so far (what Fig. 12a compares)."""
    prior = caresser._prior()
    layout = Policy.uniform(prior.n_levels, prior.max_attempts).layout
    policies, therapist = [], prior.therapist
    for log in caresser.therapist_logs:
        therapist = update_bn_model(
            therapist, log, caresser.config.alpha, caresser.config.log_prior_weight
        )
        table = therapist.tab_given_es_att.argmax(axis=0)  # (3, K)
        policies.append(table[layout.es, layout.attempt - 1])
    return np.stack(policies)


def cohort_table(results: dict[str, Any]) -> pd.DataFrame:
    """The paper's measures next to this run's (means over patients)."""

    def mean(key: str) -> float:
        return float(np.mean(results[key]))

    rows = [
        (
            "mean attempts, therapist sessions",
            PAPER["therapist_mean_attempts"],
            mean("therapist_attempts"),
        ),
        ("mean attempts, robot sessions", PAPER["robot_mean_attempts"], mean("robot_attempts")),
        ("mean attempts, GOAL (simulated)", PAPER["goal_mean_attempts"], mean("goal_attempts")),
        ("per-patient SD of attempts, therapist", PAPER["therapist_sd"], mean("therapist_sd")),
        ("per-patient SD of attempts, robot", PAPER["robot_sd"], mean("robot_sd")),
    ]
    session_ratings = np.mean(results["ratings"], axis=0)
    rows += [
        (f"therapist rating, S{k + 1}", PAPER["ratings"][k], float(session_ratings[k]))
        for k in range(min(6, len(session_ratings)))
    ]
    shares = results["level_shares"]
    for level in range(len(shares[1])):
        paper_robot = (
            PAPER["robot_level_shares"][level]
            if level < len(PAPER["robot_level_shares"])
            else float("nan")
        )
        paper_therapist = (
            PAPER["therapist_level_shares"][level]
            if level < len(PAPER["therapist_level_shares"])
            else float("nan")
        )
        rows.append((f"share of lev_{level}, robot", paper_robot, shares[1][level]))
        rows.append((f"share of lev_{level}, therapist", paper_therapist, shares[0][level]))
    return pd.DataFrame(rows, columns=["measure", "paper", "this run"])
