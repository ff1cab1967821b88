"""Exercise adaptation: the therapist's session-level decision on difficulty (issue 28).

In the observational study (Sect. 4.2) the therapist "started administering the exercise that
was deemed to best fit the cognitive capabilities of the patient, subsequently decreasing or
increasing the difficulty depending on their performance"; the robot study fixed the exercise,
and Sect. 10 names the consequence: once the assistance is saturated the tracker has nothing
left to move. This module is the missing decision, between sessions:

1. it is triggered only when the tracker saturates (:mod:`caresser_gym.sim.saturation`): too
   easy at lev_0, or too hard at the most assistive level;
2. the candidates are the current exercise and its neighbours in the saturated direction:
   one rule step up or down the paper's order of difficulty and / or one digit more or fewer
   (A1: the therapist moved difficulty by steps, Sect. 4.2; ``max_step`` and ``max_digits``
   widen it);
3. each candidate's performance is predicted exactly: the expected attempts of the policy the
   robot will play next, on the patient model moved to that exercise by the difficulty
   response (:mod:`caresser_gym.patients.difficulty`, assumption D1), computed on the tabular
   MDP (:func:`caresser_gym.learning.evaluation.expected_attempts`);
4. the proposal is the candidate whose prediction is nearest the target m_s (the challenge
   point, RQ1c: keep performance constant); ties go to the smaller change of difficulty, then
   to the current exercise.

:func:`propose_exercise` is a pure function; its :class:`ExerciseProposal` carries the
saturation, the target and every candidate's prediction, so that the therapist can see why.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from caresser_gym._checks import check_int, check_number
from caresser_gym.bn.learning import update_bn_model
from caresser_gym.bn.models import PatientModel
from caresser_gym.learning.evaluation import expected_attempts
from caresser_gym.patients.difficulty import (
    EXERCISES,
    DifficultyResponse,
    ExerciseChoice,
    all_exercises,
    exercise_choice,
    outcome_table_on,
    patient_on,
)
from caresser_gym.records.logs import SessionLog
from caresser_gym.sim.saturation import (
    DEFAULT_MIN_SHARE,
    Saturation,
    SaturationReport,
    tracker_saturation,
)
from caresser_gym.task.exercise import DIGIT_POOLS
from caresser_gym.task.mdp import ExerciseMDP


class Candidate(NamedTuple):
    """One exercise the decision weighed.

    Attributes:
        exercise: the rule and digits.
        shift: D1's logits of a correct move on it, relative to the current exercise.
        predicted_attempts: the next policy's exact expected attempts there.
        gap: ``|predicted_attempts - target|``.
    """

    exercise: ExerciseChoice
    shift: float
    predicted_attempts: float
    gap: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "rule": self.exercise.rule,
            "digits": self.exercise.digits,
            "shift": self.shift,
            "predicted_attempts": self.predicted_attempts,
            "gap": self.gap,
        }


class ExerciseProposal(NamedTuple):
    """The decision for the next session, and why.

    Attributes:
        current: the exercise the last session played.
        proposed: the exercise proposed for the next one (``current`` when not saturated).
        saturation: the tracker's saturation that triggered (or did not trigger) it.
        target: m_s, the attempts the decision aims at.
        candidates: every exercise weighed, the current one first.
        reason: the decision in words.
    """

    current: ExerciseChoice
    proposed: ExerciseChoice
    saturation: SaturationReport
    target: float
    candidates: tuple[Candidate, ...]
    reason: str

    @property
    def changed(self) -> bool:
        return self.proposed != self.current

    def to_dict(self) -> dict[str, Any]:
        return {
            "current": self.current._asdict(),
            "proposed": self.proposed._asdict(),
            "changed": self.changed,
            "saturation": self.saturation.to_dict(),
            "target": self.target,
            "candidates": [c.to_dict() for c in self.candidates],
            "reason": self.reason,
        }


def candidate_exercises(
    current: ExerciseChoice, state: Saturation, *, max_step: int = 1, max_digits: int = 1
) -> tuple[ExerciseChoice, ...]:
    """The current exercise and its neighbours in the direction of ``state`` (A1).

    Too easy: the exercises at most ``max_step`` rule steps up and ``max_digits`` digits more,
    harder than the current one (a step or a digit up, neither down); too hard: the same
    downwards. Not saturated: the current exercise alone.

    Returns:
        The candidates, the current exercise first, then by rule step and digits.
    """
    check_int("max_step", max_step, minimum=0, maximum=len(EXERCISES) - 1)
    check_int("max_digits", max_digits, minimum=0, maximum=len(DIGIT_POOLS) - 1)
    if state is Saturation.NONE:
        return (current,)
    sign = 1 if state is Saturation.TOO_EASY else -1
    others = []
    for choice in all_exercises():
        steps = sign * (choice.step - current.step)
        digits = sign * (choice.digits - current.digits)
        if 0 <= steps <= max_step and 0 <= digits <= max_digits and choice != current:
            others.append(choice)
    return (current, *others)


def predicted_attempts(
    model: PatientModel,
    policy: Any,
    played: ExerciseChoice,
    current: ExerciseChoice,
    response: DifficultyResponse,
) -> float:
    """The exact expected attempts of ``policy`` on ``played``, for a patient whose network
    ``model`` describes them on ``current`` (D1 moves it).

    Args:
        model: the patient network, on the current exercise.
        policy: (S, L) action probabilities or a :class:`~caresser_gym.learning.policy.Policy`.
        played, current: the candidate and the current exercise.
        response: the difficulty response D1.
    """
    table = outcome_table_on(model, played, current, response)
    n_actions = np.shape(getattr(policy, "probabilities", policy))[-1]
    timed = n_actions != model.n_levels  # a timed policy has 3 L actions (task.timing)
    return expected_attempts(ExerciseMDP.from_outcome_table(table, timing=timed), policy)


def propose_exercise(
    model: PatientModel,
    policy: Any,
    current: ExerciseChoice,
    saturation: SaturationReport,
    *,
    target: float,
    response: DifficultyResponse | None = None,
    max_step: int = 1,
    max_digits: int = 1,
) -> ExerciseProposal:
    """The exercise for the next session (the module docstring's steps 1-4).

    Args:
        model: the patient network after the last session, on ``current``.
        policy: the policy the robot plays next, (S, L) or a Policy.
        current: the exercise of the last session.
        saturation: the tracker's saturation after it (:func:`~caresser_gym.sim.saturation.
            tracker_saturation`).
        target: m_s, in attempts.
        response: the difficulty response the predictions assume (D1; default
            ``DifficultyResponse()``).
        max_step, max_digits: how far a proposal may move (A1).

    Returns:
        The :class:`ExerciseProposal`.
    """
    response = DifficultyResponse() if response is None else response
    if not isinstance(current, ExerciseChoice):
        raise TypeError(f"current must be an ExerciseChoice, got {type(current).__name__}")
    check_number("target", target, unit="attempts")
    candidates = []
    for choice in candidate_exercises(
        current, saturation.state, max_step=max_step, max_digits=max_digits
    ):
        predicted = predicted_attempts(model, policy, choice, current, response)
        shift = response.shift(choice, current)
        candidates.append(Candidate(choice, shift, predicted, abs(predicted - target)))
    # Nearest the target; then the smaller change; the current exercise is first among equals.
    best = min(candidates, key=lambda c: (round(c.gap, 9), abs(c.shift)))
    reason = _reason(current, best, candidates, saturation, target)
    return ExerciseProposal(
        current, best.exercise, saturation, float(target), tuple(candidates), reason
    )


def _reason(
    current: ExerciseChoice,
    best: Candidate,
    candidates: list[Candidate],
    saturation: SaturationReport,
    target: float,
) -> str:
    here = candidates[0]
    if not saturation.saturated:
        return f"keep {current.label}: {saturation.message}"
    if len(candidates) == 1:
        way = "harder" if saturation.state is Saturation.TOO_EASY else "easier"
        return f"keep {current.label}: {saturation.message}; there is no {way} exercise"
    if best.exercise == current:
        return (
            f"keep {current.label}: {saturation.message}; it is predicted at "
            f"{here.predicted_attempts:.2f} attempts, the nearest of {len(candidates)} "
            f"candidates to the target {target:g}"
        )
    return (
        f"move to {best.exercise.label}: {saturation.message}; predicted "
        f"{best.predicted_attempts:.2f} attempts against the target {target:g} "
        f"({current.label}: {here.predicted_attempts:.2f})"
    )


# --- the loop's side -----------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class AdaptationConfig:
    """Settings of exercise adaptation in the loop (``CaresserConfig.adaptation``).

    Attributes:
        response: D1, the difficulty response the planner assumes (and the virtual patient
            follows in simulation: the planner knows the world's law, not the patient).
        min_share, patience: the saturation rule S1 (:func:`~caresser_gym.sim.saturation.
            tracker_saturation`).
        max_step, max_digits: how far one decision may move the exercise (A1).
    """

    response: DifficultyResponse = dataclasses.field(default_factory=DifficultyResponse)
    min_share: float = DEFAULT_MIN_SHARE
    patience: int = 1
    max_step: int = 1
    max_digits: int = 1

    def __post_init__(self) -> None:
        if not isinstance(self.response, DifficultyResponse):
            raise TypeError(
                f"response must be a DifficultyResponse, got {type(self.response).__name__}"
            )
        check_number("min_share", self.min_share, low=0, high=1, low_open=True)
        check_int("patience", self.patience)
        check_int("max_step", self.max_step, minimum=0, maximum=len(EXERCISES) - 1)
        check_int("max_digits", self.max_digits, minimum=0, maximum=len(DIGIT_POOLS) - 1)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AdaptationConfig:
        data = dict(data)
        response = DifficultyResponse(**data.pop("response", {}))
        return cls(response=response, **data)


def log_exercise(log: SessionLog, own: ExerciseChoice) -> ExerciseChoice:
    """The exercise a session log played: its ``exercise`` / ``digits`` columns, or ``own``
    (the patient's exercise) for a log without them."""
    played = log.exercise
    return own if played is None else exercise_choice(*played)


def blend_on_exercise(
    model: PatientModel,
    log: SessionLog,
    played: ExerciseChoice,
    own: ExerciseChoice,
    response: DifficultyResponse,
    alpha: float,
    prior_weight: float,
) -> PatientModel:
    """Alg. 1 with a session played on another exercise: the network (on ``own``) is moved to
    ``played`` by D1, blended with the log there, and moved back, so the loop's networks always
    describe the patient on their own exercise and every log teaches them in its own terms."""
    on_played = patient_on(model, played, own, response)
    updated = update_bn_model(on_played, log, alpha, prior_weight)
    return patient_on(updated, own, played, response)


def propose_after(
    model: PatientModel,
    policy: Any,
    logs: Sequence[SessionLog],
    own: ExerciseChoice,
    *,
    target: float,
    threshold: float,
    config: AdaptationConfig,
) -> ExerciseProposal:
    """The proposal after the latest of the robot sessions ``logs``: the tracker's saturation
    over the sessions played on the latest exercise (a change of exercise starts its history
    again), then :func:`propose_exercise` with the network moved to that exercise.

    Args:
        model: the patient network after the latest session, on ``own``.
        policy: the policy the robot plays next.
        logs: the robot sessions so far, in order (>= 1).
        own: the patient's own exercise (the questionnaire's).
        target, threshold: m_s and thr.
        config: the adaptation settings.
    """
    if not logs:
        raise ValueError("propose_after needs at least one robot session log")
    played = [log_exercise(log, own) for log in logs]
    current = played[-1]
    start = len(played)
    while start > 0 and played[start - 1] == current:
        start -= 1
    tail = logs[start:]
    saturation = tracker_saturation(
        [log.n_moves for log in tail],
        [np.asarray(log.received) for log in tail],
        target=target,
        threshold=threshold,
        n_levels=model.n_levels,
        min_share=config.min_share,
        patience=config.patience,
    )
    return propose_exercise(
        patient_on(model, current, own, config.response),
        policy,
        current,
        saturation,
        target=target,
        response=config.response,
        max_step=config.max_step,
        max_digits=config.max_digits,
    )


__all__ = [
    "AdaptationConfig",
    "Candidate",
    "ExerciseProposal",
    "blend_on_exercise",
    "candidate_exercises",
    "log_exercise",
    "predicted_attempts",
    "propose_after",
    "propose_exercise",
]
