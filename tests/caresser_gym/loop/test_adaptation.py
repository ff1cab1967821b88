"""Tests of exercise adaptation (caresser_gym.loop.adaptation): the predicted performance
against a slow recursion and a Monte Carlo estimate, the decision against a brute-force
reference, and the loop's side."""

import dataclasses
import functools

import numpy as np
import pytest
from budgets import SMALL
from references import CORRECT, ES_OF_TOKENS, OUTCOME_OF_PA, random_networks, state_index

from caresser_gym.bn.inference import patient_outcome_table
from caresser_gym.bn.learning import update_bn_model
from caresser_gym.loop.adaptation import (
    AdaptationConfig,
    blend_on_exercise,
    candidate_exercises,
    predicted_attempts,
    propose_exercise,
)
from caresser_gym.loop.caresser import Caresser, CaresserConfig
from caresser_gym.patients.difficulty import (
    DifficultyResponse,
    all_exercises,
    exercise_choice,
    outcome_table_on,
    patient_on,
)
from caresser_gym.patients.profile import default_patient_dir
from caresser_gym.records.logs import session_log, with_exercise
from caresser_gym.sim.goal import Tracker, rollout
from caresser_gym.sim.saturation import Saturation, SaturationReport
from caresser_gym.task.mdp import StateLayout, outcome_probabilities

pytestmark = pytest.mark.usefixtures("float64")  # exact predictions compared to 1e-9

K = 4


def slow_expected_attempts(table, policy):
    """Expected moves of one exercise by plain recursion over (tokens, attempt, previous)."""
    n_levels = table.shape[0]

    @functools.cache
    def moves_left(tokens, attempt, previous):
        if tokens == 5:
            return 0.0
        s = state_index(tokens, attempt, previous, K)
        total = 1.0
        for level in range(n_levels):
            for pa in range(7):
                p = policy[s, level] * table[level, ES_OF_TOKENS[tokens], attempt - 1, pa]
                outcome = OUTCOME_OF_PA[pa]
                if outcome == CORRECT or attempt == K:
                    nxt = (tokens + 1, 1, outcome)
                else:
                    nxt = (tokens, attempt + 1, outcome)
                total += p * moves_left(*nxt)
        return total

    return moves_left(0, 1, CORRECT)


def random_policy(seed, n_levels=7):
    rng = np.random.default_rng(seed)
    return rng.dirichlet(np.ones(n_levels), size=StateLayout(K).n_states)


def saturation(state, mode):
    return SaturationReport(state, mode, 6.0, 10.0, 1.0, 1.0, 1, f"{state.value} (test)")


TOO_EASY = saturation(Saturation.TOO_EASY, Tracker.CHALLENGE)
TOO_HARD = saturation(Saturation.TOO_HARD, Tracker.HELP)
NOT_SATURATED = saturation(Saturation.NONE, Tracker.NEUTRAL)


def test_predicted_attempts_match_a_slow_recursion_on_every_exercise():
    model, _ = random_networks(1)
    policy = random_policy(2)
    own = exercise_choice("sort_descending_odd", 3)
    response = DifficultyResponse()
    for played in all_exercises()[::5]:
        table = outcome_table_on(model, played, own, response)
        expected = slow_expected_attempts(table, policy)
        got = predicted_attempts(model, policy, played, own, response)
        assert got == pytest.approx(expected, rel=1e-9)


def test_predicted_attempts_match_a_monte_carlo_estimate():
    model, _ = random_networks(7)
    policy = random_policy(8)
    own, harder = exercise_choice("sort_ascending", 2), exercise_choice("sort_sum_descending", 4)
    response = DifficultyResponse()
    table = outcome_table_on(model, harder, own, response)
    probs = outcome_probabilities(StateLayout(K), table)
    played = rollout(probs, policy, 20_000, np.random.default_rng(0)).attempts
    exact = predicted_attempts(model, policy, harder, own, response)
    assert abs(played.mean() - exact) < 4 * played.std() / np.sqrt(played.size)
    # and a harder exercise takes more attempts than the own one (D1 lowers every P(correct))
    assert exact > predicted_attempts(model, policy, own, own, response)


