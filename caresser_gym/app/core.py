"""The app's adapter to the rest of caresser_gym: every name it takes from the project.

The session app is a front end over the project's own logic: the exercise and its rules
(:mod:`caresser_gym.exercise`), the session-log schema (:mod:`caresser_gym.logs`), policies
(:mod:`caresser_gym.policy`), the CARESSER loop and its run directory
(:mod:`caresser_gym.pipeline`). This module is the only one of ``caresser_gym.app`` that imports
them, so that moving those modules is a change of this file alone. It also holds the few
operations the app needs on top of them: the policy's level in a live state, the Alg. 3 calls
with the run directory's seeds, the restoration of a loop from a run directory, and the
per-session measures of an in-situ session.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from caresser_gym._io import read_json, write_atomic, write_json_atomic
from caresser_gym.bn.inference import patient_outcome_table
from caresser_gym.bn.questionnaire import MAX_SCORE, Questionnaire, questionnaire_cpds
from caresser_gym.env import build_mdp
from caresser_gym.exercise import (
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
from caresser_gym.goal import Episodes, GoalConfig, run_goal
from caresser_gym.logs import LOG_COLUMNS, make_log, read_log, validate_log, write_log
from caresser_gym.metrics import model_distance
from caresser_gym.patients import (
    default_patient_dir,
    load_profile_folder,
    profile_from_questionnaire,
    therapist_session_logs,
)
from caresser_gym.pipeline import (
    RUN_FORMAT,
    Caresser,
    CaresserConfig,
    SessionResult,
    completed_sessions,
    score,
    session_dir,
    session_rng,
)
from caresser_gym.pipeline import _check_run_dir as check_run_dir
from caresser_gym.pipeline import _write_session as write_session
from caresser_gym.plots import new_figure, save_png
from caresser_gym.policy import LearningConfig, Policy, learn

PATIENT_DIR = "patient"
"""The run directory's patient folder: questionnaire.json and therapist_session_<n>.csv."""


def example_questionnaire() -> dict[str, Any]:
    """The bundled default patient's answers, offered as an example in the form."""
    return Questionnaire.load(default_patient_dir() / "questionnaire.json").to_dict()


# --- the robot's choice ---------------------------------------------------------------------


def policy_state(policy: Policy, tokens_placed: int, attempt: int, previous: Outcome) -> int:
    """The MDP state index of a live move (see :class:`caresser_gym.mdp.StateLayout`)."""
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


def run_meta(seed: int, config: CaresserConfig) -> dict[str, Any]:
    """The ``config.json`` of an app run: the layout ``caresser run`` writes, with the patient
    folder inside the run directory."""
    meta = {"format": RUN_FORMAT, "patient": PATIENT_DIR, "seed": int(seed)}
    return json.loads(json.dumps(meta | {"config": config.to_dict()}))


def restore(run_dir: Path, config: CaresserConfig) -> tuple[Caresser, Policy]:
    """The loop after its last completed session, rebuilt from the run directory's artefacts
    (what :func:`caresser_gym.pipeline.run_study` does on resume), and the policy to play."""
    done = completed_sessions(run_dir)
    if done < 0:
        raise ValueError(f"run directory {str(run_dir)!r} has no completed offline phase yet")
    caresser = Caresser.from_folder(run_dir / PATIENT_DIR, config)
    q = caresser.questionnaire
    kw = {"n_levels": q.n_levels, "max_attempts": q.max_attempts}
    caresser.profile = load_profile_folder(session_dir(run_dir, done))
    caresser.robot_logs = [
        read_log(session_dir(run_dir, k) / "log.csv", **kw) for k in range(1, done + 1)
    ]
    return caresser, Policy.load(session_dir(run_dir, done) / "policy.json")


def learn_offline(run_dir: Path, config: CaresserConfig, seed: int) -> Caresser:
    """Alg. 3 with s = 0 (Steps 1-6): networks, GOAL, MCE-IRL, the first policy -> session_00."""
    start = time.perf_counter()
    caresser = Caresser.from_folder(run_dir / PATIENT_DIR, config)
    result = caresser.offline(session_rng(seed, 0, 0))
    metrics = _learning_metrics(0, result) | {"update_seconds": time.perf_counter() - start}
    write_session(
        session_dir(run_dir, 0), result, metrics, None, session_rng(seed, 0, 2), config.timeout
    )
    return caresser


