"""One live session at the board: the state machine between the therapist, the robot and the patient.

A session is a therapist session (the therapist chooses the assistance level before every
move) or a robot session (the policy chooses it). Every move goes through
:class:`caresser_gym.task.exercise.Exercise`, the project's rules: the right token is placed, a
wrong one goes back, a move at or after the timeout is a timeout, and after ``max_attempts``
failures on a token the therapist places it. The browser only shows the board and reports
what the patient touched and how long it took.

States::

    choose_level --(therapist chooses)--> await_move --(move / timeout)--> choose_level | done
                      (robot sessions skip choose_level: the policy chooses at once)

A timed session (a run with timing, ``docs/design/timing.md``) offers each move's level at a
moment: now, or after T/3 or 2T/3 without a move. The therapist chooses the level and the
wait (:meth:`LiveSession.give`); in a robot session the policy plans both and the move waits
in choose_level for the therapist, who starts it with the planned wait or overrides it
(:meth:`LiveSession.offer`): the wait must be fixed before the move's clock runs, so that the
logged wait is the one the patient met. The patient's page prompts the turn (lev_0) until
the moment and offers the level then, if no token has been picked; the log's ``wait`` column
records the wait, and the move saw the offer exactly when ``reaction_time >= wait``.

Each move adds one row to the session log in the project's schema (:mod:`caresser_gym.records.logs`);
:meth:`LiveSession.replay` rebuilds a session from its journal (the board and the log) by
replaying the log through the rules, so a server that was killed resumes where the last
logged move left it.
"""

from __future__ import annotations

import dataclasses
import enum
from typing import Any

import numpy as np
import pandas as pd

from caresser_gym.app.assistance import Assistance, assist, feedback
from caresser_gym.app.core import (
    MAX_ELAPSED_TIME,
    MOMENTS,
    N_MOMENTS,
    TASK_LENGTH,
    Board,
    Exercise,
    Outcome,
    PatientAction,
    Policy,
    level_names,
    make_log,
    move_rng,
    policy_level,
    policy_state,
    session_log,
    split_action,
    wait_seconds,
)

THERAPIST = "therapist"
ROBOT = "robot"


class Phase(enum.Enum):
    CHOOSE_LEVEL = "choose_level"
    AWAIT_MOVE = "await_move"
    DONE = "done"


@dataclasses.dataclass(frozen=True)
class Setup:
    """What a session is played with; stored in the journal when it starts.

    Attributes:
      kind: ``"therapist"`` or ``"robot"``.
      session: the session number written in the log's ``session`` column.
      board: the dealt board.
      n_levels, max_attempts, timeout: of the exercise (timeout in seconds).
      seed: the run's seed (the policy's draws and the areas of lev_4 derive from it).
      timing: the session offers each level at a moment (module docstring); False in the
        journals of earlier versions.
    """

    kind: str
    session: int
    board: Board
    n_levels: int
    max_attempts: int
    timeout: float
    seed: int
    timing: bool = False

    def __post_init__(self) -> None:
        if self.kind not in (THERAPIST, ROBOT):
            raise ValueError(f"session kind must be 'therapist' or 'robot', got {self.kind!r}")
        if not isinstance(self.timing, bool):
            raise TypeError(f"timing must be True or False, got {self.timing!r}")

    @property
    def n_actions(self) -> int:
        """The policy's actions: the levels, or the timed actions (3 L) of a timed session."""
        return self.n_levels * (N_MOMENTS if self.timing else 1)

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "session": self.session,
            "rule": self.board.rule,
            "digits": self.board.digits,
            "tokens": self.board.tokens.tolist(),
            "n_levels": self.n_levels,
            "max_attempts": self.max_attempts,
            "timeout": self.timeout,
            "seed": self.seed,
            "timing": self.timing,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Setup:
        try:
            board = Board(data["rule"], int(data["digits"]), np.array(data["tokens"]))
            return cls(
                str(data["kind"]),
                int(data["session"]),
                board,
                int(data["n_levels"]),
                int(data["max_attempts"]),
                float(data["timeout"]),
                int(data["seed"]),
                data.get("timing", False),
            )
        except (KeyError, TypeError) as err:
            raise ValueError(f"session journal is malformed: {err!r}") from None


