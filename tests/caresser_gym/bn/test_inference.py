"""Tests of caresser_gym.bn.inference: the compiled tables against pgmpy's exact inference.

pgmpy's variable elimination on the networks of :mod:`caresser_gym.bn.network` is the
independent reference; the networks are built once per module (pgmpy is slow to build).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from caresser_gym.bn.inference import (
    ImpossibleEvidenceError,
    patient_outcome_table,
    query_patient,
    query_therapist,
    therapist_level_table,
)
from caresser_gym.bn.models import PatientModel, TherapistModel
from caresser_gym.bn.network import patient_network, therapist_network
from caresser_gym.bn.questionnaire import questionnaire_cpds


@pytest.fixture(scope="module")
def table3_models(table3_questionnaire):
    return questionnaire_cpds(table3_questionnaire)


@pytest.fixture(scope="module", params=["table3", "random", "random-L5-K3"])
def models_and_networks(request, table3_models, random_model):
    """(patient, therapist, patient network, therapist network), built once per module."""
    if request.param == "table3":
        patient, therapist = table3_models
    elif request.param == "random":
        patient, therapist = random_model(PatientModel, 21), random_model(TherapistModel, 22)
    else:
        patient, therapist = (
            random_model(PatientModel, 23, 5, 3),
            random_model(TherapistModel, 24, 5, 3),
        )
    return patient, therapist, patient_network(patient), therapist_network(therapist)


def test_the_compiled_patient_table_equals_variable_elimination_for_every_evidence(
    models_and_networks,
):
    patient, _, network, _ = models_and_networks
    table = patient_outcome_table(patient)
    names = patient.states
    combos = list(itertools.product(range(patient.n_levels), range(3), range(patient.max_attempts)))
    assert len(combos) == patient.n_levels * 3 * patient.max_attempts
    for t, e, a in combos:
        reference = query_patient(network, names["TAB"][t], names["ES"][e], names["ATT"][a])
        np.testing.assert_allclose(
            table[t, e, a], reference, rtol=0, atol=1e-12, err_msg=f"evidence {(t, e, a)}"
        )


def test_the_compiled_therapist_table_equals_variable_elimination_for_every_evidence(
    models_and_networks,
):
    _, therapist, _, network = models_and_networks
    table = therapist_level_table(therapist)
    names = therapist.states
    for e, a in itertools.product(range(3), range(therapist.max_attempts)):
        reference = query_therapist(network, names["ES"][e], names["ATT"][a])
        np.testing.assert_allclose(
            table[e, a], reference, rtol=0, atol=1e-12, err_msg=f"evidence {(e, a)}"
        )
        # Sect. 5.1: the therapist's query is the CPD column itself
        np.testing.assert_array_equal(table[e, a], therapist.tab_given_es_att[:, e, a])


def test_the_compiled_tables_have_the_documented_shapes_and_are_read_only(models_and_networks):
    patient, therapist, _, _ = models_and_networks
    table = patient_outcome_table(patient)
    assert table.shape == (patient.n_levels, 3, patient.max_attempts, 7)
    np.testing.assert_allclose(table.sum(axis=-1), 1.0, rtol=0, atol=1e-12)
    levels = therapist_level_table(therapist)
    assert levels.shape == (3, therapist.max_attempts, therapist.n_levels)
    np.testing.assert_allclose(levels.sum(axis=-1), 1.0, rtol=0, atol=1e-12)
    for array in (table, levels):
        with pytest.raises(ValueError):
            array[(0,) * array.ndim] = 0.5


def test_one_patient_query_by_hand(table3_models):
    patient, _ = table3_models
    # (lev_0, beginning, att_1) with score 1 after lev_0, scores 1,3,3,4 / 1,2,4:
    #   correct_<rt>: P(PA|lev_0) 1/15 * P(beg|correct) 1/7 * P(att_1|correct) 1/11
    #   wrong_<rt>:   4/30 * 4/8 * 4/9;   timeout: 4/10 * 4/8 * 4/9
    correct, wrong, timeout = (
        (1 / 15) * (1 / 7) * (1 / 11),
        (4 / 30) * (4 / 8) * (4 / 9),
        (4 / 10) * (4 / 8) * (4 / 9),
    )
    z = 3 * correct + 3 * wrong + timeout
    expected = np.array([correct] * 3 + [wrong] * 3 + [timeout]) / z
    np.testing.assert_allclose(patient_outcome_table(patient)[0, 0, 0], expected, rtol=1e-14)


def test_the_uniform_patient_predicts_every_action_equally():
    np.testing.assert_allclose(patient_outcome_table(PatientModel.uniform()), 1 / 7)


def test_evidence_of_probability_zero_raises_and_names_the_combinations():
    u = PatientModel.uniform(2, 2)
    pa_given_tab = np.zeros((7, 2))
    pa_given_tab[0, :] = 1.0  # only correct_fast ever happens
    att_given_pa = np.full((2, 7), 0.5)
    att_given_pa[:, 0] = [0.0, 1.0]  # ... and never at att_1
    model = PatientModel(
        tab=u.tab, pa_given_tab=pa_given_tab, att_given_pa=att_given_pa, es_given_pa=u.es_given_pa
    )
    with pytest.raises(
        ImpossibleEvidenceError,
        match=r"probability 0 to the evidence \(TAB=lev_0, ES=beginning, ATT=att_1\)",
    ) as info:
        patient_outcome_table(model)
    assert isinstance(info.value, ValueError)
    assert "and 1 more" in str(info.value)  # 2 levels x 3 states = 6 combinations, 5 listed
