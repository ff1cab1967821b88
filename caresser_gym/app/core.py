"""The app's adapter to the rest of caresser_gym: every name it takes from the project.

The session app is a front end over the project's own logic: the exercise and its rules
(:mod:`caresser_gym.task.exercise`) and the moments of a timed offer
(:mod:`caresser_gym.task.timing`), the session-log schema (:mod:`caresser_gym.records.logs`),
policies (:mod:`caresser_gym.learning.policy`), the CARESSER loop
(:mod:`caresser_gym.loop.caresser`) and its run directory (:mod:`caresser_gym.studies.rundir`,
the format ``caresser run`` and ``caresser update`` share), the directory lock
(:mod:`caresser_gym.records.lock`). This module is the only one of ``caresser_gym.app`` that
imports them. It also holds the few operations the app needs on top of them: the policy's level
in a live state, the Alg. 3 calls on the run directory, and the compilation of MCE-IRL ahead of
the first update.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from caresser_gym.bn.questionnaire import MAX_SCORE, Questionnaire, questionnaire_cpds
from caresser_gym.learning.policy import Policy, learn
from caresser_gym.loop.caresser import Caresser, CaresserConfig, Progress, SessionResult
from caresser_gym.patients.difficulty import EXERCISES, ExerciseChoice, exercise_choice
from caresser_gym.patients.profile import (
    build_mdp,
    default_patient_dir,
    profile_from_questionnaire,
    therapist_log_paths,
)
from caresser_gym.records.episodes import Episodes
from caresser_gym.records.folders import prepare, settings_difference
from caresser_gym.records.io import read_json, write_atomic, write_json_atomic
from caresser_gym.records.lock import DirectoryLock, LockHeld
from caresser_gym.records.lock import acquire as acquire_lock
from caresser_gym.records.logs import (
    LOG_COLUMNS,
    MAX_ELAPSED_TIME,
    SessionLog,
    make_log,
    read_log,
    session_log,
    validate_log,
    with_exercise,
    write_log,
)
from caresser_gym.sim.goal import run_goal
from caresser_gym.studies.migrate import APP_RUN_1, app_run_1_sessions
from caresser_gym.studies.plots import plot_run
from caresser_gym.studies.rundir import (
    ABANDONED,
    LIVE,
    RATING_COLUMNS,
    RUN_DIRECTORY,
    RUN_FORMAT,
    STEP_STAGES,
    check_real_sessions,
    completed_sessions,
    fold_session,
    learn_offline_step,
    report_sheet_frame,
    restore_loop,
    sheet_arrays,
    step_folder,
    write_summary,
)
from caresser_gym.task.exercise import (
    BOARD_COLS,
    BOARD_ROWS,
    DEFAULT_MAX_ATTEMPTS,
    DEFAULT_N_LEVELS,
    DEFAULT_TIMEOUT,
    DIGIT_POOLS,
    ES_NAMES,
    PA_NAMES,
    SORTING_RULES,
    TASK_LENGTH,
    AssistanceLevel,
    Board,
    Exercise,
    Move,
    Outcome,
    PatientAction,
    advance,
    generate_board,
    get_rule,
    level_names,
)
from caresser_gym.task.timing import MOMENTS, N_MOMENTS, split_action, wait_seconds


class Conflict(ValueError):
    """A request that no longer fits the session (e.g. a move for a step already played)."""


PATIENT_DIR = "patient"
"""The run directory's patient folder: questionnaire.json and therapist_session_<n>.csv."""


def example_questionnaire() -> dict[str, Any]:
    """The bundled default patient's answers, offered as an example in the form."""
    return Questionnaire.load(default_patient_dir() / "questionnaire.json").to_dict()


# --- the robot's choice ---------------------------------------------------------------------


def policy_state(policy: Policy, tokens_placed: int, attempt: int, previous: Outcome) -> int:
    """The MDP state index of a live move (see :class:`caresser_gym.task.mdp.StateLayout`)."""
    return int(policy.layout.encode(tokens_placed, attempt, int(previous)))


