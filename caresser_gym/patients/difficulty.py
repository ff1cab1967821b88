"""How a patient responds to the exercise's difficulty (issue 28; an assumption, labelled).

The paper orders its eight exercises by difficulty (Sect. 3: ``sort_ascending`` the easiest,
``sort_sum_descending`` the hardest) and plays each with numbers of 2, 3 or 4 digits (Sect.
4.2: the moderate-dementia group played 2, the mild-dementia group 3, the MCI group 4). It
measures no patient on more than one of them, so how performance changes with the exercise is
not known. This module states one answer, switchable, and uses it on both sides of the
virtual world:

**Assumption D1 (the difficulty shift).** A patient network describes the patient on one
exercise, its *reference* (the one the questionnaire and the sessions were about). On another
exercise the log-odds of a correct move after every assistance level move by::

    shift = -(per_step * (step(played) - step(reference))
              + per_digit * (digits(played) - digits(reference)))      logits

``step`` is the exercise's position 0..7 in the paper's order. Nothing else changes (the
reaction-time proportions, P(ATT | PA), P(ES | PA)): the shift is
:func:`caresser_gym.patients.virtual.shift_correct_logit`'s, the one the world's drift and
novelty use. Defaults: 0.25 logits per exercise step (the whole order spans 1.75 logits) and
0.5 logits per digit (2 to 4 digits: 1 logit); ``DifficultyResponse(enabled=False)`` makes
every exercise as hard as the reference (the paper's fixed-difficulty world).

Since the shift is additive in the logit, a model moved from exercise a to b and then to c is
the model moved from a to c: the planner (:mod:`caresser_gym.loop.adaptation`) and the virtual
patient (:mod:`caresser_gym.patients.world`) apply the same function to their own networks, and
agree exactly whenever their networks agree.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from caresser_gym._checks import check_number
from caresser_gym.bn.inference import patient_outcome_table
from caresser_gym.bn.models import PatientModel
from caresser_gym.patients.virtual import VirtualPatient, shift_correct_logit
from caresser_gym.patients.world import Person
from caresser_gym.task.exercise import DIGIT_POOLS, SORTING_RULES, get_rule, validate_digits

EXERCISES: tuple[str, ...] = tuple(SORTING_RULES)
"""The eight exercises in the paper's order of difficulty (Sect. 3), easiest first."""


class ExerciseChoice(NamedTuple):
    """An exercise as a session plays it: the sorting rule and the numbers' digits.

    Build it with :func:`exercise_choice`, which checks both fields.
    """

    rule: str
    digits: int

    @property
    def step(self) -> int:
        """The rule's position 0..7 in the paper's order of difficulty."""
        return EXERCISES.index(self.rule)

    @property
    def label(self) -> str:
        """``'sort_descending_odd/3'``: how tables and messages name it."""
        return f"{self.rule}/{self.digits}"


def exercise_choice(rule: str, digits: int) -> ExerciseChoice:
    """A checked :class:`ExerciseChoice`.

    Raises:
        ValueError: an unknown rule or digits other than 2, 3, 4 (the field and value named).
    """
    get_rule(rule)
    return ExerciseChoice(str(rule), validate_digits(digits))


def parse_exercise(text: str) -> ExerciseChoice:
    """``'RULE/DIGITS'`` (as :attr:`ExerciseChoice.label` writes it) to a checked choice.

    Raises:
        ValueError: text without one ``/``, digits that are not an integer, or a bad field.
    """
    rule, slash, digits = str(text).partition("/")
    if not slash or not digits.strip().isdigit():
        raise ValueError(f"exercise must be RULE/DIGITS (e.g. sort_descending_odd/3), got {text!r}")
    return exercise_choice(rule.strip(), int(digits))


def all_exercises() -> tuple[ExerciseChoice, ...]:
    """The 24 exercises (8 rules x 3 digit pools), easiest rule first, then by digits."""
    return tuple(ExerciseChoice(r, d) for r in EXERCISES for d in sorted(DIGIT_POOLS))


@dataclasses.dataclass(frozen=True)
class DifficultyResponse:
    """Assumption D1 (module docstring): how much harder each exercise step and digit is.

    Attributes:
        per_step: logits of a correct move lost per step up the paper's order (>= 0).
        per_digit: logits lost per extra digit (>= 0).
        enabled: False: every exercise is as hard as the reference (no shift).
    """

    per_step: float = 0.25
    per_digit: float = 0.5
    enabled: bool = True

    def __post_init__(self) -> None:
        check_number("per_step", self.per_step, low=0, unit="logits")
        check_number("per_digit", self.per_digit, low=0, unit="logits")
        if not isinstance(self.enabled, bool):
            raise TypeError(f"enabled must be a bool, got {type(self.enabled).__name__}")

    def shift(self, played: ExerciseChoice, reference: ExerciseChoice) -> float:
        """Logits added to the log-odds of a correct move on ``played`` by a patient whose
        network describes them on ``reference`` (D1; 0 when disabled)."""
        if not self.enabled:
            return 0.0
        steps = played.step - reference.step
        digits = played.digits - reference.digits
        return -(self.per_step * steps + self.per_digit * digits)

    def to_dict(self) -> dict[str, float | bool]:
        return dataclasses.asdict(self)


def patient_on(
    model: PatientModel,
    played: ExerciseChoice,
    reference: ExerciseChoice,
    response: DifficultyResponse,
) -> PatientModel:
    """The patient network on ``played``, from the one on ``reference`` (D1)."""
    return shift_correct_logit(model, response.shift(played, reference))


def outcome_table_on(
    model: PatientModel,
    played: ExerciseChoice,
    reference: ExerciseChoice,
    response: DifficultyResponse,
) -> np.ndarray:
    """(L, 3, K, 7) ``P(PA | TAB, ES, ATT)`` of :func:`patient_on`: the exact tabular model
    the planner predicts with and the virtual patient plays."""
    return patient_outcome_table(patient_on(model, played, reference, response))


def own_exercise(patient: VirtualPatient) -> ExerciseChoice:
    """The exercise a virtual patient's network describes them on (their group's, Sect. 4.2)."""
    return exercise_choice(patient.rule, patient.digits)


def patient_playing(
    patient: VirtualPatient, exercise: ExerciseChoice, response: DifficultyResponse
) -> VirtualPatient:
    """The virtual patient as they play ``exercise``: their true network moved by D1 from
    their own exercise (drift and every later shift add to it), their rule and digits those of
    ``exercise``."""
    model = patient_on(patient.model, exercise, own_exercise(patient), response)
    return dataclasses.replace(patient, model=model, rule=exercise.rule, digits=exercise.digits)


def person_playing(
    person: Person, exercise: ExerciseChoice, response: DifficultyResponse
) -> Person:
    """A study's person (:class:`~caresser_gym.patients.world.Person`) as they play
    ``exercise``: the patient of :func:`patient_playing`; the therapist's preference and
    ratings then judge the patient on that exercise (his challenge point follows the patient's
    current state, whatever makes it).

    Raises:
        TypeError: a person of a world defined outside the package (its difficulty response
            is its author's to define).
    """
    if not isinstance(person, Person):
        raise TypeError(
            "exercise adaptation needs the package's virtual people (patients.world.Person), "
            f"got {type(person).__name__}"
        )
    return dataclasses.replace(person, patient=patient_playing(person.patient, exercise, response))


__all__ = [
    "EXERCISES",
    "DifficultyResponse",
    "ExerciseChoice",
    "all_exercises",
    "exercise_choice",
    "outcome_table_on",
    "own_exercise",
    "parse_exercise",
    "patient_on",
    "patient_playing",
    "person_playing",
]
