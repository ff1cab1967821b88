"""One patient's study in a run directory: simulated sessions, real session logs folded in.

:func:`run_patient_study` plays the study against a virtual patient and therapist
(:mod:`caresser_gym.patients.virtual`): the offline phase of :class:`caresser_gym.loop.caresser.
Caresser`, then ``config.sessions`` robot sessions, each played by the virtual patient under
the current policy and followed by :meth:`Caresser.update` with the virtual therapist's ratings
and corrections of the session (the report sheet). :func:`update_run` folds a real
session's log into a run the same way (``caresser update``). An interrupted run resumes from
its last completed step with the same result as an uninterrupted one (each step's randomness
is derived from the seed and the robot session's number only).

One run directory format (``caresser-run/3``) is shared by ``caresser run``, ``caresser
update`` and the session app (:mod:`caresser_gym.app`): a patient started in the app is
continued with ``caresser update`` and studied with :func:`study_summary`, and a run of
``caresser run`` opens in the app. For a patient with N therapist sessions::

    config.json                 the marker: format, the patient folder, the seed, the settings
                                (``config.sessions``: the robot sessions ``caresser run``
                                simulates; 0 in a run made in the app, whose sessions are real)
    patient/                    the loop's inputs as the run read them: questionnaire.json and
                                therapist_session_<n>.csv, n = 1..N (the app adds
                                questionnaire-draft.json while the form is being filled in)
    offline_to_policy_01/       the offline phase (Steps 1-6) on therapist sessions 1..N; it
                                produced policy 1
    session_<N+k>_to_policy_<k+1>/
                                robot session k, which is session N + k of the patient: played
                                with policy k, then the update that produced policy k + 1
    summary.csv                 one row per session (therapist, then robot)
    plots/run.png
    live/                       the app's session being played (its journal; see
                                :mod:`caresser_gym.app.rundir`); ``caresser update`` refuses a
                                run while it is there
    abandoned/<name>/           sessions abandoned in the app, kept, never learnt from
    caresser-app-run-1.backup/  after a migration from the app's earlier format: its marker,
                                session folders and summary, as they were
    .lock                       held while a process writes the directory (the app: while it
                                serves it)

With the bundled patient (N = 6) the steps are ``offline_to_policy_01``,
``session_07_to_policy_02``, ``session_08_to_policy_03``, ... In every step folder::

    log.csv                     the session's log; its session column is N + k (not offline)
    played.json                 what was played: session N + k, robot session k, policy k,
                                where it came from (``simulated``, ``log``: caresser update,
                                ``app``), the session's measures, the therapist's mean rating
                                and his labels of its moves (corrections; not offline)
    ratings.csv                 the therapist's report sheet (Sect. 6.8), when there was one:
                                one row per rated move (:data:`RATING_COLUMNS`)
    patient.bif, therapist.bif, profile.json   the networks after folding the session in
    episodes.csv                GOAL's episodes for the next policy, in the session-log schema
    reward.csv                  the learnt R(s, a)
    policy.json                 policy k + 1, for session N + k + 1
    learned.json                the learning step's measures (GOAL, MCE-IRL, the change of the
                                patient model, the new policy's match with the therapist, the
                                networks' distance to the truth of session N + k + 1, the one
                                they plan; the app adds the seconds the step took)

A step folder is written whole into a temporary folder and renamed into place, so it is there
complete or not at all; a run killed at any moment leaves only temporary entries
(``.NAME.XXXXXXXX.tmp``), which the next command (or app) that claims the directory removes.
Older formats: ``caresser-run/2`` (this layout without the app's files) is read as it is, its
marker rewritten; the app's ``caresser-app-run/1`` (``session_00``, ``session_<k>`` with
``metrics.json``) is migrated in place (:mod:`caresser_gym.studies.migrate`);
``caresser-run/1`` is refused with a message, and ``--fresh`` starts it again.
"""

from __future__ import annotations

import json
import os
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from caresser_gym._checks import check_int
from caresser_gym.bn.inference import patient_outcome_table
from caresser_gym.bn.questionnaire import Questionnaire
from caresser_gym.learning.evaluation import action_match
from caresser_gym.learning.policy import LearnedPolicy, Policy, load_reward, plan, save_reward
from caresser_gym.loop.caresser import STAGES, Caresser, CaresserConfig, Progress, SessionResult
from caresser_gym.patients.difficulty import ExerciseChoice, exercise_choice, patient_playing
from caresser_gym.patients.profile import (
    PatientProfile,
    load_profile_folder,
    save_profile,
    therapist_log_paths,
)
from caresser_gym.patients.virtual import VirtualPatient, VirtualTherapist, load_virtual
from caresser_gym.patients.world import session_rng
from caresser_gym.records.episodes import Episodes
from caresser_gym.records.folders import FolderKind, Migration, claim
from caresser_gym.records.io import (
    atomic_folder,
    read_json,
    shorten,
    write_atomic,
    write_json_atomic,
)
from caresser_gym.records.logs import (
    LogSource,
    SessionLog,
    session_log,
    with_exercise,
    write_log,
)
from caresser_gym.sim.goal import Tracker
from caresser_gym.studies import migrate
from caresser_gym.studies.metrics import model_distance
from caresser_gym.studies.runnames import (
    ABANDONED,
    APP_BACKUP,
    LIVE,
    MARKER,
    OFFLINE,
    OWNED,
    PATIENT,
    RUN_FORMAT,
    step_folder,
    step_name,
)
from caresser_gym.task.mdp import ExerciseMDP
from caresser_gym.task.timing import N_MOMENTS, RT_BIN, split_action