def reference_proposal(model, policy, current, state, target, response):
    """Brute force over all 24 exercises: the neighbours (one step, one digit) in the
    saturated direction and the current one; the nearest prediction, then the least change."""
    best = None
    for choice in all_exercises():
        d_step, d_digits = choice.step - current.step, choice.digits - current.digits
        if choice != current:
            if state is Saturation.NONE:
                continue
            sign = 1 if state is Saturation.TOO_EASY else -1
            if not (0 <= sign * d_step <= 1 and 0 <= sign * d_digits <= 1):
                continue
        predicted = slow_expected_attempts(
            patient_outcome_table(patient_on(model, choice, current, response)), policy
        )
        key = (round(abs(predicted - target), 9), abs(response.shift(choice, current)))
        if best is None or key < best[0]:
            best = (key, choice)
    return best[1]


@pytest.mark.parametrize("seed", range(6))
def test_the_proposal_matches_a_brute_force_reference(seed):
    rng = np.random.default_rng(seed)
    model, _ = random_networks(100 + seed)
    policy = random_policy(200 + seed)
    current = all_exercises()[int(rng.integers(24))]
    state = [Saturation.TOO_EASY, Saturation.TOO_HARD, Saturation.NONE][seed % 3]
    report = [TOO_EASY, TOO_HARD, NOT_SATURATED][seed % 3]
    response = DifficultyResponse()
    here = predicted_attempts(model, policy, current, current, response)
    target = here + float(rng.uniform(-3, 3))
    proposal = propose_exercise(model, policy, current, report, target=target, response=response)
    assert proposal.proposed == reference_proposal(model, policy, current, state, target, response)
    assert proposal.candidates[0].exercise == current
    assert proposal.target == target
    for candidate in proposal.candidates:
        assert candidate.gap == pytest.approx(abs(candidate.predicted_attempts - target))


def test_a_patient_too_good_for_their_exercise_is_moved_to_a_harder_one():
    model, _ = random_networks(11)
    policy = random_policy(12)
    current = exercise_choice("sort_descending_odd", 3)
    here = predicted_attempts(model, policy, current, current, DifficultyResponse())
    proposal = propose_exercise(model, policy, current, TOO_EASY, target=here + 2.0)
    assert proposal.changed
    assert proposal.proposed.step >= current.step and proposal.proposed.digits >= current.digits
    assert proposal.reason.startswith(f"move to {proposal.proposed.label}")
    record = proposal.to_dict()
    assert record["proposed"] == proposal.proposed._asdict() and record["changed"]
    assert len(record["candidates"]) == len(proposal.candidates) == 4


def test_the_hardest_exercise_has_no_harder_neighbour():
    model, _ = random_networks(13)
    hardest = exercise_choice("sort_sum_descending", 4)
    proposal = propose_exercise(model, random_policy(14), hardest, TOO_EASY, target=5.0)
    assert not proposal.changed and len(proposal.candidates) == 1
    assert "no harder exercise" in proposal.reason


def test_without_saturation_the_exercise_is_kept_whatever_the_prediction():
    model, _ = random_networks(15)
    current = exercise_choice("sort_ascending", 2)
    proposal = propose_exercise(model, random_policy(16), current, NOT_SATURATED, target=30.0)
    assert not proposal.changed and proposal.reason.startswith("keep sort_ascending/2")


def test_with_the_response_off_every_candidate_ties_and_the_least_change_wins():
    model, _ = random_networks(17)
    current = exercise_choice("sort_descending", 3)
    proposal = propose_exercise(
        model,
        random_policy(18),
        current,
        TOO_HARD,
        target=20.0,
        response=DifficultyResponse(enabled=False),
    )
    assert not proposal.changed  # all predictions equal: the current exercise stays


