"""The study for one patient in simulation, in a resumable run directory.

:func:`run_study` plays the whole study against a virtual patient and therapist
(:mod:`caresser_gym.patients.virtual`): the offline phase of :class:`caresser_gym.loop.caresser.
Caresser`, then ``config.sessions`` robot sessions, each played by the virtual patient under
the current policy and followed by :meth:`Caresser.update`. Every session's artefacts go to a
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
from caresser_gym.records.episodes import Episodes
from caresser_gym.records.io import read_json, write_atomic, write_json_atomic
from caresser_gym.records.lock import LOCK_NAME
from caresser_gym.records.logs import SessionLog, write_log

RUN_FORMAT = "caresser-run/1"


def session_rng(seed: int, session: int, stream: int) -> np.random.Generator:
    """The generator of one session's stream: 0 the learning (GOAL), 1 the played session (in
    simulation), 2 the reaction times of GOAL's episodes in ``episodes.csv``."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(session), int(stream)]))


def session_dir(run_dir: str | os.PathLike, session: int) -> Path:
    """The folder of one session: ``session_00`` (offline phase), ``session_<k>``."""
    return Path(run_dir) / f"session_{session:02d}"


def run_meta(patient: str, seed: int, config: CaresserConfig) -> dict[str, Any]:
    """A run directory's ``config.json``: the format, the patient folder, the seed and the
    loop's settings, as JSON reads them back (so that a resumed run compares equal)."""
    meta = {"format": RUN_FORMAT, "patient": patient, "seed": int(seed)}
    return json.loads(json.dumps(meta | {"config": config.to_dict()}))


def check_run_dir(run_dir: str | os.PathLike, meta: dict[str, Any], *, resume: bool) -> None:
    """Start a run directory with ``meta`` (its ``config.json``), or check that it holds it.

    A missing or empty directory is started; a directory with this ``config.json`` is resumed
    (with ``resume``). Files written by the run's lock (``.lock``) do not count.

    Raises:
        ValueError: the directory is a file, holds other files but no run, holds a run with
            other settings (the first difference is named, e.g. ``seed: 0 -> 1``), or holds a
            run and ``resume`` is False.
    """
    run_dir = Path(run_dir)
    config_file = run_dir / "config.json"
    if run_dir.exists() and not run_dir.is_dir():
        raise ValueError(f"run directory {str(run_dir)!r} is a file")
    if config_file.is_file():
        existing = read_json(config_file, "run configuration")
        if existing != meta:
            raise ValueError(
                f"run directory {str(run_dir)!r} holds a run with other settings "
                f"({_difference(existing, meta)}); use the same settings or another directory"
            )
        if not resume:
            raise ValueError(
                f"run directory {str(run_dir)!r} already holds a run; resume it or pass overwrite=True"
            )
    elif run_dir.is_dir() and any(p.name != LOCK_NAME for p in run_dir.iterdir()):
        raise ValueError(
            f"{str(run_dir)!r} is not empty and holds no CARESSER run (no config.json); "
            "choose a new or empty directory"
        )
    run_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(config_file, meta)


def _difference(existing: Any, wanted: Any, prefix: str = "") -> str:
    """The first setting where two run configurations differ, as ``key: old -> new``."""
    if not isinstance(existing, dict) or not isinstance(wanted, dict):
        return f"{prefix.rstrip('.') or 'config'}: {existing!r} -> {wanted!r}"
    for key in sorted(set(existing) | set(wanted)):
        a, b = existing.get(key), wanted.get(key)
        if a != b:
            if isinstance(a, dict) and isinstance(b, dict):
                return _difference(a, b, f"{prefix}{key}.")
            return f"{prefix}{key}: {a!r} -> {b!r}"
    return "none"


def completed_sessions(run_dir: str | os.PathLike) -> int:
    """The number of the last completed session in a run directory (-1 if none)."""
    last = -1
    while (session_dir(run_dir, last + 1) / "metrics.json").is_file():
        last += 1
    return last


def restore_run(caresser: Caresser, run_dir: str | os.PathLike) -> tuple[int, Policy | None]:
    """Bring a fresh loop to where a run directory stopped: after its last completed session.

    The networks are read from that session's folder and the robot sessions' logs from
    ``session_<k>/log.csv`` (validated once, by :meth:`Caresser.restore`); nothing is
    relearnt, so a resumed run goes on exactly as an uninterrupted one.

    Args:
        caresser: the loop built from the run's questionnaire and therapist sessions.
        run_dir: the run directory.

    Returns:
        The last completed session (-1: none, 0: the offline phase, k: robot session k) and
        the policy it learnt for the next session (None when there is none yet).
    """
    done = completed_sessions(run_dir)
    if done < 0:
        return done, None
    caresser.restore(
        load_profile_folder(session_dir(run_dir, done)),
        [session_dir(run_dir, k) / "log.csv" for k in range(1, done + 1)],
    )
    return done, Policy.load(session_dir(run_dir, done) / "policy.json")