RATING_COLUMNS = ("session", "step", "assistance", "rating", "preferred", "time")
"""ratings.csv, the therapist's report sheet (Sect. 6.8): one row per rated robot action: the
log's session and step, the level the robot gave, the therapist's rating 1..5 ("I strongly
disagree" .. "I strongly agree"), the level he would have given (``lev_k``, empty if none),
and when (empty if unknown)."""
STEP_STAGES: dict[str, str] = STAGES | {"save": "the artefacts, into the run directory"}
"""The stages of a learning step as its ``progress`` callback hears them: Alg. 3's, then the
files."""


RUN_DIRECTORY = FolderKind(
    what="run directory",
    marker=MARKER,
    format=RUN_FORMAT,
    schema="run-config",
    owned=(*OWNED, LIVE, ABANDONED, APP_BACKUP),
    older={
        "caresser-run/2": OWNED,
        "caresser-app-run/1": (
            "config.json",
            PATIENT,
            "session_[0-9][0-9]*",
            "summary.csv",
            "plots",
            LIVE,
            ABANDONED,
        ),
        "caresser-run/1": ("config.json", "session_[0-9][0-9]*", "summary.csv", "plots"),
    },
    migrations={
        "caresser-run/2": Migration(migrate.run_2_marker, migrate.migrate_run_2),
        "caresser-app-run/1": Migration(migrate.app_run_1_marker, migrate.migrate_app_run_1),
    },
    tidy=migrate.tidy,
    command="caresser run",
)
"""What makes a directory a run directory, what ``--fresh`` may delete there, and how the
older formats are migrated."""

_STEP = re.compile(r"session_([0-9]+)_to_policy_([0-9]+)\Z")


class RunConfig(NamedTuple):
    """A run directory's settings, as its ``config.json`` records them."""

    patient: str
    """The patient folder the run was started from."""
    seed: int
    config: CaresserConfig


def _meta(patient_dir: Path, seed: int, config: CaresserConfig) -> dict[str, Any]:
    meta = {"format": RUN_FORMAT, "patient": str(patient_dir), "seed": seed}
    return json.loads(json.dumps(meta | {"config": config.to_dict()}))


def _run_config(meta: dict[str, Any], source: str) -> RunConfig:
    try:
        config = CaresserConfig.from_dict(meta["config"])
    except ValueError as err:
        raise ValueError(f"{source}: config: {err}") from None
    return RunConfig(meta["patient"], meta["seed"], config)


def read_run_config(run_dir: str | os.PathLike) -> RunConfig:
    """The settings of a run directory, from its ``config.json``.

    The file must satisfy ``caresser_gym/data/run-config.schema.json`` (format
    ``caresser-run/2``), and the settings must be valid :class:`CaresserConfig` settings.

    Raises:
        ValueError: naming the file and the field.
    """
    path = Path(run_dir) / RUN_DIRECTORY.marker
    meta = read_json(path, "run configuration", schema=RUN_DIRECTORY.schema)
    return _run_config(meta, f"run configuration file {str(path)!r}")


def run_steps(run_dir: str | os.PathLike) -> list[Path]:
    """The completed steps of a run, in order: the offline phase, then each robot session's.

    Raises:
        ValueError: a step folder out of sequence or with a name that is not a step's.
    """
    run_dir = Path(run_dir)
    found: dict[int, Path] = {}
    for path in sorted(run_dir.glob("session_*_to_policy_*")):
        match = _STEP.match(path.name)
        if match is None or not path.is_dir():
            raise ValueError(
                f"run directory {str(run_dir)!r} holds {path.name!r}, which is not a step folder "
                "(session_<played>_to_policy_<produced>/)"
            )
        found[int(match[2])] = path
    if not (run_dir / OFFLINE).is_dir():
        if found:
            raise ValueError(f"run directory {str(run_dir)!r} has robot sessions but no {OFFLINE}")
        return []
    steps = [run_dir / OFFLINE]
    while len(steps) + 1 in found:
        steps.append(found.pop(len(steps) + 1))
    if found:
        names = [p.name for p in found.values()]
        raise ValueError(
            f"run directory {str(run_dir)!r} has step folder(s) {names} out of sequence after "
            f"{steps[-1].name}"
        )
    return steps


def completed_sessions(run_dir: str | os.PathLike) -> int:
    """The number of robot sessions a run has completed (0: the offline phase only; -1: none)."""
    return len(run_steps(run_dir)) - 1


def check_real_sessions(run_dir: str | os.PathLike, done: int, config: CaresserConfig) -> None:
    """Refuse a real session (``caresser update``, the app) before a run has simulated all its
    ``config.sessions`` (``caresser run`` plays them; an app's run simulates none).

    Raises:
        ValueError: the offline phase is missing or simulated sessions are still to play.
    """
    if done < 0:
        raise ValueError(
            f"run directory {str(run_dir)!r} has no offline phase yet; learn it in caresser "
            f"app or finish it with caresser run --out {str(run_dir)!r} first"
        )
    if done < config.sessions:
        raise ValueError(
            f"run directory {str(run_dir)!r} has played {done} of its {config.sessions} "
            "simulated sessions; finish them with caresser run first (or make the run with "
            "--sessions 0 for real sessions only)"
        )


# --- measures --------------------------------------------------------------------------------


