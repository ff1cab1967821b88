"""The study for one patient in simulation, in a resumable run directory.

:func:`run_study` plays the whole study against a virtual patient and therapist
(:mod:`caresser_gym.patients.virtual`): the offline phase of :class:`caresser_gym.loop.caresser.
Caresser`, then ``config.sessions`` robot sessions, each played by the virtual patient under
the current policy and followed by :meth:`Caresser.update` with the virtual therapist's ratings
and corrections of the session. Every session's artefacts go to a
run directory, and an interrupted run resumes from its last completed session with the same
result as an uninterrupted one (each session's randomness is derived from the seed and the
session number only).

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

import json
import os
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from caresser_gym.bn.inference import patient_outcome_table
from caresser_gym.learning.policy import Policy, save_reward
from caresser_gym.loop.caresser import Caresser, CaresserConfig, SessionResult
from caresser_gym.loop.metrics import action_match, model_distance
from caresser_gym.patients.profile import (
    load_profile_folder,
    save_profile,
)
from caresser_gym.patients.virtual import VirtualPatient, VirtualTherapist, load_virtual
from caresser_gym.patients.world import session_rng
from caresser_gym.records.episodes import Episodes
from caresser_gym.records.io import read_json, write_atomic, write_json_atomic
from caresser_gym.records.logs import SessionLog, write_log

RUN_FORMAT = "caresser-run/1"


def session_dir(run_dir: Path, session: int) -> Path:
    return run_dir / f"session_{session:02d}"


def _write_session(
    folder: Path,
    result: SessionResult,
    metrics: dict[str, Any],
    log: SessionLog | None,
    rng: np.random.Generator,
    timeout: float,
) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    if log is not None:
        write_log(log, folder / "log.csv")
    save_profile(result.profile, folder)
    episodes_log = result.episodes.to_log(rng, timeout=timeout)
    write_log(
        episodes_log,
        folder / "episodes.csv",
        n_levels=result.profile.n_levels,
        max_attempts=result.profile.max_attempts,
    )
    save_reward(result.learned.reward, folder / "reward.csv")
    result.learned.policy.save(folder / "policy.json")
    write_json_atomic(folder / "metrics.json", metrics)  # last: marks the session complete


def _session_metrics(
    session: int,
    result: SessionResult,
    truth: VirtualPatient,
    therapist: VirtualTherapist,
    played: Episodes | None,
    n_therapist: int,
) -> dict[str, Any]:
    """The measures of session ``session`` (0: offline). The networks and the policy of
    ``result`` plan the next robot session, ``session + 1``, which is played as study session
    ``n_therapist + session + 1``: the model's distance is to the truth of that session."""
    profile = result.profile
    layout = result.learned.policy.layout
    live = np.flatnonzero(layout.reachable)
    truth_table = patient_outcome_table(truth.at_session(n_therapist + session + 1))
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
    if played is not None:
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
    # Rebuild the state of a resumed run from its saved artefacts.
    if done >= 0:
        caresser.restore(
            load_profile_folder(session_dir(run_dir, done)),
            [session_dir(run_dir, k) / "log.csv" for k in range(1, done + 1)],
        )
        policy = Policy.load(session_dir(run_dir, done) / "policy.json")
    for session in range(done + 1, last + 1):
        if session == 0:
            result = caresser.offline(session_rng(seed, 0, 0))
            played = log = None
        else:
            played, frame = virtual_patient.play(
                policy.probabilities,
                session_rng(seed, session, 1),
                session=len(caresser.therapist_logs) + session,
                timeout=config.timeout,
            )
            real = played.mask[0]
            states, levels = played.states[0, real], played.actions[0, real]
            layout = policy.layout
            result = caresser.update(  # with the virtual therapist's report sheet (Sect. 6.8)
                frame,
                session_rng(seed, session, 0),
                ratings=virtual_therapist.rate(layout, states, levels),
                corrections=virtual_therapist.preferred_levels(layout)[states],
            )
            log = caresser.robot_logs[-1]  # the log as update() validated it
        metrics = _session_metrics(
            session,
            result,
            virtual_patient,
            virtual_therapist,
            played,
            len(caresser.therapist_logs),
        )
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
    therapist_logs: Sequence[SessionLog],
    therapist: VirtualTherapist,
    max_attempts: int,
) -> pd.DataFrame:
    """One row per session: the therapist sessions from their logs, the robot's from metrics.

    A robot session's ``goal_mean_attempts``, ``policy_match_therapist`` and
    ``model_distance_to_truth`` describe the model and the policy it was played with (those of
    the session before), the last one against the patient's truth in that very session.
    """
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
                "model_distance_to_truth": prev["model_distance_to_truth"],
                "tracker_mode": m["tracker_mode"],
            }
        )
    return pd.DataFrame(rows)


__all__ = [
    "completed_sessions",
    "run_study",
    "session_rng",
    "study_summary",
]
