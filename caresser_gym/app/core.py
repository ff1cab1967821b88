"""The app's adapter to the rest of caresser_gym: every name it takes from the project.

The session app is a front end over the project's own logic: the exercise and its rules
(:mod:`caresser_gym.task.exercise`), the session-log schema (:mod:`caresser_gym.records.logs`),
policies (:mod:`caresser_gym.learning.policy`), the CARESSER loop
(:mod:`caresser_gym.loop.caresser`) and its run directory (:mod:`caresser_gym.loop.study`),
the directory lock (:mod:`caresser_gym.records.lock`). This module is the only one of
``caresser_gym.app`` that imports them. It also holds the few operations the app needs on top
of them: the policy's level in a live state, the Alg. 3 calls on the app's run directory, and
the compilation of MCE-IRL ahead of the first update.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from caresser_gym.bn.questionnaire import MAX_SCORE, Questionnaire, questionnaire_cpds
from caresser_gym.learning.policy import Policy, learn
from caresser_gym.loop.caresser import STAGES, Caresser, CaresserConfig, Progress, SessionResult
from caresser_gym.loop.metrics import model_distance
from caresser_gym.loop.plots import plot_run
from caresser_gym.loop.study import (
    check_run_dir,
    completed_sessions,
    exercise_measures,
    learning_metrics,
    restore_run,
    run_meta,
    session_dir,
    session_rng,
    summary_measures,
    therapist_rows,
    write_session,
)
from caresser_gym.patients.profile import (
    default_patient_dir,
    profile_from_questionnaire,
    therapist_log_paths,
)
from caresser_gym.records.episodes import Episodes
from caresser_gym.records.io import read_json, write_atomic, write_json_atomic
from caresser_gym.records.lock import acquire as acquire_lock
from caresser_gym.records.logs import (
    LOG_COLUMNS,
    make_log,
    read_log,
    session_log,
    validate_log,
    write_log,
)
from caresser_gym.sim.goal import run_goal
from caresser_gym.task.exercise import (
    BOARD_COLS,
    BOARD_ROWS,
    DEFAULT_MAX_ATTEMPTS,
    DEFAULT_N_LEVELS,
    DEFAULT_TIMEOUT,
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
from caresser_gym.task.mdp import build_mdp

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
    """The level the policy gives in ``state``: its greedy level, or a draw if stochastic."""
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


# --- the loop of Alg. 3 on a run directory --------------------------------------------------

UPDATE_STAGES: dict[str, str] = STAGES | {"save": "the artefacts, into the run directory"}
"""The stages of an update as the app reports them: Alg. 3's, then the files."""


def app_run_meta(seed: int, config: CaresserConfig) -> dict[str, Any]:
    """The ``config.json`` of an app run: ``caresser run``'s, with the patient folder inside
    the run directory."""
    return run_meta(PATIENT_DIR, seed, config)


def restore(run_dir: Path, config: CaresserConfig) -> Caresser:
    """The loop after the run directory's last completed session, rebuilt from its artefacts
    (as ``caresser run`` resumes: :func:`caresser_gym.loop.study.restore_run`)."""
    caresser = Caresser.from_folder(run_dir / PATIENT_DIR, config)
    done, _ = restore_run(caresser, run_dir)
    if done < 0:
        raise ValueError(f"run directory {str(run_dir)!r} has no completed offline phase yet")
    return caresser


def learn_offline(
    run_dir: Path, config: CaresserConfig, seed: int, progress: Progress | None = None
) -> Caresser:
    """Alg. 3 with s = 0 (Steps 1-6): networks, GOAL, MCE-IRL, the first policy -> session_00.

    Args:
        progress: called with each stage's name as it starts (a key of ``UPDATE_STAGES``).
    """
    start = time.perf_counter()
    caresser = Caresser.from_folder(run_dir / PATIENT_DIR, config)
    result = caresser.offline(session_rng(seed, 0, 0), progress)
    metrics = learning_metrics(0, result) | {"update_seconds": time.perf_counter() - start}
    if progress is not None:
        progress("save")
    write_session(run_dir, 0, result, metrics, None, seed=seed, timeout=config.timeout)
    return caresser


def learn_after_session(
    run_dir: Path,
    caresser: Caresser,
    session: int,
    log: pd.DataFrame,
    seed: int,
    progress: Progress | None = None,
) -> SessionResult:
    """Alg. 3 after robot session ``session`` (Steps 3-6): update the networks with its log,
    GOAL, MCE-IRL, the next policy -> session_<k>, log included; metrics.json marks it done.

    Args:
        progress: called with each stage's name as it starts (a key of ``UPDATE_STAGES``).
    """
    start = time.perf_counter()
    before = caresser.profile
    result = caresser.update(log, session_rng(seed, session, 0), progress)
    played = caresser.robot_logs[-1]  # the log as update() validated it
    episodes = Episodes.from_log(played, n_levels=played.n_levels, max_attempts=played.max_attempts)
    metrics = (
        learning_metrics(session, result)
        | exercise_measures(episodes)
        | {
            "expected_score": caresser.expected_score,
            "model_change": model_distance(before.outcome_table, result.profile.outcome_table),
            "update_seconds": time.perf_counter() - start,
        }
    )
    if progress is not None:
        progress("save")
    timeout = caresser.config.timeout
    write_session(run_dir, session, result, metrics, played, seed=seed, timeout=timeout)
    return result


def warm_up(questionnaire: Questionnaire, config: CaresserConfig) -> None:
    """Run GOAL and MCE-IRL once on the questionnaire's networks and throw the result away.

    The first MCE-IRL solve in a process compiles its XLA programs (seconds to tens of
    seconds on a small CPU); they depend only on the sizes (levels, attempts, episodes), so a
    solve of the same sizes at start-up makes the end-of-session update take its warm time.
    """
    profile = profile_from_questionnaire(questionnaire)
    episodes = run_goal(profile.patient, profile.therapist, config.goal, np.random.default_rng(0))
    learn(build_mdp(profile), episodes, config.learning)


__all__ = [
    "BOARD_COLS",
    "BOARD_ROWS",
    "DEFAULT_MAX_ATTEMPTS",
    "DEFAULT_N_LEVELS",
    "DEFAULT_TIMEOUT",
    "ES_NAMES",
    "LOG_COLUMNS",
    "MAX_SCORE",
    "PATIENT_DIR",
    "PA_NAMES",
    "SORTING_RULES",
    "TASK_LENGTH",
    "UPDATE_STAGES",
    "AssistanceLevel",
    "Board",
    "Caresser",
    "CaresserConfig",
    "Exercise",
    "Move",
    "Outcome",
    "PatientAction",
    "Policy",
    "Progress",
    "Questionnaire",
    "acquire_lock",
    "advance",
    "app_run_meta",
    "check_run_dir",
    "completed_sessions",
    "example_questionnaire",
    "generate_board",
    "get_rule",
    "learn_after_session",
    "learn_offline",
    "level_names",
    "make_log",
    "move_rng",
    "plot_run",
    "policy_level",
    "policy_state",
    "questionnaire_cpds",
    "read_json",
    "read_log",
    "restore",
    "session_dir",
    "session_log",
    "summary_measures",
    "therapist_log_paths",
    "therapist_rows",
    "validate_log",
    "warm_up",
    "write_atomic",
    "write_json_atomic",
    "write_log",
]