def learning_metrics(result: SessionResult) -> dict[str, Any]:
    """What one pass of Alg. 3 did: the tracker's mode, GOAL's epsilon and validation, the
    episodes' mean attempts, and how MCE-IRL ended (the columns every run directory records,
    the app's included)."""
    return {
        "tracker_mode": result.mode.value,
        "epsilon": result.epsilon,
        "validation": result.validation,
        "goal_mean_attempts": float(result.episodes.attempts.mean()),
        "irl_converged": result.learned.converged,
        "irl_iterations": result.learned.iterations,
        "irl_feature_gap": result.learned.feature_gap,
    } | ({} if result.timing is None else {"goal_timing": result.timing.describe()})


def _learned_metrics(
    policy: int,
    for_session: int,
    result: SessionResult,
    truth: tuple[VirtualPatient, VirtualTherapist] | None,
    before: PatientProfile | None = None,
) -> dict[str, Any]:
    """What a learning step produced: the new policy and how it was learnt; ``before``: the
    networks before a robot session was folded in (None: the offline phase)."""
    change = None
    if before is not None:
        change = model_distance(before.outcome_table, result.profile.outcome_table)
    metrics: dict[str, Any] = {
        "policy": policy,
        "for_session": for_session,
        **learning_metrics(result),
        "model_change": change,
        "policy_match_therapist": None,
        "model_distance_to_truth": None,
    }
    if result.proposal is not None:  # exercise adaptation: the next session's, and why
        metrics["adaptation"] = result.proposal.to_dict()
    if truth is not None:  # a simulated patient: compare with the hidden truth
        patient, therapist = truth
        layout = result.learned.policy.layout
        live = np.flatnonzero(layout.reachable)
        levels = result.learned.policy.levels % result.profile.n_levels  # a timed action's level
        metrics["policy_match_therapist"] = action_match(
            levels, therapist.preferred_levels(layout), live
        )
        metrics["model_distance_to_truth"] = model_distance(
            patient_outcome_table(result.profile.patient),
            # the truth of the session the networks plan (for_session), not of the one before
            patient_outcome_table(patient.at_session(for_session)),
        )
    return metrics


def _played_metrics(
    session: int,
    robot_session: int,
    played: Episodes,
    source: str,
    ratings: np.ndarray | None,
    labels: np.ndarray,
    n_levels: int,
) -> dict[str, Any]:
    """What a robot session played: its number, the policy it used, its measures, the
    therapist's mean rating ((M,) ``ratings``, NaN where none; None when none at all) and his
    (M,) labels of its moves (-1: none), which a resumed loop counts again.

    A timed session (3 L actions, :mod:`caresser_gym.task.timing`) counts its levels over the
    moments, and adds how often each moment was chosen (``wait_counts``) and the offers the
    patient did not need: they moved before them (``offers_unused``)."""
    rated = None if ratings is None else ratings[~np.isnan(ratings)]
    counts = played.level_counts[0]
    timing = {}
    if played.n_levels != n_levels:
        real = played.mask[0]
        _, moment = split_action(played.actions[0, real], n_levels)
        unused = RT_BIN[played.patient_actions[0, real]] < moment
        counts = counts.reshape(N_MOMENTS, n_levels).sum(axis=0)
        timing = {
            "wait_counts": np.bincount(moment, minlength=N_MOMENTS).tolist(),
            "offers_unused": int(unused.sum()),
        }
    return {
        "session": session,
        "robot_session": robot_session,
        "policy": robot_session,
        "source": source,
        "attempts": int(played.attempts[0]),
        "mistakes": int(played.mistakes[0]),
        "timeouts": int(played.timeouts[0]),
        "tokens_by_therapist": int(played.tokens_by_therapist[0]),
        "rating": float(rated.mean()) if rated is not None and rated.size else None,
        "level_counts": counts.tolist(),
        "corrections": labels.tolist(),
        **timing,
    }


# --- writing ---------------------------------------------------------------------------------


def _copy_patient(caresser: Caresser, folder: Path) -> None:
    """The loop's inputs, as validated, into the run directory (written whole or not at all)."""
    with atomic_folder(folder) as tmp:
        caresser.questionnaire.save(tmp / "questionnaire.json")
        for i, log in enumerate(caresser.therapist_logs, start=1):
            write_log(log, tmp / f"therapist_session_{i}.csv")


def _write_step(
    folder: Path,
    result: SessionResult,
    learned: dict[str, Any],
    *,
    log: SessionLog | None,
    played: dict[str, Any] | None,
    rng: np.random.Generator,
    timeout: float,
    sheet: pd.DataFrame | None = None,
) -> Path:
    """One step folder, filled in a temporary folder and renamed into place; ``sheet``: the
    session's report sheet (:func:`report_sheet_frame`), if any."""
    profile = result.profile
    with atomic_folder(folder) as tmp:
        if log is not None:
            write_log(log, tmp / "log.csv")
            write_json_atomic(tmp / "played.json", played)
        if sheet is not None:
            sheet.to_csv(tmp / "ratings.csv", index=False)
        save_profile(profile, tmp)
        timing = result.episodes.n_levels != profile.n_levels  # GOAL's timed actions (3 L)
        write_log(
            result.episodes.to_log(rng, timeout=timeout, timing=timing),
            tmp / "episodes.csv",
            n_levels=profile.n_levels,
            max_attempts=profile.max_attempts,
            timeout=timeout,
        )
        save_reward(result.learned.reward, tmp / "reward.csv")
        result.learned.policy.save(tmp / "policy.json")
        write_json_atomic(tmp / "learned.json", learned)
    return folder


# --- reading ---------------------------------------------------------------------------------