def test_candidates_go_only_the_saturated_way():
    current = exercise_choice("sort_ascending_even", 3)
    easier = candidate_exercises(current, Saturation.TOO_HARD)
    assert easier[0] == current
    assert {(c.rule, c.digits) for c in easier[1:]} == {
        ("sort_ascending_odd", 2),
        ("sort_ascending_odd", 3),
        ("sort_ascending_even", 2),
    }
    with pytest.raises(ValueError, match="max_step"):
        candidate_exercises(current, Saturation.TOO_EASY, max_step=8)


def test_propose_exercise_names_a_bad_current_exercise():
    model, _ = random_networks(19)
    with pytest.raises(TypeError, match="current must be an ExerciseChoice"):
        propose_exercise(model, random_policy(1), ("sort_ascending", 2), TOO_EASY, target=9.0)


# --- the loop's side --------------------------------------------------------------------------


def test_blend_on_another_exercise_is_alg_1_in_that_exercises_terms():
    model, _ = random_networks(21)
    caresser = Caresser.from_folder(default_patient_dir())
    log = caresser.therapist_logs[0]
    own, played = exercise_choice("sort_descending_odd", 3), exercise_choice("sort_ascending", 2)
    response = DifficultyResponse()
    got = blend_on_exercise(model, log, played, own, response, 0.6, 10.0)
    there = update_bn_model(patient_on(model, played, own, response), log, 0.6, 10.0)
    np.testing.assert_allclose(
        patient_on(got, played, own, response).pa_given_tab, there.pa_given_tab, atol=1e-9
    )
    same = blend_on_exercise(model, log, own, own, response, 0.6, 10.0)
    np.testing.assert_allclose(
        same.pa_given_tab, update_bn_model(model, log, 0.6, 10.0).pa_given_tab
    )


@pytest.mark.slow
def test_the_loop_proposes_an_exercise_after_every_robot_session_and_learns_on_the_played_one():
    config = dataclasses.replace(SMALL, adaptation=AdaptationConfig())
    caresser = Caresser.from_folder(default_patient_dir(), config)
    first = caresser.offline(np.random.default_rng(0))
    assert first.proposal is None
    own = caresser.own_exercise
    log = caresser.therapist_logs[0].table.assign(session=7)
    harder = exercise_choice("sort_sum_ascending", 3)
    result = caresser.update(
        with_exercise(log, harder.rule, harder.digits), np.random.default_rng(1)
    )
    assert result.proposal is not None and result.proposal.current == harder
    assert result.proposal.target == caresser.expected_score
    assert result.saturation is result.proposal.saturation and first.saturation is None
    # GOAL and the MDP used the network moved to the exercise just played
    moved = outcome_table_on(result.profile.patient, harder, own, config.adaptation.response)
    np.testing.assert_allclose(result.outcome_table, moved)
    # a log without the columns played the patient's own exercise
    plain = session_log(caresser.therapist_logs[1].table.assign(session=8))
    assert caresser.update(plain, np.random.default_rng(2)).proposal.current == own


def test_adaptation_needs_the_blend_update_and_round_trips_through_the_config():
    with pytest.raises(ValueError, match="adaptation needs update='blend'"):
        CaresserConfig(update="dirichlet", adaptation=AdaptationConfig())
    with pytest.raises(TypeError, match="adaptation must be an AdaptationConfig"):
        CaresserConfig(adaptation={"min_share": 0.5})
    config = CaresserConfig(
        adaptation=AdaptationConfig(response=DifficultyResponse(per_step=0.5), patience=2)
    )
    assert CaresserConfig.from_dict(config.to_dict()) == config
    assert "adaptation" not in CaresserConfig().to_dict()  # the files of earlier versions
    assert CaresserConfig.from_dict(CaresserConfig().to_dict()).adaptation is None