def policy_level(policy: Policy, state: int, rng: np.random.Generator) -> int:
    """The action the policy takes in ``state``: its greedy one, or a draw if stochastic; a
    level, or for a timed policy (3 L actions) the timed action ``moment * L + level``
    (:func:`split_action` parts it)."""
    probs = policy.probabilities[state]
    if policy.deterministic:
        return int(np.argmax(probs))
    return int(rng.choice(len(probs), p=probs))


def move_rng(seed: int, session: int, step: int, stream: int) -> np.random.Generator:
    """The generator of one move's draws (3: the policy's level, 4: the area of lev_4), from
    the run's seed and the move alone, so that a resumed session makes the same draws."""
    return np.random.default_rng(
        np.random.SeedSequence([int(seed), int(session), int(step), stream])
    )


# --- the run directory ------------------------------------------------------------------------
# The app's run directory is caresser run's (caresser_gym.studies.rundir, format caresser-run/3):
# one step folder per pass of Alg. 3, written whole, so that caresser update continues an app's
# patient and the app opens a run of caresser run.


def run_meta(seed: int, config: CaresserConfig) -> dict[str, Any]:
    """The marker (``config.json``) of a run directory made in the app: the patient folder
    inside it, the seed, and the loop's settings with no simulated sessions (the app's are
    real), as JSON reads them back (so that a reopened run compares equal)."""
    meta = {"format": RUN_FORMAT, "patient": PATIENT_DIR, "seed": int(seed)}
    settings = dataclasses.replace(config, sessions=0).to_dict()
    return json.loads(json.dumps(meta | {"config": settings}))