def restore_loop(
    run_dir: str | os.PathLike, config: CaresserConfig
) -> tuple[Caresser, list[Path], Policy | None]:
    """The loop's state after a run's completed steps, from the run directory alone: the
    loop (its networks and robot logs restored; nothing is relearnt), the steps, and the
    policy of the next session (None before the offline phase).

    Raises:
        ValueError: a step folder, log or record that does not fit the patient (named).
    """
    run_dir = Path(run_dir)
    caresser = Caresser.from_folder(run_dir / PATIENT, config)
    steps = run_steps(run_dir)
    n = len(caresser.therapist_logs)
    for k, step in enumerate(steps[1:], start=1):
        if step.name != step_name(n + k, k + 1):
            raise ValueError(
                f"run directory {str(run_dir)!r}: robot session {k} of a patient with {n} "
                f"therapist sessions is {step_name(n + k, k + 1)}, not {step.name}"
            )
    if not steps:
        return caresser, steps, None
    q = caresser.questionnaire
    logs = []
    for k, step in enumerate(steps[1:], start=1):
        log = session_log(
            step / "log.csv",
            n_levels=q.n_levels,
            max_attempts=q.max_attempts,
            timeout=config.timeout,
        )
        if set(log.session.tolist()) != {n + k}:
            raise ValueError(
                f"session log {str(step / 'log.csv')!r} must hold session {n + k} only, "
                f"got sessions {sorted(set(log.session.tolist()))}"
            )
        logs.append(log)
    labels = [_step_labels(step, log, config) for step, log in zip(steps[1:], logs, strict=True)]
    # A frozen loop plays its last result again; every other rule learns a new one.
    last = None
    if config.update == "frozen":
        record = _step_json(steps[-1] / "learned.json", "learned step")
        last = step_result(steps[-1], record, caresser)
    caresser.restore(load_profile_folder(steps[-1]), logs, labels=labels, last=last)
    return caresser, steps, Policy.load(steps[-1] / "policy.json")


def _step_labels(step: Path, log: SessionLog, config: CaresserConfig) -> np.ndarray | None:
    """The therapist's labels of a robot step's moves, from its ``played.json`` (None: the
    file predates them; only a ``therapist_update="corrections"`` loop needs them)."""
    path = step / "played.json"
    labels = _step_json(path, "played session").get("corrections")
    if labels is None:
        if config.therapist_update == "corrections":
            raise ValueError(
                f"{str(path)!r} records no corrections (an earlier version wrote it), so a run "
                "with therapist_update='corrections' cannot resume from it; pass --fresh to "
                "start it again"
            )
        return None
    if len(labels) != log.n_moves or max(labels, default=-1) >= log.n_levels:
        raise ValueError(
            f"{str(path)!r}: corrections must be {log.n_moves} levels -1..{log.n_levels - 1} "
            f"(one per move of log.csv, -1: none), got {len(labels)} entries, the largest "
            f"{max(labels, default=-1)}"
        )
    return np.asarray(labels, dtype=np.int64)


_RECORD_TYPES = {
    "tracker_mode": str,
    "epsilon": (int, float),
    "validation": str,
    "irl_converged": bool,
    "irl_iterations": int,
    "irl_feature_gap": (int, float),
}
"""The entries of a learning record (:func:`learning_metrics`) that :func:`step_result` reads."""


def step_result(folder: Path, record: dict[str, Any], caresser: Caresser) -> SessionResult:
    """A learning step's result as the loop returned it, from what the step wrote: the
    networks, GOAL's episodes, ``reward.csv`` and ``policy.json`` in ``folder``, and ``record``,
    its :func:`learning_metrics` (``learned.json``; the app's ``metrics.json``). The tables are
    the networks' own (the loop of a run directory is a plain :class:`Caresser`); Q is
    planned again. A restored frozen loop plays it again.

    Raises:
        ValueError: naming the file that is missing, malformed or of other sizes.
    """
    for key, kind in _RECORD_TYPES.items():
        value = record.get(key)
        if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
            raise ValueError(
                f"the learning record of {str(folder)!r}: {key} must be of type "
                f"{getattr(kind, '__name__', 'number')}, got {shorten(repr(value), 40)}"
            )
    if record["tracker_mode"] not in {mode.value for mode in Tracker}:
        raise ValueError(
            f"the learning record of {str(folder)!r}: tracker_mode must be one of "
            f"{[mode.value for mode in Tracker]}, got {shorten(repr(record['tracker_mode']), 40)}"
        )
    q, config = caresser.questionnaire, caresser.config
    profile = load_profile_folder(folder)
    episodes = Episodes.from_log(
        session_log(
            folder / "episodes.csv",
            n_levels=q.n_levels,
            max_attempts=q.max_attempts,
            timeout=config.timeout,
        ),
        n_levels=q.n_levels,
        max_attempts=q.max_attempts,
        timing=config.goal.timing is not None,  # GOAL's timed actions, by their waits
    )
    reward = load_reward(folder / "reward.csv", q.n_levels)
    policy = Policy.load(folder / "policy.json")
    mdp = ExerciseMDP.from_outcome_table(profile.outcome_table)
    if reward.shape != (mdp.n_states, mdp.n_actions):
        raise ValueError(
            f"reward file {str(folder / 'reward.csv')!r} has {reward.shape[0]} states, the "
            f"patient's MDP {mdp.n_states}"
        )
    _, q_values = plan(mdp, reward, config.learning)
    learned = LearnedPolicy(
        reward,
        q_values,
        policy,
        record["irl_converged"],
        record["irl_iterations"],
        record["irl_feature_gap"],
    )
    return SessionResult(
        profile,
        episodes,
        learned,
        Tracker(record["tracker_mode"]),
        record["epsilon"],
        record["validation"],
    )