def learn_after_session(
    run_dir: Path, caresser: Caresser, session: int, log: pd.DataFrame, seed: int
) -> SessionResult:
    """Alg. 3 after robot session ``session`` (Steps 3-6): update the networks with its log,
    GOAL, MCE-IRL, the next policy -> session_<k>, log included; metrics.json marks it done."""
    start = time.perf_counter()
    before = caresser.profile.patient
    result = caresser.update(log, session_rng(seed, session, 0))
    q = caresser.questionnaire
    played = session_measures(log, q.n_levels, q.max_attempts)
    metrics = (
        _learning_metrics(session, result)
        | played
        | {
            "expected_score": caresser.expected_score,
            "model_change": model_distance(
                patient_outcome_table(before), patient_outcome_table(result.profile.patient)
            ),
            "update_seconds": time.perf_counter() - start,
        }
    )
    write_session(
        session_dir(run_dir, session),
        result,
        metrics,
        log,
        session_rng(seed, session, 2),
        caresser.config.timeout,
    )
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


def _learning_metrics(session: int, result: SessionResult) -> dict[str, Any]:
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


def session_measures(log: pd.DataFrame, n_levels: int, max_attempts: int) -> dict[str, Any]:
    """The exercise measures of one session's log (Sect. 6.8): attempts, mistakes, timeouts,
    tokens placed by the therapist, how often each level was given, the mean level."""
    episodes = Episodes.from_log(log, n_levels=n_levels, max_attempts=max_attempts)
    counts = episodes.level_counts[0]
    return {
        "attempts": int(episodes.attempts[0]),
        "score": score(log),
        "mistakes": int(episodes.mistakes[0]),
        "timeouts": int(episodes.timeouts[0]),
        "tokens_by_therapist": int(episodes.tokens_by_therapist[0]),
        "level_counts": counts.tolist(),
        "mean_level": float(counts @ np.arange(n_levels) / max(counts.sum(), 1)),
    }


def plot_sessions(summary: pd.DataFrame, path: str | os.PathLike) -> Path:
    """The run's figure: attempts (with GOAL's expectation), the therapist's ratings (Fig. 8),
    the mean assistance level per session, and how much each update moved the patient model."""
    figure, axes = new_figure(2, 2, (10, 7))
    therapist = summary[summary["phase"] == "therapist"]
    robot = summary[summary["phase"] == "robot"]
    ax = axes[0, 0]
    ax.plot(therapist["session"], therapist["attempts"], "o-", label="therapist sessions")
    ax.plot(robot["session"], robot["attempts"], "s-", label="robot sessions")
    if len(robot):
        ax.plot(robot["session"], robot["goal_mean_attempts"], "^--", label="GOAL's expectation")
    ax.set(xlabel="session", ylabel="attempts", title="Performance (fewer is better)")
    ax.legend()
    ax = axes[0, 1]
    if len(robot):
        ax.plot(robot["session"], robot["rating"], "s-", color="tab:orange")
    ax.set(xlabel="session", ylabel="mean rating (1-5)", ylim=(0.8, 5.2))
    ax.set_title("Therapist's rating of the robot (Fig. 8)")
    ax = axes[1, 0]
    ax.plot(therapist["session"], therapist["mean_level"], "o-", label="therapist")
    ax.plot(robot["session"], robot["mean_level"], "s-", label="robot")
    ax.set(xlabel="session", ylabel="mean assistance level", title="Assistance given")
    ax.legend()
    ax = axes[1, 1]
    if len(robot):
        ax.plot(robot["session"], robot["model_change"], "s-", color="tab:green")
    ax.set(xlabel="session", ylabel="mean TV distance", title="Patient model change per update")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    return save_png(figure, path)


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
    "AssistanceLevel",
    "Board",
    "Caresser",
    "CaresserConfig",
    "Exercise",
    "GoalConfig",
    "LearningConfig",
    "Move",
    "Outcome",
    "PatientAction",
    "Policy",
    "Questionnaire",
    "advance",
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
    "plot_sessions",
    "policy_level",
    "policy_state",
    "questionnaire_cpds",
    "read_json",
    "read_log",
    "restore",
    "run_meta",
    "session_dir",
    "session_measures",
    "therapist_session_logs",
    "validate_log",
    "warm_up",
    "write_atomic",
    "write_json_atomic",
    "write_log",
]