def app_differences(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """How two run markers differ in what the app continues a run with: the seed and the
    loop's settings; not where the inputs came from (``patient``: the app reads the copy in
    the run) nor the sessions ``caresser run`` simulated (they are done before the app plays
    real ones: :func:`caresser_gym.studies.rundir.check_real_sessions`)."""

    def kept(meta: dict[str, Any]) -> dict[str, Any]:
        config = {k: v for k, v in meta.get("config", {}).items() if k != "sessions"}
        return {k: v for k, v in meta.items() if k != "patient"} | {"config": config}

    return settings_difference(kept(old), kept(new))


def open_run_dir(run_dir: str | os.PathLike, seed: int, config: CaresserConfig) -> dict[str, Any]:
    """Start a run directory with the app's settings, or open one (the app's, or a run of
    ``caresser run``) made with the same seed and loop settings; an older format is migrated.
    The caller holds the directory's lock (the app does while it serves it).

    Returns:
        The run's marker.

    Raises:
        ValueError: the directory is a file, holds something else, or holds a run with
            other settings (the first differences are named, e.g. ``seed: 0 -> 1``).
    """
    return prepare(
        run_dir,
        RUN_DIRECTORY,
        run_meta(seed, config),
        name="run directory",
        differences=app_differences,
        hint="open it with the settings it was made with, or choose another directory",
    )


def robot_sessions(run_dir: str | os.PathLike) -> int:
    """The completed robot sessions of a run directory, reading only (an app run of the
    earlier format, not migrated until it is opened, included)."""
    path = Path(run_dir) / RUN_DIRECTORY.marker
    try:
        old = read_json(path, "run configuration").get("format") == APP_RUN_1
    except ValueError:
        old = False
    return max(app_run_1_sessions(Path(run_dir)) if old else completed_sessions(run_dir), 0)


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


# --- the loop of Alg. 3 on a run directory --------------------------------------------------

UPDATE_STAGES: dict[str, str] = STEP_STAGES
"""The stages of an update as the app reports them: Alg. 3's, then the files."""


def restore(run_dir: Path, config: CaresserConfig) -> Caresser:
    """The loop after the run directory's last completed step, rebuilt from its artefacts
    (as ``caresser run`` and ``caresser update`` resume: :func:`restore_loop`)."""
    caresser, steps, _ = restore_loop(run_dir, config)
    if not steps:
        raise ValueError(f"run directory {str(run_dir)!r} has no completed offline phase yet")
    return caresser


def learn_offline(
    run_dir: Path, config: CaresserConfig, seed: int, progress: Progress | None = None
) -> Caresser:
    """Alg. 3 with s = 0 (Steps 1-6): networks, GOAL, MCE-IRL, the first policy ->
    ``offline_to_policy_01``.

    Args:
        progress: called with each stage's name as it starts (a key of ``UPDATE_STAGES``).
    """
    caresser = Caresser.from_folder(run_dir / PATIENT_DIR, config)
    learn_offline_step(run_dir, caresser, seed, progress=progress, timed=True)
    return caresser


def learn_after_session(
    run_dir: Path,
    caresser: Caresser,
    log: pd.DataFrame,
    seed: int,
    progress: Progress | None = None,
    ratings: pd.DataFrame | None = None,
) -> SessionResult:
    """Alg. 3 after the next robot session (Steps 3-6): update the networks with its log and
    the therapist's report sheet, GOAL, MCE-IRL, the next policy -> its step folder, log and
    sheet included (:func:`caresser_gym.studies.rundir.fold_session`, as ``caresser update``).

    Args:
        progress: called with each stage's name as it starts (a key of ``UPDATE_STAGES``).
        ratings: the closed report sheet (``ratings.csv``'s rows; None: no rating): its
            ratings and corrections go to :meth:`Caresser.update`, which learns from the
            corrections under ``therapist_update="corrections"``.
    """
    q = caresser.questionnaire
    played = session_log(
        log, n_levels=q.n_levels, max_attempts=q.max_attempts, timeout=caresser.config.timeout
    )
    sheet = rated = corrected = None
    if ratings is not None and len(ratings):
        sheet = report_sheet_frame(ratings, played)
        rated, corrected = sheet_arrays(sheet, played.n_moves)
    _, result = fold_session(
        run_dir,
        caresser,
        seed,
        played,
        ratings=rated,
        corrections=corrected,
        sheet=sheet,
        source="app",
        progress=progress,
        timed=True,
    )
    return result


def warm_up(questionnaire: Questionnaire, config: CaresserConfig) -> None:
    """Run GOAL and MCE-IRL once on the questionnaire's networks and throw the result away.

    The first MCE-IRL solve in a process compiles its XLA programs (seconds to tens of
    seconds on a small CPU); they depend only on the sizes (levels, attempts, episodes), so a
    solve of the same sizes at start-up makes the end-of-session update take its warm time (a
    timing run's sizes: 3 L actions).
    """
    profile = profile_from_questionnaire(questionnaire)
    episodes = run_goal(profile.patient, profile.therapist, config.goal, np.random.default_rng(0))
    learn(build_mdp(profile, timing=config.goal.timing is not None), episodes, config.learning)


__all__ = [
    "ABANDONED",
    "BOARD_COLS",
    "BOARD_ROWS",
    "DEFAULT_MAX_ATTEMPTS",
    "DEFAULT_N_LEVELS",
    "DEFAULT_TIMEOUT",
    "DIGIT_POOLS",
    "ES_NAMES",
    "EXERCISES",
    "LIVE",
    "LOG_COLUMNS",
    "MAX_ELAPSED_TIME",
    "MAX_SCORE",
    "MOMENTS",
    "N_MOMENTS",
    "PATIENT_DIR",
    "PA_NAMES",
    "RATING_COLUMNS",
    "SORTING_RULES",
    "TASK_LENGTH",
    "UPDATE_STAGES",
    "AssistanceLevel",
    "Board",
    "Caresser",
    "CaresserConfig",
    "DirectoryLock",
    "Exercise",
    "ExerciseChoice",
    "LockHeld",
    "Move",
    "Outcome",
    "PatientAction",
    "Policy",
    "Progress",
    "Questionnaire",
    "acquire_lock",
    "advance",
    "app_differences",
    "check_real_sessions",
    "completed_sessions",
    "example_questionnaire",
    "exercise_choice",
    "generate_board",
    "get_rule",
    "learn_after_session",
    "learn_offline",
    "level_names",
    "make_log",
    "move_rng",
    "open_run_dir",
    "plot_run",
    "policy_level",
    "policy_state",
    "questionnaire_cpds",
    "read_json",
    "read_log",
    "restore",
    "robot_sessions",
    "run_meta",
    "session_log",
    "sheet_arrays",
    "split_action",
    "step_folder",
    "summary_measures",
    "therapist_log_paths",
    "therapist_rows",
    "validate_log",
    "wait_seconds",
    "warm_up",
    "with_exercise",
    "write_atomic",
    "write_json_atomic",
    "write_log",
    "write_summary",
]