class LiveSession:
    """A session in progress (see the module docstring).

    Args:
      setup: the session's settings and board.
      policy: the robot's policy (robot sessions only).
    """

    def __init__(self, setup: Setup, policy: Policy | None = None) -> None:
        if (setup.kind == ROBOT) != (policy is not None):
            raise ValueError("a robot session needs the robot's policy, a therapist session none")
        if policy is not None and (
            policy.n_levels != setup.n_actions or policy.max_attempts != setup.max_attempts
        ):
            timed = f", {N_MOMENTS} moments of {setup.n_levels} levels" if setup.timing else ""
            raise ValueError(
                f"the policy ({policy.n_levels} actions, {policy.max_attempts} attempts) does not "
                f"fit the session ({setup.n_actions} actions{timed}, {setup.max_attempts} attempts)"
            )
        self.setup = setup
        self.policy = policy
        self.exercise = Exercise(
            setup.board, max_attempts=setup.max_attempts, timeout=setup.timeout
        )
        self.rows: list[dict[str, Any]] = []
        self.numbers: list[int | None] = []
        """The token moved at each step (None for a timeout or a replayed move)."""
        self.previous = Outcome.CORRECT
        self.assistance: Assistance | None = None
        self.moment: int | None = None
        """The moment (index of ``MOMENTS``) of the offer of the move being played, once fixed."""
        self.planned: tuple[Assistance, int] | None = None
        """What the policy plans for the move of a timed robot session before it starts: the
        assistance and its moment (None once the therapist starts the move)."""
        self.last: dict[str, Any] | None = None
        self._next_move()

    # --- the state -----------------------------------------------------------------------

    @property
    def step(self) -> int:
        """Index of the move being played (= moves logged so far)."""
        return len(self.rows)

    @property
    def phase(self) -> Phase:
        if self.exercise.done:
            return Phase.DONE
        return Phase.CHOOSE_LEVEL if self.assistance is None else Phase.AWAIT_MOVE

    @property
    def done(self) -> bool:
        return self.exercise.done

    @property
    def state(self) -> int | None:
        """The MDP state of the move being played (robot sessions), None when done."""
        if self.done or self.policy is None:
            return None
        ex = self.exercise
        return policy_state(self.policy, ex.tokens_placed, ex.attempt, self.previous)

    def log(self) -> pd.DataFrame:
        """The session log so far, in the project's schema."""
        return make_log(self.rows)

    # --- what happens --------------------------------------------------------------------

    def give(self, level: int, wait: str = "now") -> Assistance:
        """The therapist gives assistance ``level`` before the patient's move, at the moment
        ``wait`` (a name of ``MOMENTS``; only ``"now"`` in a session without timing)."""
        if self.setup.kind != THERAPIST:
            raise ValueError("in a robot session the policy chooses the level, not the therapist")
        if self.phase is not Phase.CHOOSE_LEVEL:
            raise ValueError(
                f"no level can be chosen now: the session is in phase {self.phase.value!r}"
            )
        if (
            isinstance(level, bool)
            or not isinstance(level, int)
            or not 0 <= level < self.setup.n_levels
        ):
            raise ValueError(f"level must be an int in 0..{self.setup.n_levels - 1}, got {level!r}")
        moment = self._moment(wait)
        self.assistance, self.moment = self._assist(level), moment
        return self.assistance

    def offer(self, wait: str | None = None) -> Assistance:
        """The therapist starts a move of a timed robot session: the policy's planned level at
        the planned moment, or at the moment ``wait`` (a name of ``MOMENTS``) if he overrides
        it. The level stays the robot's (he corrects it on the report sheet, as in every
        robot session)."""
        if self.planned is None:
            raise ValueError(
                "no planned offer to start: only a timed robot session's move, before it "
                f"starts, has one (the session is in phase {self.phase.value!r})"
            )
        assistance, planned = self.planned
        moment = planned if wait is None else self._moment(wait)
        self.assistance, self.moment, self.planned = assistance, moment, None
        return assistance

    def move(self, number: int, reaction_time: float, elapsed_time: float) -> dict[str, Any]:
        """The patient moved token ``number``: picked ``reaction_time`` s after the start of
        the move (the assistance, unless a timed session offers it later), placed
        ``elapsed_time`` s after picking. Returns the logged row."""
        self._check_move()
        for name, value in (("reaction_time", reaction_time), ("elapsed_time", elapsed_time)):
            # Checked before anything changes, against the log's own bound, so that the journal
            # never refuses the move afterwards. A comparison, not np.isfinite: NaN fails it,
            # and an int beyond 64 bits compares where np.isfinite raises a TypeError.
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not 0 <= value <= MAX_ELAPSED_TIME
            ):
                raise ValueError(
                    f"{name} must be a number of seconds in 0..{MAX_ELAPSED_TIME:g}, got {value!r}"
                )
        if isinstance(number, bool) or not isinstance(number, int):
            raise ValueError(f"number must be the int on a token, got {number!r}")
        move = self.exercise.move(number, float(reaction_time))
        if move.action is PatientAction.TIMEOUT:  # picked only after the timeout: a timeout
            reaction_time, elapsed_time = self.setup.timeout, 0.0
        return self._record(move, float(reaction_time), float(elapsed_time))

    def time_out(self) -> dict[str, Any]:
        """No token was picked within the timeout. Returns the logged row."""
        self._check_move()
        return self._record(self.exercise.time_out(), self.setup.timeout, 0.0)

    # --- rebuilding from the journal ------------------------------------------------------

    @classmethod
    def replay(cls, setup: Setup, log: pd.DataFrame, policy: Policy | None = None) -> LiveSession:
        """Rebuild a session from its journal: each logged move is played again through the
        rules, and must come out as logged (level, outcome, token, attempt).

        Raises:
          ValueError: the log breaks the schema or does not follow from the board and rules.
        """
        journal = session_log(
            log,
            n_levels=setup.n_levels,
            max_attempts=setup.max_attempts,
            timeout=setup.timeout,
            source="session journal",
            allow_empty=True,  # a session stopped before its first move
        )
        log = journal.table
        if len(log) and (journal.moment is not None) != setup.timing:
            raise ValueError(
                "session journal: a timed session logs the wait of every move, another none; "
                f"the session is {'' if setup.timing else 'not '}timed, the journal "
                f"{'has no' if journal.moment is None else 'has a'} wait column"
            )
        moments = np.zeros(len(log), dtype=np.int64) if journal.moment is None else journal.moment
        session = cls(setup, policy)
        for row, moment in zip(log.itertuples(index=False), moments, strict=True):
            where = f"session journal row {row.step}"
            if row.session != setup.session:
                raise ValueError(f"{where}: session {row.session}, expected {setup.session}")
            if setup.timing and row.wait != wait_seconds(moment, setup.timeout):
                raise ValueError(f"{where}: wait {row.wait!r} s is not one of the moments")
            level = int(str(row.assistance).removeprefix("lev_"))
            if setup.kind == ROBOT:
                planned = session.assistance if session.planned is None else session.planned[0]
                if planned.level != level:
                    raise ValueError(
                        f"{where}: the policy gives lev_{planned.level} here, the journal says "
                        f"{row.assistance}"
                    )
            if session.phase is Phase.CHOOSE_LEVEL:
                if setup.kind == THERAPIST:
                    session.give(level, MOMENTS[moment])
                else:
                    session.offer(MOMENTS[moment])
            outcome = PatientAction[str(row.outcome).upper()]
            if outcome is PatientAction.TIMEOUT:
                record = session.time_out()
            else:
                number = session._stand_in(outcome.outcome)
                record = session.move(number, float(row.reaction_time), float(row.elapsed_time))
            if record["outcome"] != row.outcome:
                raise ValueError(f"{where}: replays as {record['outcome']}, logged {row.outcome}")
        # The moves are the journal's: keep its times exactly; the tokens moved are not logged.
        session.rows = log.to_dict("records")
        session.numbers = [None] * len(session.rows)
        session.last = None
        return session

    # --- internals ---------------------------------------------------------------------------

    def _check_move(self) -> None:
        if self.phase is not Phase.AWAIT_MOVE:
            what = "the exercise is over" if self.done else "the therapist has not chosen a level"
            if self.planned is not None:
                what = "the therapist has not started the move (the robot's level at its wait)"
            raise ValueError(f"no move can be played now: {what}")

    def _record(self, move, reaction_time: float, elapsed_time: float) -> dict[str, Any]:
        row = {
            "session": self.setup.session,
            "step": self.step,
            "token": move.token,
            "exercise_state": move.exercise_state.state_name,
            "attempt": move.attempt,
            "assistance": level_names(self.setup.n_levels)[self.assistance.level],
            "outcome": move.action.state_name,
            "reaction_time": reaction_time,
            "elapsed_time": elapsed_time,
        }
        wait = wait_seconds(self.moment, self.setup.timeout)
        if self.setup.timing:
            row["wait"] = wait
        self.rows.append(row)
        self.numbers.append(move.number)
        self.previous = move.action.outcome
        self.last = {
            "step": row["step"],
            "number": move.number,
            "outcome": row["outcome"],
            "correct": move.action.outcome is Outcome.CORRECT,
            "therapist_placed": move.therapist_placed,
            # A patient who picked the token before the moment moved unassisted (A3).
            "offered": reaction_time >= wait,
            "feedback": feedback(move, self.exercise.done),
        }
        self._next_move()
        return row

    def _next_move(self) -> None:
        self.assistance = self.moment = self.planned = None
        if self.policy is not None and not self.done:
            rng = move_rng(self.setup.seed, self.setup.session, self.step, 3)
            action = policy_level(self.policy, self.state, rng)
            level, moment = (int(x) for x in split_action(action, self.setup.n_levels))
            if self.setup.timing:  # the therapist starts the move (offer)
                self.planned = (self._assist(level), moment)
            else:
                self.assistance, self.moment = self._assist(level), 0

    def _moment(self, wait: Any) -> int:
        """The index of the moment named ``wait``, checked."""
        if not self.setup.timing:
            if wait == "now" and isinstance(wait, str):
                return 0
            raise ValueError(
                f"wait must be 'now': this run offers every level at once (no timing), got {wait!r}"
            )
        if not isinstance(wait, str) or wait not in MOMENTS:
            raise ValueError(f"wait must be one of {self._moments_text()}, got {wait!r}")
        return MOMENTS.index(wait)

    def _moments_text(self) -> str:
        """``'now' (0 s), 'after_fast' (5 s), 'after_medium' (10 s)`` for this timeout."""
        return ", ".join(
            f"{name!r} ({wait_seconds(m, self.setup.timeout):g} s)"
            for m, name in enumerate(MOMENTS)
        )

    def wait_view(self, moment: int) -> dict[str, Any]:
        """A moment as the pages show it: its name, index and seconds."""
        seconds = wait_seconds(moment, self.setup.timeout)
        return {"moment": MOMENTS[moment], "index": moment, "seconds": seconds}

    def _assist(self, level: int) -> Assistance:
        ex = self.exercise
        rng = move_rng(self.setup.seed, self.setup.session, self.step, 4)
        return assist(level, self.setup.board, ex.tokens_placed, ex.attempt, rng)

    def _stand_in(self, outcome: Outcome) -> int:
        """A token whose move has ``outcome``: the next one, or any token not yet placed."""
        if outcome is Outcome.CORRECT:
            return self.exercise.next_number
        board, placed = self.setup.board, self.exercise.tokens_placed
        wrong = set(board.tokens.ravel().tolist()) - set(board.solution[:placed].tolist())
        wrong.discard(self.exercise.next_number)
        return min(wrong)

    # --- views ---------------------------------------------------------------------------

    def board_view(self) -> dict[str, Any]:
        """The board as the patient sees it now: the (4, 5) grid (0 = empty cell), the next
        free cell of the solution row, the rule, and the move's assistance."""
        ex = self.exercise
        return {
            "grid": self.setup.board.grid(ex.tokens_placed).tolist(),
            "rule": self.setup.board.rule,
            "tokens_placed": ex.tokens_placed,
            "slot": None if self.done else [0, ex.tokens_placed],
            "tokens_to_place": TASK_LENGTH,
        }

    def to_dict(self) -> dict[str, Any]:
        """Everything the pages show about the session."""
        ex = self.exercise
        return {
            "kind": self.setup.kind,
            "session": self.setup.session,
            "step": self.step,
            "phase": self.phase.value,
            "attempt": None if self.done else ex.attempt,
            "max_attempts": self.setup.max_attempts,
            "timeout": self.setup.timeout,
            "state": self.state,
            "assistance": None if self.assistance is None else self.assistance.to_dict(),
            "timing": self.setup.timing,
            "moments": [self.wait_view(m) for m in range(N_MOMENTS)] if self.setup.timing else [],
            "wait": None if self.moment is None else self.wait_view(self.moment),
            "planned": None
            if self.planned is None
            else {"assistance": self.planned[0].to_dict(), "wait": self.wait_view(self.planned[1])},
            # What the patient hears until a later offer: the turn (lev_0, A3).
            "prompt": self._assist(0).to_dict() if self.moment else None,
            "board": self.board_view(),
            "last": self.last,
            "moves": [row | {"number": n} for row, n in zip(self.rows, self.numbers, strict=True)],
        }