def _step_json(path: Path, what: str) -> dict[str, Any]:
    return read_json(path, what, schema=what.replace(" ", "-"))


def _summary(run_dir: Path, caresser: Caresser, steps: list[Path]) -> pd.DataFrame:
    """One row per session: the therapist sessions from their logs, the robot's from the
    steps (``goal_mean_attempts`` and ``policy_match_therapist`` are those of the policy the
    session played, and ``model_distance_to_truth`` that of the networks it was planned with,
    against the patient's truth in that very session)."""
    q = caresser.questionnaire
    layout_kw = {"n_levels": q.n_levels, "max_attempts": q.max_attempts}
    rows: list[dict[str, Any]] = []
    for i, log in enumerate(caresser.therapist_logs, start=1):
        episodes = Episodes.from_log(log, **layout_kw)
        rows.append(
            {
                "phase": "therapist",
                "session": i,
                "policy": None,
                "attempts": int(episodes.attempts[0]),
                "mistakes": int(episodes.mistakes[0]),
                "timeouts": int(episodes.timeouts[0]),
                "tokens_by_therapist": int(episodes.tokens_by_therapist[0]),
                "mean_level": float(episodes.actions[episodes.mask].mean()),
            }
        )
    learned = [_step_json(step / "learned.json", "learned step") for step in steps]
    for k in range(1, len(steps)):
        played = _step_json(steps[k] / "played.json", "played session")
        counts = np.asarray(played["level_counts"])
        rows.append(
            {
                "phase": "robot",
                "session": played["session"],
                "policy": played["policy"],
                "attempts": played["attempts"],
                "mistakes": played["mistakes"],
                "timeouts": played["timeouts"],
                "tokens_by_therapist": played["tokens_by_therapist"],
                "mean_level": float(counts @ np.arange(len(counts)) / max(counts.sum(), 1)),
                "rating": played["rating"],
                "goal_mean_attempts": learned[k - 1]["goal_mean_attempts"],
                "policy_match_therapist": learned[k - 1]["policy_match_therapist"],
                "model_distance_to_truth": learned[k - 1]["model_distance_to_truth"],
                "tracker_mode": learned[k]["tracker_mode"],
                "source": played["source"],
            }
        )
        if "exercise" in played:  # exercise adaptation: the exercise the session played
            rows[-1]["exercise"] = "{rule}/{digits}".format(**played["exercise"])
    frame = pd.DataFrame(rows)
    frame["policy"] = frame["policy"].astype("Int64")
    for column in ("rating", "goal_mean_attempts", "policy_match_therapist"):
        if column in frame:
            frame[column] = frame[column].astype("float64")
    if "model_distance_to_truth" in frame:
        frame["model_distance_to_truth"] = frame["model_distance_to_truth"].astype("float64")
    return frame


def study_summary(run_dir: str | os.PathLike) -> pd.DataFrame:
    """The summary table of a run directory (one row per session), read from its files."""
    run_dir = Path(run_dir)
    run = read_run_config(run_dir)
    caresser, steps, _ = restore_loop(run_dir, run.config)
    return _summary(run_dir, caresser, steps)


def write_summary(run_dir: str | os.PathLike, config: CaresserConfig) -> pd.DataFrame:
    """Write a run's ``summary.csv`` from its inputs and step records (one definition of the
    table for ``caresser run``, ``caresser update`` and the app, which calls this whenever its
    history changes: it reads no networks).

    Returns:
        The summary table.
    """
    run_dir = Path(run_dir)
    caresser = Caresser.from_folder(run_dir / PATIENT, config)
    summary = _summary(run_dir, caresser, run_steps(run_dir))
    _write_summary(run_dir, summary)
    return summary


def _write_summary(run_dir: Path, summary: pd.DataFrame) -> None:
    write_atomic(run_dir / "summary.csv", lambda tmp: summary.to_csv(tmp, index=False))


# --- the study -------------------------------------------------------------------------------


