"""Tests of the difficulty response D1 (caresser_gym.patients.difficulty)."""

import numpy as np
import pytest
from references import random_networks

from caresser_gym.bn.inference import patient_outcome_table
from caresser_gym.patients.difficulty import (
    EXERCISES,
    DifficultyResponse,
    ExerciseChoice,
    all_exercises,
    exercise_choice,
    outcome_table_on,
    parse_exercise,
    patient_on,
    person_playing,
)
from caresser_gym.patients.world import WorldConfig, make_cohort
from caresser_gym.task.exercise import SORTING_RULES

CORRECT_ROWS = slice(0, 3)  # correct_fast, correct_medium, correct_slow (Table 2's order)


def logit(p):
    return np.log(p) - np.log1p(-p)


def test_the_eight_exercises_are_the_papers_in_its_order_of_difficulty():
    # the order test_exercise.py checks against the paper's text (Sect. 3)
    assert EXERCISES == tuple(SORTING_RULES)
    assert (EXERCISES[0], EXERCISES[-1]) == ("sort_ascending", "sort_sum_descending")
    assert len(all_exercises()) == 24
    assert all_exercises()[0] == ("sort_ascending", 2)
    assert all_exercises()[-1] == ("sort_sum_descending", 4)


def test_the_shift_is_the_documented_sum_of_steps_and_digits():
    response = DifficultyResponse(per_step=0.25, per_digit=0.5)
    hardest, easiest = (
        exercise_choice("sort_sum_descending", 4),
        exercise_choice("sort_ascending", 2),
    )
    assert response.shift(hardest, easiest) == pytest.approx(-(0.25 * 7 + 0.5 * 2))
    assert response.shift(easiest, hardest) == pytest.approx(0.25 * 7 + 0.5 * 2)
    assert response.shift(hardest, hardest) == 0.0
    assert DifficultyResponse(enabled=False).shift(hardest, easiest) == 0.0


def test_patient_on_moves_every_levels_log_odds_of_a_correct_move_by_the_shift():
    model, _ = random_networks(3)
    played, own = exercise_choice("sort_sum_ascending", 3), exercise_choice("sort_descending", 3)
    response = DifficultyResponse(per_step=0.4, per_digit=0.5)
    moved = patient_on(model, played, own, response)
    before = model.pa_given_tab[CORRECT_ROWS].sum(axis=0)
    after = moved.pa_given_tab[CORRECT_ROWS].sum(axis=0)
    np.testing.assert_allclose(logit(after) - logit(before), -0.4 * 5, atol=1e-8)
    # within the correct bins (and within the failures) the proportions are kept
    np.testing.assert_allclose(
        moved.pa_given_tab[CORRECT_ROWS] / after, model.pa_given_tab[CORRECT_ROWS] / before
    )
    np.testing.assert_array_equal(moved.att_given_pa, model.att_given_pa)


def test_moving_there_and_back_gives_the_network_again():
    model, _ = random_networks(4)
    a, b = exercise_choice("sort_ascending", 2), exercise_choice("sort_sum_descending", 4)
    response = DifficultyResponse()
    back = patient_on(patient_on(model, b, a, response), a, b, response)
    np.testing.assert_allclose(back.pa_given_tab, model.pa_given_tab, atol=1e-9)


def test_a_disabled_response_leaves_the_table_as_it_is():
    model, _ = random_networks(5)
    a, b = exercise_choice("sort_ascending", 2), exercise_choice("sort_sum_descending", 4)
    table = outcome_table_on(model, b, a, DifficultyResponse(enabled=False))
    np.testing.assert_array_equal(table, patient_outcome_table(model))


def test_the_virtual_person_plays_the_model_the_planner_predicts_with():
    person = make_cohort(WorldConfig.paper(), 0, 1, 1)[1]
    own = exercise_choice(person.patient.rule, person.patient.digits)
    harder = exercise_choice("sort_descending_even", 4)
    response = DifficultyResponse()
    playing = person_playing(person, harder, response)
    for phase, session in (("robot", 1), ("robot", 4), ("therapist", 2)):
        planner = outcome_table_on(person.truth(phase, session), harder, own, response)
        np.testing.assert_allclose(playing.outcome_table(phase, session), planner, atol=1e-9)
    assert (playing.patient.rule, playing.patient.digits) == tuple(harder)


def test_person_playing_refuses_a_person_of_another_world():
    with pytest.raises(TypeError, match=r"patients\.world\.Person"):
        person_playing(object(), exercise_choice("sort_ascending", 2), DifficultyResponse())


@pytest.mark.parametrize(
    ("rule", "digits", "match"),
    [
        ("sort_sideways", 3, "unknown exercise .* 'sort_sideways'"),
        ("sort_ascending", 5, "digits must be one of \\[2, 3, 4\\], got 5"),
        ("sort_ascending", True, "digits must be one of"),
    ],
)
def test_a_bad_exercise_is_named(rule, digits, match):
    with pytest.raises(ValueError, match=match):
        exercise_choice(rule, digits)


def test_parse_exercise_reads_the_label_and_names_bad_text():
    assert parse_exercise("sort_descending_odd/3") == ExerciseChoice("sort_descending_odd", 3)
    assert parse_exercise(ExerciseChoice("sort_ascending", 2).label) == ("sort_ascending", 2)
    with pytest.raises(ValueError, match="RULE/DIGITS"):
        parse_exercise("sort_ascending")
    with pytest.raises(ValueError, match="digits must be one of"):
        parse_exercise("sort_ascending/9")


def test_a_negative_response_is_refused():
    with pytest.raises(ValueError, match="per_step"):
        DifficultyResponse(per_step=-1.0)
    with pytest.raises(TypeError, match="enabled"):
        DifficultyResponse(enabled=1)