def write_session(
    run_dir: str | os.PathLike,
    session: int,
    result: SessionResult,
    metrics: dict[str, Any],
    log: SessionLog | None,
    *,
    seed: int,
    timeout: float,
) -> Path:
    """Write one session's artefacts to ``session_<session>``; ``metrics.json`` goes last and
    marks the session complete (see the module docstring for the files).

    Args:
        run_dir: the run directory.
        session: 0 (the offline phase) or k (robot session k).
        result: what Alg. 3 learnt after the session.
        metrics: the session's measures (``metrics.json``).
        log: the robot session's log (None for the offline phase).
        seed: the run's seed; GOAL's episodes get their reaction times from its stream 2.
        timeout: seconds (the reaction-time bins of the episodes' log).

    Returns:
        The session's folder.
    """
    folder = session_dir(run_dir, session)
    folder.mkdir(parents=True, exist_ok=True)
    if log is not None:
        write_log(log, folder / "log.csv")
    save_profile(result.profile, folder)
    episodes_log = result.episodes.to_log(session_rng(seed, session, 2), timeout=timeout)
    write_log(
        episodes_log,
        folder / "episodes.csv",
        n_levels=result.profile.n_levels,
        max_attempts=result.profile.max_attempts,
    )
    save_reward(result.learned.reward, folder / "reward.csv")
    result.learned.policy.save(folder / "policy.json")
    write_json_atomic(folder / "metrics.json", metrics)  # last: marks the session complete
    return folder


# --- measures -------------------------------------------------------------------------------


def learning_metrics(session: int, result: SessionResult) -> dict[str, Any]:
    """What one pass of Alg. 3 did: the tracker's mode, GOAL's epsilon and validation, the
    episodes' mean attempts, and how MCE-IRL ended."""
    return {
        "session": session,
        "tracker_mode": result.mode.value,
        "epsilon": result.epsilon,
        "validation": result.validation,
        "goal_mean_attempts": float(result.episodes.attempts.mean()),
        "irl_converged": result.learned.converged,
        "irl_iterations": result.learned.iterations,
        "irl_feature_gap": result.learned.feature_gap,
    }


def exercise_measures(played: Episodes) -> dict[str, Any]:
    """The exercise measures of one played session (its first episode; Sect. 6.8): attempts,
    mistakes, timeouts, tokens the therapist placed, and how often each level was given."""
    return {
        "attempts": int(played.attempts[0]),
        "mistakes": int(played.mistakes[0]),
        "timeouts": int(played.timeouts[0]),
        "tokens_by_therapist": int(played.tokens_by_therapist[0]),
        "level_counts": played.level_counts[0].tolist(),
    }


def summary_measures(measures: dict[str, Any]) -> dict[str, Any]:
    """A summary row's exercise columns from a session's :func:`exercise_measures` (or its
    ``metrics.json``): the counts as they are, and the mean level instead of the level counts."""
    counts = np.asarray(measures["level_counts"])
    return {k: measures[k] for k in ("attempts", "mistakes", "timeouts", "tokens_by_therapist")} | {
        "mean_level": float(counts @ np.arange(len(counts)) / max(counts.sum(), 1))
    }


def therapist_rows(therapist_logs: Sequence[SessionLog]) -> list[dict[str, Any]]:
    """The summary rows of the therapist sessions (numbered 1..T in play order)."""
    rows = []
    for i, log in enumerate(therapist_logs, start=1):
        played = Episodes.from_log(log, n_levels=log.n_levels, max_attempts=log.max_attempts)
        rows.append(
            {"phase": "therapist", "session": i} | summary_measures(exercise_measures(played))
        )
    return rows


def _session_metrics(
    session: int,
    result: SessionResult,
    truth: VirtualPatient,
    therapist: VirtualTherapist,
    played: Episodes | None,
) -> dict[str, Any]:
    profile = result.profile
    layout = result.learned.policy.layout
    live = np.flatnonzero(layout.reachable)
    truth_table = patient_outcome_table(truth.at_session(max(session, 1)))
    metrics = learning_metrics(session, result) | {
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
        metrics |= exercise_measures(played) | {"rating": float(ratings.mean())}
    return metrics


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
    check_run_dir(run_dir, run_meta(str(patient_dir), seed, config), resume=resume)
    done, policy = restore_run(caresser, run_dir)
    last = config.sessions if stop_after is None else min(stop_after, config.sessions)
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
            result = caresser.update(frame, session_rng(seed, session, 0))
            log = caresser.robot_logs[-1]  # the log as update() validated it
        metrics = _session_metrics(session, result, virtual_patient, virtual_therapist, played)
        write_session(run_dir, session, result, metrics, log, seed=seed, timeout=config.timeout)
        policy = result.learned.policy
        if progress is not None:
            progress(metrics)
    summary = study_summary(run_dir, caresser.therapist_logs)
    write_atomic(run_dir / "summary.csv", lambda tmp: summary.to_csv(tmp, index=False))
    return summary


def study_summary(run_dir: str | os.PathLike, therapist_logs: Sequence[SessionLog]) -> pd.DataFrame:
    """One row per session: the therapist sessions from their logs, the robot's from metrics."""
    rows = therapist_rows(therapist_logs)
    for k in range(1, completed_sessions(run_dir) + 1):
        m = read_json(session_dir(run_dir, k) / "metrics.json", "session metrics")
        prev = read_json(session_dir(run_dir, k - 1) / "metrics.json", "session metrics")
        rows.append(
            {"phase": "robot", "session": len(therapist_logs) + k}
            | summary_measures(m)
            | {
                "rating": m["rating"],
                "goal_mean_attempts": prev["goal_mean_attempts"],
                "policy_match_therapist": prev["policy_match_therapist"],
                "model_distance_to_truth": m["model_distance_to_truth"],
                "tracker_mode": m["tracker_mode"],
            }
        )
    return pd.DataFrame(rows)


__all__ = [
    "RUN_FORMAT",
    "check_run_dir",
    "completed_sessions",
    "exercise_measures",
    "learning_metrics",
    "restore_run",
    "run_meta",
    "run_study",
    "session_dir",
    "session_rng",
    "study_summary",
    "summary_measures",
    "therapist_rows",
    "write_session",
]