def run_patient_study(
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

    Every input (the patient folder, its truth, the settings, the run directory) is checked
    before the run directory is touched; the directory is then held locked.

    Args:
        patient_dir: the patient's folder: questionnaire.json, therapist_session_*.csv, and the
            hidden truth in ``truth/`` (unless ``truth`` is given; not needed with
            ``config.sessions = 0``, the offline phase only).
        run_dir: where the artefacts go: a new or empty directory, or a run directory.
        seed: the run's seed (an int >= 0); the same seed gives byte-identical artefacts.
        resume: continue from the last completed step of an existing run with the same
            settings (else such a run is refused).
        overwrite: start again: delete what a run wrote in ``run_dir`` (only in a run
            directory; other files are kept).
        stop_after: stop after this robot session (for tests of interruption).
        progress: called with each step's measures (``played`` and ``learned``).

    Returns:
        The summary table, one row per session (therapist sessions, then robot sessions).

    Raises:
        ValueError: a bad input or a run directory that cannot be used (nothing is written).
        LockHeld: another process is writing ``run_dir``.
    """
    if os.fspath(run_dir) == "":
        raise ValueError("run_dir must name a directory, got ''")
    patient_dir, run_dir = Path(patient_dir), Path(run_dir)
    seed = check_int("seed", seed, minimum=0)
    caresser = Caresser.from_folder(patient_dir, config)
    if truth is None and (patient_dir / "truth").is_dir():
        truth = load_virtual(patient_dir / "truth")
    if truth is None and config.sessions > 0:
        raise ValueError(
            f"patient folder {str(patient_dir)!r} has no truth/ (the virtual patient who plays "
            "the simulated sessions); run only the offline phase (sessions=0) and fold real "
            "session logs in with caresser update"
        )
    with claim(
        run_dir, RUN_DIRECTORY, _meta(patient_dir, seed, config), fresh=overwrite, resume=resume
    ):
        if not (run_dir / PATIENT).is_dir():
            if run_steps(run_dir):  # its record of the inputs is gone: refuse, do not guess
                raise ValueError(
                    f"run directory {str(run_dir)!r} has steps but no {PATIENT}/ (the inputs it "
                    "was run with), so it cannot be resumed; pass --fresh to start it again"
                )
            _copy_patient(caresser, run_dir / PATIENT)
        caresser, steps, policy = restore_loop(run_dir, config)
        n = len(caresser.therapist_logs)
        last = config.sessions if stop_after is None else min(stop_after, config.sessions)
        exercise = next_exercise(steps, caresser)
        for k in range(len(steps), last + 1):
            if k == 0:
                step, result = learn_offline_step(run_dir, caresser, seed, truth=truth)
                played = None
            else:
                virtual_patient, virtual_therapist = truth
                if config.adaptation is not None:  # the proposal is accepted (no therapist here)
                    virtual_patient = patient_playing(
                        virtual_patient, exercise, config.adaptation.response
                    )
                episodes, frame = virtual_patient.play(
                    policy.probabilities,
                    session_rng(seed, k, 1),
                    session=n + k,
                    timeout=config.timeout,
                )
                if config.adaptation is not None:
                    frame = with_exercise(frame, exercise.rule, exercise.digits)
                real = episodes.mask[0]
                states, levels = episodes.states[0, real], episodes.actions[0, real]
                levels = levels % caresser.profile.n_levels  # the level of a timed action
                step, result = fold_session(  # with the virtual therapist's report sheet
                    run_dir,
                    caresser,
                    seed,
                    frame,
                    ratings=virtual_therapist.rate(policy.layout, states, levels),
                    corrections=virtual_therapist.preferred_levels(policy.layout)[states],
                    source="simulated",
                    truth=truth,
                )
                played = _step_json(step / "played.json", "played session")
            steps.append(step)
            policy = result.learned.policy
            if result.proposal is not None:
                exercise = result.proposal.proposed
            if progress is not None:
                learned = _step_json(step / "learned.json", "learned step")
                progress({"played": played, "learned": learned})
        summary = _summary(run_dir, caresser, steps)
        _write_summary(run_dir, summary)
    return summary


def next_exercise(steps: list[Path], caresser: Caresser) -> ExerciseChoice:
    """The exercise of a run's next session: the latest step's proposal (exercise
    adaptation, ``learned.json``'s ``adaptation``) or, without one, the patient's own."""
    if steps:
        proposal = _step_json(steps[-1] / "learned.json", "learned step").get("adaptation")
        if proposal is not None:
            return exercise_choice(**proposal["proposed"])
    return caresser.own_exercise


def exercise_proposals(run_dir: str | os.PathLike) -> list[tuple[int, dict[str, Any]]]:
    """``(session, proposal)`` of every robot step of a run with exercise adaptation: the
    decision made after that session (``learned.json``'s ``adaptation``), in order."""
    found = []
    for step in run_steps(run_dir)[1:]:
        proposal = _step_json(step / "learned.json", "learned step").get("adaptation")
        if proposal is not None:
            played = _step_json(step / "played.json", "played session")
            found.append((int(played["session"]), proposal))
    return found


class UpdateResult(NamedTuple):
    """What :func:`update_run` did."""

    step: Path
    """The new step folder, ``session_<N+k>_to_policy_<k+1>``."""
    summary: pd.DataFrame
    """The run's summary table, the new session included."""
    policy: Policy
    """Policy k + 1, for the next session."""


def learn_offline_step(
    run_dir: str | os.PathLike,
    caresser: Caresser,
    seed: int,
    *,
    truth: tuple[VirtualPatient, VirtualTherapist] | None = None,
    progress: Progress | None = None,
    timed: bool = False,
) -> tuple[Path, SessionResult]:
    """Alg. 3's offline phase (Steps 1-6) into ``offline_to_policy_01``; the caller holds the
    run directory's lock.

    Args:
        run_dir: the run directory.
        caresser: the loop of the run's patient, before its offline phase.
        seed: the run's seed (GOAL's randomness and the episodes' reaction times).
        truth: the simulated patient and therapist, to compare the policy with (None: real).
        progress: called with each stage's name as it starts (a key of ``STEP_STAGES``).
        timed: record the seconds the step took in ``learned.json`` (the app shows them; a
            run of ``caresser run`` leaves them out, so that a seed gives the same bytes).

    Returns:
        The step folder and the loop's result.
    """
    start = time.perf_counter()
    result = caresser.offline(session_rng(seed, 0, 0), progress)
    learned = _learned_metrics(1, len(caresser.therapist_logs) + 1, result, truth)
    folder, timer = Path(run_dir) / OFFLINE, start if timed else None
    step = _save_step(folder, caresser, result, learned, None, None, seed, 0, timer, progress)
    return step, result


def fold_session(
    run_dir: str | os.PathLike,
    caresser: Caresser,
    seed: int,
    log: LogSource,
    *,
    ratings: np.ndarray | None = None,
    corrections: np.ndarray | None = None,
    sheet: pd.DataFrame | None = None,
    source: str = "log",
    truth: tuple[VirtualPatient, VirtualTherapist] | None = None,
    progress: Progress | None = None,
    timed: bool = False,
) -> tuple[Path, SessionResult]:
    """Alg. 3 after robot session k = (the loop's robot sessions) + 1, written into its step
    ``session_<N+k>_to_policy_<k+1>``; the caller holds the run directory's lock. The one
    learning step of ``caresser run`` (simulated sessions), ``caresser update`` and the app.

    Args:
        run_dir: the run directory.
        caresser: the loop after the run's last step (:func:`restore_loop`).
        seed: the run's seed; the step's randomness comes from it and k only.
        log: the session's log, validated by :meth:`Caresser.update` (a bad one raises and
            nothing is written).
        ratings, corrections: the therapist's (M,) report sheet as :meth:`Caresser.update`
            takes it (NaN where none).
        sheet: the same report sheet as rows (:func:`report_sheet_frame`), kept as the step's
            ``ratings.csv``.
        source: where the session comes from: ``"simulated"``, ``"log"`` or ``"app"``.
        truth: the simulated patient and therapist (None: a real patient).
        progress: called with each stage's name as it starts (a key of ``STEP_STAGES``).
        timed: record the seconds the step took (see :func:`learn_offline_step`).

    Returns:
        The step folder and the loop's result.
    """
    start = time.perf_counter()
    n, k = len(caresser.therapist_logs), len(caresser.robot_logs) + 1
    before = caresser.profile
    result = caresser.update(
        log, session_rng(seed, k, 0), progress, ratings=ratings, corrections=corrections
    )
    played_log = caresser.robot_logs[-1]  # the log as update() validated it
    episodes = Episodes.from_log(  # a timing run's log carries its waits: timed actions
        played_log,
        n_levels=played_log.n_levels,
        max_attempts=played_log.max_attempts,
        timing=caresser.config.goal.timing is not None,
        timeout=caresser.config.timeout,
    )
    rated, labels = caresser.robot_ratings[-1], caresser.robot_labels[-1]
    played = _played_metrics(n + k, k, episodes, source, rated, labels, caresser.profile.n_levels)
    if played_log.exercise is not None:  # the log records the exercise it played
        rule, digits = played_log.exercise
        played["exercise"] = {"rule": rule, "digits": digits}
    learned = _learned_metrics(k + 1, n + k + 1, result, truth, before)
    folder = Path(run_dir) / step_name(n + k, k + 1)
    timer = start if timed else None
    step = _save_step(
        folder, caresser, result, learned, played_log, played, seed, k, timer, progress, sheet
    )
    return step, result


def _save_step(
    folder: Path,
    caresser: Caresser,
    result: SessionResult,
    learned: dict[str, Any],
    log: SessionLog | None,
    played: dict[str, Any] | None,
    seed: int,
    k: int,
    start: float | None,
    progress: Progress | None,
    sheet: pd.DataFrame | None = None,
) -> Path:
    if start is not None:
        learned = learned | {"update_seconds": time.perf_counter() - start}
    if progress is not None:
        progress("save")
    return _write_step(
        folder,
        result,
        learned,
        log=log,
        played=played,
        rng=session_rng(seed, k, 2),
        timeout=caresser.config.timeout,
        sheet=sheet,
    )


def report_sheet_frame(sheet: str | os.PathLike | pd.DataFrame, log: SessionLog) -> pd.DataFrame:
    """A therapist's report sheet of a session (Sect. 6.8), checked against its log.

    Args:
        sheet: a CSV file or a DataFrame with one row per rated move: ``step`` (0..M-1, each
            once) and ``rating`` (1..5) required; ``preferred`` (``lev_k`` or empty: the level
            he would have given), ``session`` and ``assistance`` (if given, they must be the
            log's) and ``time`` optional. The app's ``ratings.csv`` is one.
        log: the session's validated log.

    Returns:
        The sheet with the columns :data:`RATING_COLUMNS`, sorted by step (what a step's
        ``ratings.csv`` holds).

    Raises:
        ValueError: naming the sheet, the row, the column and the value.
    """
    where = (
        f"report sheet {str(sheet)!r}"
        if not isinstance(sheet, pd.DataFrame)
        else "the report sheet"
    )
    if isinstance(sheet, pd.DataFrame):
        frame = sheet.astype(str)
    else:
        try:
            frame = pd.read_csv(sheet, dtype=str, keep_default_na=False)
        except (OSError, ValueError, UnicodeDecodeError) as err:
            raise ValueError(f"{where} cannot be read as CSV: {shorten(str(err), 120)}") from None
    missing = [c for c in ("step", "rating") if c not in frame.columns]
    if missing:
        raise ValueError(f"{where} needs the columns step and rating, it lacks {missing}")
    session = int(log.session[0]) if log.n_moves else None
    levels = [f"lev_{k}" for k in range(log.n_levels)]
    rows, seen = [], set()
    for i, row in enumerate(frame.to_dict("records"), start=1):

        def bad(column: str, expected: str, row=row, i=i) -> ValueError:
            value = shorten(repr(row[column]), 40)
            return ValueError(f"{where}, row {i}: {column} must be {expected}, got {value}")

        step, rating = str(row["step"]).strip(), str(row["rating"]).strip()
        if not step.isdigit() or int(step) >= log.n_moves or int(step) in seen:
            raise bad("step", f"a move of the log not rated before, 0..{log.n_moves - 1}")
        if rating not in {"1", "2", "3", "4", "5"}:
            raise bad("rating", "an integer 1..5")
        step = int(step)
        seen.add(step)
        preferred = str(row.get("preferred", "")).strip()
        if preferred and preferred not in levels:
            raise bad("preferred", f"a level lev_0..lev_{log.n_levels - 1} or empty")
        given = f"lev_{int(log.tab[step])}"
        if "session" in row and str(row["session"]).strip() != str(session):
            raise bad("session", f"the log's session {session}")
        if "assistance" in row and str(row["assistance"]).strip() != given:
            raise bad("assistance", f"the level the log gave at step {step}, {given}")
        rows.append([session, step, given, int(rating), preferred, str(row.get("time", ""))])
    out = pd.DataFrame(rows, columns=list(RATING_COLUMNS))
    return out.sort_values("step").reset_index(drop=True)


def sheet_arrays(sheet: pd.DataFrame, moves: int) -> tuple[np.ndarray, np.ndarray]:
    """A report sheet (:func:`report_sheet_frame`) as :meth:`Caresser.update` takes it: (M,)
    ratings and (M,) corrections, NaN where none.

    Args:
        sheet: the sheet's rows (``step``, ``rating``, ``preferred`` as ``lev_k`` or "").
        moves: M, the moves of the session's log.
    """
    rated, corrected = np.full(moves, np.nan), np.full(moves, np.nan)
    for row in sheet.itertuples(index=False):
        step = int(row.step)
        rated[step] = float(row.rating)
        if str(row.preferred):
            corrected[step] = float(str(row.preferred).removeprefix("lev_"))
    return rated, corrected


def update_run(
    run_dir: str | os.PathLike,
    log: LogSource,
    *,
    ratings: str | os.PathLike | pd.DataFrame | None = None,
) -> UpdateResult:
    """Fold a real session's log into a run: update the networks, relearn, write the step.

    The session is the run's next one: robot session k = (completed robot sessions) + 1,
    played with policy k, which is session N + k of the patient; the log must hold that
    session only. A simulated run must have played all its ``sessions`` first. Randomness
    comes from the run's seed and k, as in :func:`run_patient_study`. A run of the app is
    continued the same way while the app is closed (the app holds the lock while open).

    Args:
        run_dir: a run directory (``caresser run``, ``--sessions 0`` making one with the
            offline phase only, or the app's).
        log: the session's log, a CSV file or a DataFrame in the session-log schema.
        ratings: the therapist's report sheet of the session (:func:`report_sheet_frame`: a
            CSV file such as the app's ``ratings.csv``, or a DataFrame); its ratings and
            corrections go to :meth:`Caresser.update` (the corrections teach the therapist
            network under ``therapist_update="corrections"``) and it is kept as the step's
            ``ratings.csv``. None: no sheet.

    Returns:
        The new step, the run's summary and the next policy.

    Raises:
        ValueError: not a run directory, a run not ready for real sessions, a session live in
            the app, or a log or sheet that is not valid or not the next session; nothing in
            the run directory changes.
        LockHeld: another process (an open app included) is writing ``run_dir``.
    """
    run_dir = Path(run_dir)
    with claim(run_dir, RUN_DIRECTORY, None, name="run directory") as meta:
        run = _run_config(meta, f"run configuration file {str(run_dir / 'config.json')!r}")
        if (run_dir / LIVE / "session.json").is_file():
            raise ValueError(
                f"run directory {str(run_dir)!r} has a session in progress in caresser app "
                f"({LIVE}/); finish or abandon it in the app first"
            )
        # The inputs first, from the patient's questionnaire alone: a bad log or sheet is
        # refused before the networks are read (pgmpy takes seconds per file).
        done = len(run_steps(run_dir)) - 1
        check_real_sessions(run_dir, done, run.config)
        q = Questionnaire.load(run_dir / PATIENT / "questionnaire.json")
        n, k = len(therapist_log_paths(run_dir / PATIENT)), done + 1
        kw = {"n_levels": q.n_levels, "max_attempts": q.max_attempts}
        validated = session_log(log, **kw, timeout=run.config.timeout)
        sessions = sorted(set(validated.session.tolist()))
        if sessions != [n + k]:
            where = f"{str(log)!r}" if isinstance(log, str | os.PathLike) else "the log"
            raise ValueError(
                f"session log {where} holds session(s) {sessions}; the run's next session is "
                f"{n + k} (robot session {k}, after {n} therapist sessions), one per log"
            )
        sheet = rated = corrected = None
        if ratings is not None:
            sheet = report_sheet_frame(ratings, validated)
            rated, corrected = sheet_arrays(sheet, validated.n_moves)
        caresser, steps, _ = restore_loop(run_dir, run.config)
        step, result = fold_session(
            run_dir,
            caresser,
            run.seed,
            validated,
            ratings=rated,
            corrections=corrected,
            sheet=sheet,
            source="log",
        )
        summary = _summary(run_dir, caresser, [*steps, step])
        _write_summary(run_dir, summary)
    return UpdateResult(step, summary, result.learned.policy)


__all__ = [
    "ABANDONED",
    "APP_BACKUP",
    "LIVE",
    "OFFLINE",
    "PATIENT",
    "RATING_COLUMNS",
    "RUN_DIRECTORY",
    "RUN_FORMAT",
    "STEP_STAGES",
    "RunConfig",
    "UpdateResult",
    "check_real_sessions",
    "completed_sessions",
    "fold_session",
    "learn_offline_step",
    "learning_metrics",
    "read_run_config",
    "report_sheet_frame",
    "restore_loop",
    "run_patient_study",
    "run_steps",
    "session_rng",
    "sheet_arrays",
    "step_folder",
    "step_name",
    "step_result",
    "study_summary",
    "update_run",
    "write_summary",
]
