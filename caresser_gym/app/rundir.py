"""One patient's run directory, as the session app keeps it.

The directory is of the format that ``caresser run`` and ``caresser update`` write
(``caresser-run/3``, :mod:`caresser_gym.studies.rundir`: its page in the guide is
docs/guide/run-directories.md): the marker, ``patient/`` (the questionnaire, its draft and the
therapist sessions), one step folder per pass of Alg. 3, each written whole
(``offline_to_policy_01``, then ``session_<N+k>_to_policy_<k+1>`` after robot session k, with
its log, ``played.json``, the report sheet ``ratings.csv`` and what was learnt), the summary and
the plot. So a patient started here is continued with ``caresser update`` and studied from the
command line, and a run of ``caresser run`` opens here. The app's own entries::

    live/                         the session being played: session.json (its board and
                                  settings), log.csv (rewritten atomically after every move),
                                  ratings.csv (the report sheet so far), closed.json (the
                                  therapist closed the sheet: the update may run)
    abandoned/<name>/             live sessions the therapist abandoned, kept as they were
    .lock                         held while an app serves the directory
                                  (caresser_gym.records.lock)

The app holds the lock for as long as it serves the directory (``caresser app --run``; with
``--clinic``, while the patient is open), so ``caresser update`` refuses it then, naming the
app's process, and the app refuses a directory that a command is writing. With the app
closed, ``caresser update RUN LOG.csv --ratings ratings.csv`` folds a session in as the app
does; it refuses a run with a live session (resume or abandon it in the app first). The app's
earlier format (``caresser-app-run/1``) is migrated in place when it is opened
(:mod:`caresser_gym.studies.migrate`).

The loop itself is :class:`caresser_gym.loop.caresser.Caresser`.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from caresser_gym.app import core
from caresser_gym.app.session import ROBOT, THERAPIST, LiveSession, Setup

LIVE = core.LIVE
ABANDONED = core.ABANDONED
CLOSED = "closed.json"
MAX_PATIENT_NAME = 64
"""The longest patient pseudonym, in characters (the pages show it in every poll)."""
RATING_COLUMNS = core.RATING_COLUMNS
"""ratings.csv: one row per rated robot action (Sect. 6.8's report sheet): the log's session
and step, the level the robot gave, the therapist's rating 1..5 ("I strongly disagree" ..
"I strongly agree"), the level the therapist would have given (empty if none), and when."""


class Run:
    """One patient's run directory (see the module docstring).

    Args:
      path: the directory; created if missing. It must be empty, or a run directory (the
        app's or ``caresser run``'s) with the same seed and loop settings; one of the app's
        earlier format is migrated. The caller holds its lock (the server does).
      seed: the run's seed.
      config: the loop's settings (Alg. 3's inputs); ``config.sessions``, the robot sessions
        planned, is what the pages show (the run's marker records none simulated).

    A robot session is learnt from once the therapist closes it: its report sheet (ratings
    and corrections, Sect. 6.8) is complete then, so every ``therapist_update`` works,
    ``"corrections"`` included.

    Raises:
      ValueError: the directory is a file, holds something else, or holds a run with other
        settings (see :func:`caresser_gym.app.core.open_run_dir`).
    """

    def __init__(self, path: str | Path, seed: int, config: core.CaresserConfig) -> None:
        self.path = Path(path)
        marker = core.open_run_dir(self.path, seed, config)
        self.seed = int(marker["seed"])
        # The run's own settings (a run of caresser run keeps its simulated sessions).
        self.config = core.CaresserConfig.from_dict(marker["config"])
        self.planned = config.sessions
        self._questionnaire: core.Questionnaire | None = None

    # --- the patient -----------------------------------------------------------------------

    @property
    def patient_dir(self) -> Path:
        return self.path / core.PATIENT_DIR

    def questionnaire(self) -> core.Questionnaire | None:
        """The patient's questionnaire (None before it is filled in); read once, as the pages
        ask for the state several times a second."""
        if self._questionnaire is None:
            path = self.patient_dir / "questionnaire.json"
            self._questionnaire = core.Questionnaire.load(path) if path.is_file() else None
        return self._questionnaire

    def create_patient(self, data: Any) -> core.Questionnaire:
        """Validate the questionnaire's answers and save them (once: a run has one patient)."""
        if self.questionnaire() is not None:
            raise ValueError("this run directory already has its patient; use another --run")
        questionnaire = core.Questionnaire.from_dict(data, "questionnaire")
        name = questionnaire.patient
        if not isinstance(name, str):
            raise ValueError(f"questionnaire: patient must be a string, got {type(name).__name__}")
        if not 0 < len(name.strip()) <= MAX_PATIENT_NAME:
            raise ValueError(
                f"questionnaire: patient must be a pseudonym of 1..{MAX_PATIENT_NAME} characters, "
                f"got {len(name)} characters"
            )
        if questionnaire.n_levels != len(core.AssistanceLevel):
            raise ValueError(
                f"questionnaire: the app shows Table 1's {len(core.AssistanceLevel)} assistance "
                f"levels lev_0..lev_6, the answers score {questionnaire.n_levels}"
            )
        core.questionnaire_cpds(questionnaire)  # contradictory answers raise here
        questionnaire.save(self.patient_dir / "questionnaire.json")
        self.draft_path.unlink(missing_ok=True)
        self._questionnaire = questionnaire
        return questionnaire

    @property
    def draft_path(self) -> Path:
        return self.patient_dir / "questionnaire-draft.json"

    def draft(self) -> dict[str, Any] | None:
        """The questionnaire's answers so far (None: none kept, or the patient is created)."""
        if self.questionnaire() is not None or not self.draft_path.is_file():
            return None
        return core.read_json(self.draft_path, "questionnaire draft")

    def save_draft(self, data: Any) -> None:
        """Keep the answers given so far, as they are (checked when the questionnaire is
        saved), so that a page reloaded or a save refused for a missing answer loses none."""
        if self.questionnaire() is not None:
            raise ValueError("the questionnaire is saved already; a draft has no use now")
        if not isinstance(data, dict):
            raise TypeError(f"draft must be a JSON object, got {type(data).__name__}")
        self.patient_dir.mkdir(exist_ok=True)
        core.write_json_atomic(self.draft_path, data)

    def therapist_logs(self) -> list[Path]:
        return core.therapist_log_paths(self.patient_dir)

    # --- sessions ----------------------------------------------------------------------------

    def completed(self) -> int:
        """The last completed session: -1 none, 0 the offline phase, k robot session k."""
        return core.completed_sessions(self.path)

    def step_dir(self, k: int) -> Path:
        """The step folder of robot session k (0: the offline phase), written or not."""
        return core.step_folder(self.path, len(self.therapist_logs()), k)

    def next_setup(
        self,
        kind: str,
        board_rng: np.random.Generator | None = None,
        exercise: core.ExerciseChoice | None = None,
    ) -> Setup:
        """The settings and board of the next session of ``kind``; ``exercise``: the one a
        robot session of exercise adaptation plays (None: the questionnaire's)."""
        q = self.questionnaire()
        if q is None:
            raise ValueError("fill in the questionnaire first: the run has no patient yet")
        n_therapist = len(self.therapist_logs())
        if kind == THERAPIST:
            if self.completed() >= 0:
                raise ValueError(
                    "the offline phase is done: therapist sessions can no longer change the "
                    "robot's first policy (Alg. 3); play robot sessions"
                )
            number = n_therapist + 1
        else:
            if self.completed() < 0:
                raise ValueError("learn the robot's first policy (the offline phase) first")
            core.check_real_sessions(self.path, self.completed(), self.config)
            number = n_therapist + self.completed() + 1
        # A new board for every start, an abandoned session's included (Sect. 4.2: patients
        # never play the same sequence twice).
        starts = (
            len(list((self.path / ABANDONED).glob("*"))) if (self.path / ABANDONED).is_dir() else 0
        )
        rng = board_rng or core.move_rng(self.seed, number, starts, 5)
        return Setup(
            kind=kind,
            session=number,
            board=core.generate_board(*(exercise or (q.rule, q.digits)), rng),
            n_levels=q.n_levels,
            max_attempts=q.max_attempts,
            timeout=self.config.timeout,
            seed=self.seed,
            timing=self.timing,
        )

    @property
    def timing(self) -> bool:
        """Whether the run learns when to assist (its GOAL therapist has a timing rule): then
        every session offers each level at a moment (``docs/design/timing.md``)."""
        return self.config.goal.timing is not None

    def policy_for_next(self) -> tuple[Path, core.Policy]:
        """The policy of the next robot session: the last completed session's."""
        path = self.step_dir(self.completed()) / "policy.json"
        return path, core.Policy.load(path)

    def robot_number(self, setup: Setup) -> int:
        """k of a robot session from its log session number."""
        return setup.session - len(self.therapist_logs())

    # --- the live journal --------------------------------------------------------------------

    @property
    def live_dir(self) -> Path:
        return self.path / LIVE

    def start_live(self, session: LiveSession, policy_path: Path | None) -> None:
        if self.live_dir.exists():
            raise ValueError("a session is already live; resume or abandon it first")
        meta = {
            "format": "caresser-app-session/1",
            "setup": session.setup.to_dict(),
            "policy": None if policy_path is None else str(policy_path.relative_to(self.path)),
            "started": time.strftime("%Y-%m-%d %H:%M:%S"),
        }
        # session.json last: a live folder without it is a start that never finished.
        self.live_dir.mkdir()
        self.save_live(session)
        core.write_json_atomic(self.live_dir / "session.json", meta)

    def save_live(self, session: LiveSession) -> None:
        """Write the session's log so far, atomically (the journal of the session)."""
        s = session.setup
        core.write_log(
            session.log(),
            self.live_dir / "log.csv",
            n_levels=s.n_levels,
            max_attempts=s.max_attempts,
            timeout=s.timeout,
            allow_empty=True,  # the journal of a session without a move yet
        )

    def live_status(self) -> str:
        """``"none"``, ``"interrupted"`` (to resume or abandon), ``"report"`` (a finished robot
        session whose report sheet the therapist has not closed yet), ``"update"`` (closed, its
        update not completed), or ``"saved"`` (finished and stored; only the journal is
        left)."""
        meta = self._live_meta()
        if meta is None:
            return "none"
        setup = Setup.from_dict(meta["setup"])
        log = self._live_log(setup)
        if setup.kind == THERAPIST:
            saved = self.patient_dir / f"therapist_session_{setup.session}.csv"
            return "saved" if saved.is_file() else "interrupted"
        if self.step_dir(self.robot_number(setup)).is_dir():  # written whole
            return "saved"
        session = LiveSession.replay(setup, log, self._policy(meta))
        if not session.done:
            return "interrupted"
        return "update" if self.closed() else "report"

    def closed(self) -> bool:
        """Whether the therapist has closed the live robot session's report sheet."""
        return (self.live_dir / CLOSED).is_file()

    def close_sheet(self, session: LiveSession) -> None:
        """The therapist closes the finished robot session's report sheet: no rating changes
        after this, and the update learns from it."""
        if session.setup.kind != ROBOT or not session.done:
            raise ValueError("only a finished robot session's report sheet can be closed")
        if self.closed():
            raise ValueError("the report sheet of this session is already closed")
        meta = {"closed": time.strftime("%Y-%m-%d %H:%M:%S"), "ratings": len(self.ratings())}
        core.write_json_atomic(self.live_dir / CLOSED, meta)

    def load_live(self) -> tuple[LiveSession, Path | None]:
        """The live session, replayed from its journal, and the policy file it plays."""
        meta = self._live_meta()
        if meta is None:
            raise ValueError("no session is live")
        setup = Setup.from_dict(meta["setup"])
        policy_path = None if meta["policy"] is None else self.path / meta["policy"]
        return LiveSession.replay(setup, self._live_log(setup), self._policy(meta)), policy_path

    def finish_therapist(self, session: LiveSession) -> Path:
        """Store a finished therapist session with the patient's logs; clear the journal."""
        if not session.done or session.setup.kind != THERAPIST:
            raise ValueError("only a finished therapist session can be stored")
        s = session.setup
        path = self.patient_dir / f"therapist_session_{s.session}.csv"
        core.write_log(
            session.log(), path, n_levels=s.n_levels, max_attempts=s.max_attempts, timeout=s.timeout
        )
        self.clear_live()
        return path

    def learn_robot(
        self,
        caresser: core.Caresser,
        session: LiveSession,
        progress: core.Progress | None = None,
    ) -> None:
        """Alg. 3's update after a finished robot session k whose report sheet is closed, into
        its step folder (its log and report sheet included), written whole. Skipped if done.

        Args:
          progress: called with each stage's name as it starts (``core.UPDATE_STAGES``).
        """
        if not session.done or session.setup.kind != ROBOT:
            raise ValueError("only a finished robot session can update the policy")
        if not self.closed():
            raise ValueError("close the session's report sheet before the robot learns from it")
        if not self.step_dir(self.robot_number(session.setup)).is_dir():
            log = session.log()
            if self.config.adaptation is not None:  # the log records the exercise played
                log = core.with_exercise(log, session.setup.board.rule, session.setup.board.digits)
            core.learn_after_session(self.path, caresser, log, self.seed, progress, self.ratings())

    def close_robot(self, session: LiveSession) -> None:
        """Clear the journal of a learnt robot session (its folder holds its report sheet)."""
        folder = self.step_dir(self.robot_number(session.setup))
        if not folder.is_dir():
            raise ValueError(f"robot session {str(folder)!r} has not been learnt from yet")
        self.clear_live()

    def abandon_live(self) -> Path:
        """Move the live session to ``abandoned/``: kept, but never used for learning."""
        meta = self._live_meta() or {"setup": {"kind": "unknown", "session": "x"}}
        name = f"{meta['setup']['kind']}_session_{meta['setup']['session']}_{time.strftime('%Y%m%d-%H%M%S')}"
        (self.path / ABANDONED).mkdir(exist_ok=True)
        # Two abandons in one second get one name: number the later ones.
        target, n = self.path / ABANDONED / name, 1
        while target.exists():
            n += 1
            target = self.path / ABANDONED / f"{name}_{n}"
        self.live_dir.rename(target)
        return target

    def clear_live(self) -> None:
        if self.live_dir.exists():
            shutil.rmtree(self.live_dir)

    def _live_meta(self) -> dict[str, Any] | None:
        path = self.live_dir / "session.json"
        if not path.is_file():
            if self.live_dir.exists():  # a start that never finished: nothing was played
                shutil.rmtree(self.live_dir)
            return None
        return core.read_json(path, "live session")

    def _live_log(self, setup: Setup) -> pd.DataFrame:
        return core.read_log(
            self.live_dir / "log.csv",
            n_levels=setup.n_levels,
            max_attempts=setup.max_attempts,
            timeout=setup.timeout,
            allow_empty=True,
        )

    def _policy(self, meta: dict[str, Any]) -> core.Policy | None:
        return None if meta["policy"] is None else core.Policy.load(self.path / meta["policy"])

    # --- ratings (Sect. 6.8) -----------------------------------------------------------------

    def ratings(self, k: int | None = None) -> pd.DataFrame:
        """The ratings of robot session k (None: the live session's)."""
        path = self.live_dir / "ratings.csv" if k is None else self.step_dir(k) / "ratings.csv"
        if not path.is_file():
            return pd.DataFrame(columns=list(RATING_COLUMNS))
        return pd.read_csv(path, keep_default_na=False, dtype={"preferred": str})

    def rate(self, session: LiveSession, step: int, rating: int, preferred: int | None) -> dict:
        """The therapist's rating of the robot's action at ``step`` of the live robot session."""
        if session.setup.kind != ROBOT:
            raise ValueError("ratings are for the robot's actions, in robot sessions")
        if self.closed():
            raise ValueError("the report sheet of this session is closed: the robot learns from it")
        if isinstance(step, bool) or not isinstance(step, int) or not 0 <= step <= session.step:
            raise ValueError(
                f"step must be a move of this session, 0..{session.step}, got {step!r}"
            )
        if step == session.step and session.assistance is None:
            raise ValueError(f"the robot has not acted at step {step} yet")
        if isinstance(rating, bool) or not isinstance(rating, int) or not 1 <= rating <= 5:
            raise ValueError(f"rating must be an int in 1..5, got {rating!r}")
        n = session.setup.n_levels
        if preferred is not None and (
            isinstance(preferred, bool) or not isinstance(preferred, int) or not 0 <= preferred < n
        ):
            raise ValueError(f"preferred must be a level in 0..{n - 1} or null, got {preferred!r}")
        given = (
            session.rows[step]["assistance"]
            if step < session.step
            else f"lev_{session.assistance.level}"
        )
        row = {
            "session": session.setup.session,
            "step": step,
            "assistance": given,
            "rating": rating,
            "preferred": "" if preferred is None else f"lev_{preferred}",
            "time": time.strftime("%Y-%m-%d %H:%M:%S"),
        }
        frame = self.ratings()
        frame = frame[frame["step"].astype(int) != step] if len(frame) else frame
        frame = pd.concat([frame, pd.DataFrame([row])], ignore_index=True)
        frame = frame.sort_values("step").reset_index(drop=True)[list(RATING_COLUMNS)]
        core.write_atomic(self.live_dir / "ratings.csv", lambda tmp: frame.to_csv(tmp, index=False))
        return row

    # --- history and plots -------------------------------------------------------------------

    def summary(self) -> pd.DataFrame | None:
        """Write ``summary.csv``, the run's table as ``caresser run`` and ``caresser update``
        write it (:func:`caresser_gym.studies.rundir.write_summary`); None before the
        patient's first session."""
        if self.questionnaire() is None or not self.therapist_logs():
            return None
        return core.write_summary(self.path, self.config)

    def summary_rows(self) -> list[dict[str, Any]]:
        """The rows of :meth:`summary`, as dictionaries: the therapist sessions' measures from
        their logs (as ``caresser run`` summarises them), the robot sessions' from their
        steps (``played.json``, ``learned.json``), with the therapist's mean rating (NaN when
        none) and what the update did."""
        q = self.questionnaire()
        if q is None:
            return []
        kw = {"n_levels": q.n_levels, "max_attempts": q.max_attempts}
        kw |= {"timeout": self.config.timeout}
        logs = self.therapist_logs()
        rows = core.therapist_rows([core.session_log(path, **kw) for path in logs])
        learned = [self.learned(k) for k in range(self.completed() + 1)]
        for k in range(1, len(learned)):
            played = core.read_json(
                self.step_dir(k) / "played.json", "played session", schema="played-session"
            )
            rating = played["rating"]  # the report sheet's, or a simulated therapist's
            rows.append(
                {"phase": "robot", "session": len(logs) + k, "robot_session": k}
                | core.summary_measures(played)
                | {
                    "rating": float("nan") if rating is None else float(rating),
                    "ratings": len(self.ratings(k)),
                    "goal_mean_attempts": learned[k - 1]["goal_mean_attempts"],
                    "tracker_mode": learned[k]["tracker_mode"],
                    "model_change": _number(learned[k].get("model_change")),
                    "update_seconds": _number(learned[k].get("update_seconds")),
                    "source": played["source"],
                }
            )
        return rows

    def learned(self, k: int) -> dict[str, Any]:
        """What the learning step after robot session k (0: the offline phase) recorded."""
        path = self.step_dir(k) / "learned.json"
        return core.read_json(path, "learned step", schema="learned-step")

    def session_report(self, number: int) -> dict[str, Any]:
        """What the printed report of session ``number`` (the log's, counted over all) shows:
        who chose the help, its summary row, and its moves with the therapist's rating and
        correction of each (robot sessions).

        Raises:
          ValueError: no completed session has that number.
        """
        rows = {row["session"]: row for row in self.summary_rows()}
        if isinstance(number, bool) or not isinstance(number, int) or number not in rows:
            raise ValueError(f"session must be a completed session {sorted(rows)}, got {number!r}")
        row = rows[number]
        q = self.questionnaire()
        kw = {
            "n_levels": q.n_levels,
            "max_attempts": q.max_attempts,
            "timeout": self.config.timeout,
        }
        if row["phase"] == THERAPIST:
            log, sheet = core.read_log(self.therapist_logs()[number - 1], **kw), {}
        else:
            k = row["robot_session"]
            log = core.read_log(self.step_dir(k) / "log.csv", **kw)
            sheet = {int(r.step): r for r in self.ratings(k).itertuples(index=False)}
        moves = []
        for move in log.to_dict("records"):
            rated = sheet.get(int(move["step"]))
            moves.append(
                move
                | {
                    "rating": None if rated is None else int(rated.rating),
                    "preferred": None if rated is None or not rated.preferred else rated.preferred,
                }
            )
        return {"session": number, "summary": row, "moves": moves, "patient": q}

    def plot(self, rows: list[dict[str, Any]] | None = None) -> Path | None:
        """Draw ``plots/run.png`` from the summary rows (:meth:`summary_rows`, read afresh
        when None); None before the first session."""
        summary = pd.DataFrame(self.summary_rows() if rows is None else rows)
        if summary.empty:
            return None
        return core.plot_run(summary, self.path / "plots" / "run.png", model="model_change")


def _number(value: float | None) -> float:
    """A record's optional number; NaN where it has none (a step of caresser run is untimed)."""
    return float("nan") if value is None else float(value)
