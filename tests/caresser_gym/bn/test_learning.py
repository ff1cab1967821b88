"""Tests of caresser_gym.bn.learning: counting logs, Alg. 1 and the Dirichlet posterior.

The hand counts below come from ``HAND_LOG_ROWS`` in conftest.py (two sessions, 14 moves),
read row by row; the expected CPDs are written as the arithmetic a person would do.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from caresser_gym.bn.learning import (
    DEFAULT_ALPHA,
    DirichletBelief,
    blend,
    counts_from_log,
    fit_networks,
    from_counts,
    patient_counts,
    therapist_counts,
    update_bn_model,
)
from caresser_gym.bn.models import PatientModel, TherapistModel
from caresser_gym.bn.questionnaire import questionnaire_cpds
from caresser_gym.records.logs import session_log
from caresser_gym.task.exercise import ES_NAMES, PA_NAMES

PA = {name: k for k, name in enumerate(PA_NAMES)}
ES = {name: k for k, name in enumerate(ES_NAMES)}
LEV = {f"lev_{k}": k for k in range(7)}
ATT = {f"att_{k}": k - 1 for k in range(1, 5)}


def table(shape, entries: dict) -> np.ndarray:
    """An array of zeros with ``entries`` {index tuple: value} filled in."""
    out = np.zeros(shape)
    for index, value in entries.items():
        out[index] = value
    return out


# Hand counts of HAND_LOG_ROWS. P(PA | TAB), column by column (PA, TAB):
HAND_PA_GIVEN_TAB = {
    (PA["correct_fast"], 0): 3,  # rows s0/0, s1/4, s1/7
    (PA["wrong_fast"], 0): 1,  # s0/4
    (PA["wrong_medium"], 1): 1,  # s0/1
    (PA["wrong_slow"], 1): 1,  # s1/0
    (PA["wrong_fast"], 1): 1,  # s1/1
    (PA["timeout"], 2): 1,  # s0/2
    (PA["correct_medium"], 2): 2,  # s0/5, s1/6
    (PA["correct_slow"], 3): 1,  # s0/3
    (PA["timeout"], 4): 1,  # s1/2
    (PA["correct_fast"], 5): 1,  # s1/5
    (PA["wrong_medium"], 6): 1,  # s1/3
}
HAND_ATT_GIVEN_PA = {  # (ATT index, PA)
    (0, PA["correct_fast"]): 4,
    (0, PA["correct_medium"]): 1,
    (1, PA["correct_medium"]): 1,
    (2, PA["correct_slow"]): 1,
    (0, PA["wrong_fast"]): 1,
    (1, PA["wrong_fast"]): 1,
    (0, PA["wrong_medium"]): 1,
    (3, PA["wrong_medium"]): 1,
    (0, PA["wrong_slow"]): 1,
    (1, PA["timeout"]): 1,
    (2, PA["timeout"]): 1,
}
HAND_ES_GIVEN_PA = {  # (ES, PA)
    (ES["beginning"], PA["correct_fast"]): 2,
    (ES["middle"], PA["correct_fast"]): 1,
    (ES["end"], PA["correct_fast"]): 1,
    (ES["middle"], PA["correct_medium"]): 2,
    (ES["beginning"], PA["correct_slow"]): 1,
    (ES["beginning"], PA["wrong_fast"]): 1,
    (ES["middle"], PA["wrong_fast"]): 1,
    (ES["beginning"], PA["wrong_medium"]): 2,
    (ES["beginning"], PA["wrong_slow"]): 1,
    (ES["beginning"], PA["timeout"]): 2,
}
HAND_TAB_GIVEN_ES_ATT = {  # (TAB, ES, ATT)
    (0, 0, 0): 2,  # beginning, att_1: lev_0 twice (s0/0, s1/4), lev_1 twice (s0/1, s1/0)
    (1, 0, 0): 2,
    (1, 0, 1): 1,  # beginning, att_2: lev_1 (s1/1), lev_2 (s0/2)
    (2, 0, 1): 1,
    (3, 0, 2): 1,  # beginning, att_3: lev_3 (s0/3), lev_4 (s1/2)
    (4, 0, 2): 1,
    (6, 0, 3): 1,  # beginning, att_4: lev_6 (s1/3)
    (0, 1, 0): 1,  # middle, att_1: lev_0 (s0/4), lev_5 (s1/5), lev_2 (s1/6)
    (5, 1, 0): 1,
    (2, 1, 0): 1,
    (2, 1, 1): 1,  # middle, att_2: lev_2 (s0/5)
    (0, 2, 0): 1,  # end, att_1: lev_0 (s1/7)
}
HAND_TAB = [4, 3, 3, 1, 1, 1, 1]
HAND_ES = [9, 4, 1]
HAND_ATT = [8, 3, 2, 1]


# --- counting ------------------------------------------------------------------------------


def test_patient_counts_equal_the_hand_count(hand_log):
    counts = counts_from_log(hand_log, PatientModel, n_levels=7, max_attempts=4)
    assert set(counts) == {"tab", "pa_given_tab", "att_given_pa", "es_given_pa"}
    np.testing.assert_array_equal(counts["tab"], HAND_TAB)
    np.testing.assert_array_equal(counts["pa_given_tab"], table((7, 7), HAND_PA_GIVEN_TAB))
    np.testing.assert_array_equal(counts["att_given_pa"], table((4, 7), HAND_ATT_GIVEN_PA))
    np.testing.assert_array_equal(counts["es_given_pa"], table((3, 7), HAND_ES_GIVEN_PA))


def test_therapist_counts_equal_the_hand_count(hand_log):
    counts = counts_from_log(hand_log, TherapistModel, n_levels=7, max_attempts=4)
    np.testing.assert_array_equal(counts["es"], HAND_ES)
    np.testing.assert_array_equal(counts["att"], HAND_ATT)
    np.testing.assert_array_equal(
        counts["tab_given_es_att"], table((7, 3, 4), HAND_TAB_GIVEN_ES_ATT)
    )


def test_every_move_is_counted_once_in_every_cpd(hand_log):
    counts = counts_from_log(hand_log, PatientModel, n_levels=7, max_attempts=4)
    assert all(c.sum() == 14 for c in counts.values())


@pytest.mark.parametrize(("seed", "n_levels", "max_attempts"), [(0, 7, 4), (1, 5, 3), (2, 3, 1)])
def test_counts_of_simulated_logs_equal_a_row_by_row_count(
    simulate_log, seed, n_levels, max_attempts
):
    log = simulate_log(seed, n_sessions=8, n_levels=n_levels, max_attempts=max_attempts)
    rows = list(log.itertuples(index=False))
    tab = Counter(int(r.assistance[4:]) for r in rows)
    pa_tab = Counter((PA[r.outcome], int(r.assistance[4:])) for r in rows)
    att_pa = Counter((r.attempt - 1, PA[r.outcome]) for r in rows)
    es_pa = Counter((ES[r.exercise_state], PA[r.outcome]) for r in rows)
    tab_es_att = Counter((int(r.assistance[4:]), ES[r.exercise_state], r.attempt - 1) for r in rows)
    moves = session_log(log, n_levels=n_levels, max_attempts=max_attempts)
    patient = patient_counts(moves)
    therapist = therapist_counts(moves)
    np.testing.assert_array_equal(patient["tab"], [tab[k] for k in range(n_levels)])
    np.testing.assert_array_equal(patient["pa_given_tab"], table((7, n_levels), pa_tab))
    np.testing.assert_array_equal(patient["att_given_pa"], table((max_attempts, 7), att_pa))
    np.testing.assert_array_equal(patient["es_given_pa"], table((3, 7), es_pa))
    np.testing.assert_array_equal(
        therapist["tab_given_es_att"], table((n_levels, 3, max_attempts), tab_es_att)
    )
    np.testing.assert_array_equal(
        therapist["es"], np.bincount([ES[r.exercise_state] for r in rows], minlength=3)
    )


# --- from_counts ---------------------------------------------------------------------------


def test_from_counts_normalises_per_parent_configuration(hand_log):
    counts = counts_from_log(hand_log, PatientModel, n_levels=7, max_attempts=4)
    model = from_counts(counts, PatientModel)
    np.testing.assert_allclose(model.tab, np.array(HAND_TAB) / 14)
    # lev_0: correct_fast 3 of 4, wrong_fast 1 of 4
    np.testing.assert_allclose(model.pa_given_tab[:, 0], [0.75, 0, 0, 0.25, 0, 0, 0])
    # timeout: att_2 once, att_3 once
    np.testing.assert_allclose(model.att_given_pa[:, PA["timeout"]], [0, 0.5, 0.5, 0])
    # correct_fast: beginning 2, middle 1, end 1 of 4
    np.testing.assert_allclose(model.es_given_pa[:, PA["correct_fast"]], [0.5, 0.25, 0.25])


def test_unvisited_parent_configurations_are_uniform_by_default(hand_log_session0):
    # session 0 never gives lev_4, lev_5, lev_6 and never has a wrong_slow move
    counts = counts_from_log(hand_log_session0, PatientModel, n_levels=7, max_attempts=4)
    model = from_counts(counts, PatientModel)
    np.testing.assert_allclose(model.pa_given_tab[:, 4:], 1 / 7)
    np.testing.assert_allclose(model.att_given_pa[:, PA["wrong_slow"]], 1 / 4)
    np.testing.assert_allclose(model.es_given_pa[:, PA["wrong_slow"]], 1 / 3)
    # lev_3: one move, correct_slow
    np.testing.assert_allclose(model.pa_given_tab[:, 3], np.eye(7)[PA["correct_slow"]])


def test_unvisited_parent_configurations_can_come_from_a_fallback_model(
    hand_log_session0, table3_questionnaire
):
    fallback, fallback_t = questionnaire_cpds(table3_questionnaire)
    counts = counts_from_log(hand_log_session0, PatientModel, n_levels=7, max_attempts=4)
    model = from_counts(counts, PatientModel, unvisited=fallback)
    np.testing.assert_array_equal(model.pa_given_tab[:, 4:], fallback.pa_given_tab[:, 4:])
    np.testing.assert_array_equal(model.att_given_pa[:, 5], fallback.att_given_pa[:, 5])
    # visited: the data only
    np.testing.assert_allclose(model.pa_given_tab[:, 0], [0.5, 0, 0, 0.5, 0, 0, 0])
    # therapist: session 0 visits (beginning, att_1..3) and (middle, att_1..2) only
    t_counts = counts_from_log(hand_log_session0, TherapistModel, n_levels=7, max_attempts=4)
    therapist = from_counts(t_counts, TherapistModel, unvisited=fallback_t)
    for es, att in [(0, 3), (1, 2), (1, 3), (2, 0), (2, 1), (2, 2), (2, 3)]:
        np.testing.assert_array_equal(
            therapist.tab_given_es_att[:, es, att], fallback_t.tab_given_es_att[:, es, att]
        )
    np.testing.assert_allclose(therapist.tab_given_es_att[:, 0, 0], [0.5, 0.5, 0, 0, 0, 0, 0])


def test_a_pseudo_count_is_laplace_smoothing(hand_log):
    counts = counts_from_log(hand_log, PatientModel, n_levels=7, max_attempts=4)
    model = from_counts(counts, PatientModel, pseudo_count=1.0)
    # (n + 1) / (14 + 7)
    np.testing.assert_allclose(model.tab, np.array([5, 4, 4, 2, 2, 2, 2]) / 21)
    # lev_6 has one wrong_medium move: (n + 1) / (1 + 7)
    np.testing.assert_allclose(model.pa_given_tab[:, 6], np.array([1, 1, 1, 1, 2, 1, 1]) / 8)
    with pytest.raises(ValueError, match=r"pseudo_count must be >= 0, got -1\.0"):
        from_counts(counts, PatientModel, pseudo_count=-1.0)


# --- Alg. 1 ----------------------------------------------------------------------------------


def test_blend_is_the_convex_combination_of_alg_1(random_model):
    old, new = random_model(TherapistModel, 1), random_model(TherapistModel, 2)
    mixed = blend(old, new, 0.25)
    np.testing.assert_allclose(
        mixed.tab_given_es_att, 0.75 * old.tab_given_es_att + 0.25 * new.tab_given_es_att
    )
    np.testing.assert_allclose(mixed.es, 0.75 * old.es + 0.25 * new.es)
    assert blend(old, new, 0.0).allclose(old) and blend(old, new, 1.0).allclose(new)
    assert DEFAULT_ALPHA == 0.6
    np.testing.assert_allclose(blend(old, new).att, 0.4 * old.att + 0.6 * new.att)


@pytest.mark.parametrize("alpha", [-0.1, 1.1, float("nan")])
def test_blend_rejects_an_alpha_outside_0_to_1(alpha, random_model):
    model = random_model(PatientModel, 1)
    with pytest.raises(ValueError, match=r"alpha must be in \[0, 1\], got"):
        blend(model, model, alpha)


def test_blend_refuses_models_of_different_sizes():
    with pytest.raises(
        ValueError,
        match="cannot combine a PatientModel with L=7, K=4 and a PatientModel with L=7, K=3",
    ):
        blend(PatientModel.uniform(7, 4), PatientModel.uniform(7, 3))


def test_update_bn_model_from_uniform_by_hand(hand_log):
    old = PatientModel.uniform()
    new = update_bn_model(old, hand_log)  # alpha = 0.6
    # P(TAB): 0.4 * 1/7 + 0.6 * n/14 = (0.4 + 0.3 n) / 7
    np.testing.assert_allclose(new.tab, np.array([1.6, 1.3, 1.3, 0.7, 0.7, 0.7, 0.7]) / 7)
    # P(PA | lev_0): 0.4 / 7 + 0.6 * (3/4 correct_fast, 1/4 wrong_fast)
    np.testing.assert_allclose(
        new.pa_given_tab[:, 0], 0.4 / 7 + 0.6 * np.array([0.75, 0, 0, 0.25, 0, 0, 0])
    )
    # P(ATT | correct_slow): one move at att_3
    np.testing.assert_allclose(new.att_given_pa[:, PA["correct_slow"]], [0.1, 0.1, 0.1 + 0.6, 0.1])
    therapist = update_bn_model(TherapistModel.uniform(), hand_log, alpha=0.5)
    # P(TAB | beginning, att_1): 0.5 / 7 + 0.5 * (lev_0 1/2, lev_1 1/2)
    np.testing.assert_allclose(
        therapist.tab_given_es_att[:, 0, 0], 0.5 / 7 + np.array([0.25, 0.25, 0, 0, 0, 0, 0])
    )
    np.testing.assert_allclose(therapist.es, 0.5 / 3 + 0.5 * np.array(HAND_ES) / 14)
    # (middle, att_3) is never visited: it keeps 1/7
    np.testing.assert_allclose(therapist.tab_given_es_att[:, 1, 2], 1 / 7)


def test_update_bn_model_keeps_the_old_values_of_unvisited_columns(
    hand_log_session0, table3_questionnaire
):
    old, old_t = questionnaire_cpds(table3_questionnaire)
    new = update_bn_model(old, hand_log_session0)
    # never visited in session 0: lev_4..lev_6 in P(PA | TAB), wrong_slow in P(ATT | PA), P(ES | PA)
    np.testing.assert_array_equal(new.pa_given_tab[:, 4:], old.pa_given_tab[:, 4:])
    np.testing.assert_array_equal(
        new.att_given_pa[:, PA["wrong_slow"]], old.att_given_pa[:, PA["wrong_slow"]]
    )
    np.testing.assert_array_equal(
        new.es_given_pa[:, PA["wrong_slow"]], old.es_given_pa[:, PA["wrong_slow"]]
    )
    # visited: lev_3 (score 3: 1/5 per correct bin, 1/15 per wrong bin, 1/5 timeout), one
    # correct_slow move -> 0.4 * old + 0.6 * [0, 0, 1, 0, 0, 0, 0]
    old_lev3 = np.array([1 / 5] * 3 + [1 / 15] * 3 + [1 / 5])
    np.testing.assert_allclose(new.pa_given_tab[:, 3], 0.4 * old_lev3 + 0.6 * np.eye(7)[2])
    new_t = update_bn_model(old_t, hand_log_session0)
    for es, att in [(0, 3), (1, 2), (1, 3), (2, 0), (2, 1), (2, 2), (2, 3)]:
        np.testing.assert_array_equal(
            new_t.tab_given_es_att[:, es, att], old_t.tab_given_es_att[:, es, att]
        )
    # visited (beginning, att_2): one lev_2; the offer row for att_2 is (2, 4, 5, 3, 1, 0, 0) / 15
    expected = 0.4 * np.array([2, 4, 5, 3, 1, 0, 0]) / 15 + 0.6 * np.eye(7)[2]
    np.testing.assert_allclose(new_t.tab_given_es_att[:, 0, 1], expected)


def test_update_bn_model_refuses_an_empty_log(hand_log, table3_questionnaire):
    # A session has at least one move: a log without one is a broken file, not a session.
    old, _ = questionnaire_cpds(table3_questionnaire)
    with pytest.raises(ValueError, match=r"session log has no moves \(a header and no rows\)"):
        update_bn_model(old, hand_log.iloc[:0])


def test_update_bn_model_rejects_an_invalid_log_or_one_with_other_levels(hand_log):
    old = PatientModel.uniform(5, 4)
    with pytest.raises(
        ValueError, match=r"row 9 \(CSV line 11\), assistance: unknown state 'lev_6'"
    ):
        update_bn_model(old, hand_log)
    bad = hand_log.copy()
    bad.loc[3, "attempt"] = 2
    with pytest.raises(ValueError, match=r"row 3 \(CSV line 5\)"):
        update_bn_model(PatientModel.uniform(), bad)


# --- Dirichlet --------------------------------------------------------------------------------


def test_dirichlet_posterior_means_by_hand_on_a_uniform_prior(hand_log):
    belief = DirichletBelief(PatientModel.uniform(), confidence=7.0).update(hand_log)
    model = belief.model
    # P(TAB): 7 pseudo-observations, 1 per level: (1 + n) / (7 + 14)
    np.testing.assert_allclose(model.tab, np.array([5, 4, 4, 2, 2, 2, 2]) / 21)
    # P(PA | lev_0): 1 per action, plus 3 correct_fast and 1 wrong_fast: (1 + n) / (7 + 4)
    np.testing.assert_allclose(model.pa_given_tab[:, 0], np.array([4, 1, 1, 2, 1, 1, 1]) / 11)
    # P(ATT | correct_fast): 7/4 per attempt plus 4 at att_1: (1.75 + n) / (7 + 4)
    np.testing.assert_allclose(model.att_given_pa[:, 0], np.array([5.75, 1.75, 1.75, 1.75]) / 11)


def test_dirichlet_posterior_on_the_questionnaire_prior_by_hand(hand_log, table3_questionnaire):
    prior, prior_t = questionnaire_cpds(table3_questionnaire)
    model = DirichletBelief(prior, confidence=10.0).update(hand_log).model
    # lev_6 (score 5: 1/3 per correct bin) with one wrong_medium: (10 * prior + n) / (10 + 1)
    np.testing.assert_allclose(
        model.pa_given_tab[:, 6], [10 / 33, 10 / 33, 10 / 33, 0, 1 / 11, 0, 0]
    )
    therapist = DirichletBelief(prior_t, confidence=10.0).update(hand_log).model
    # (end, att_1): one lev_0; prior offer row att_1 = (5, 4, 2, 1, 0, 0, 0) / 12
    expected = (10 * np.array([5, 4, 2, 1, 0, 0, 0]) / 12 + np.eye(7)[0]) / 11
    np.testing.assert_allclose(therapist.tab_given_es_att[:, 2, 0], expected)
    # (end, att_4) is never visited: the prior's column
    np.testing.assert_allclose(
        therapist.tab_given_es_att[:, 2, 3], prior_t.tab_given_es_att[:, 2, 3]
    )


def test_dirichlet_counts_accumulate_over_two_logs(
    hand_log, hand_log_session0, hand_log_session1, table3_questionnaire
):
    prior, _ = questionnaire_cpds(table3_questionnaire)
    start = DirichletBelief(prior, confidence=4.0)
    two_steps = start.update(hand_log_session0).update(hand_log_session1)
    np.testing.assert_array_equal(
        two_steps.counts["pa_given_tab"], table((7, 7), HAND_PA_GIVEN_TAB)
    )
    np.testing.assert_array_equal(two_steps.counts["tab"], HAND_TAB)
    assert two_steps.model.allclose(start.update(hand_log).model)
    # the starting belief is unchanged, and with no data the model is the prior
    assert all(not c.any() for c in start.counts.values())
    assert start.model.allclose(prior)
    # P(TAB): (4 * 1/7 + n) / (4 + 14)
    np.testing.assert_allclose(two_steps.model.tab, (4 / 7 + np.array(HAND_TAB)) / 18)


@pytest.mark.parametrize("confidence", [0.0, -1.0, float("nan")])
def test_dirichlet_needs_a_positive_confidence(confidence):
    with pytest.raises(ValueError, match=r"confidence must be > 0 pseudo-observations, got"):
        DirichletBelief(PatientModel.uniform(), confidence=confidence)


# --- fit_networks ----------------------------------------------------------------------------


def test_fit_networks_blend_applies_alg_1_once_per_log_in_order(
    hand_log_session0, hand_log_session1
):
    patient, therapist = fit_networks(
        PatientModel.uniform(), TherapistModel.uniform(), [hand_log_session0, hand_log_session1]
    )
    # P(TAB): session 0 gives lev_0..3 = 2, 1, 2, 1 of 6; session 1 gives 2, 2, 1, 0, 1, 1, 1 of 8
    first = 0.4 / 7 + 0.6 * np.array([2, 1, 2, 1, 0, 0, 0]) / 6
    second = 0.4 * first + 0.6 * np.array([2, 2, 1, 0, 1, 1, 1]) / 8
    np.testing.assert_allclose(patient.tab, second)
    expected_t = update_bn_model(
        update_bn_model(TherapistModel.uniform(), hand_log_session0), hand_log_session1
    )
    assert therapist.allclose(expected_t)


def test_fit_networks_dirichlet_adds_all_counts_to_the_prior(hand_log_session0, hand_log_session1):
    patient, therapist = fit_networks(
        PatientModel.uniform(),
        TherapistModel.uniform(),
        [hand_log_session0, hand_log_session1],
        method="dirichlet",
        confidence=7.0,
    )
    np.testing.assert_allclose(patient.tab, np.array([5, 4, 4, 2, 2, 2, 2]) / 21)
    # P(ATT): 7/4 per attempt plus 8, 3, 2, 1 of 14 moves
    np.testing.assert_allclose(therapist.att, (1.75 + np.array(HAND_ATT)) / 21)


def test_fit_networks_without_logs_returns_the_prior_and_rejects_unknown_methods(
    table3_questionnaire,
):
    prior = questionnaire_cpds(table3_questionnaire)
    for method in ("blend", "dirichlet"):
        patient, therapist = fit_networks(*prior, [], method=method)
        assert patient.allclose(prior[0]) and therapist.allclose(prior[1])
    with pytest.raises(ValueError, match=r"method must be 'blend' or 'dirichlet', got 'bayes'"):
        fit_networks(*prior, [], method="bayes")
