"""Tests of caresser_gym.bn.models: the two networks' CPD containers and their validation."""

from __future__ import annotations

import numpy as np
import pytest

from caresser_gym.bn.models import PatientModel, TherapistModel, state_names


def test_state_names_follow_table_2_with_configurable_l_and_k():
    names = state_names(5, 3)
    assert names["PA"][0] == "correct_fast" and names["PA"][-1] == "timeout"
    assert names["TAB"] == ("lev_0", "lev_1", "lev_2", "lev_3", "lev_4")
    assert names["ES"] == ("beginning", "middle", "end")
    assert names["ATT"] == ("att_1", "att_2", "att_3")


def test_the_networks_have_the_edges_of_figure_5():
    assert sorted(PatientModel.uniform().edges) == [("PA", "ATT"), ("PA", "ES"), ("TAB", "PA")]
    assert sorted(TherapistModel.uniform().edges) == [("ATT", "TAB"), ("ES", "TAB")]


@pytest.mark.parametrize(("n_levels", "max_attempts"), [(7, 4), (5, 3), (2, 1)])
def test_uniform_models_have_the_documented_shapes(n_levels, max_attempts):
    patient = PatientModel.uniform(n_levels, max_attempts)
    assert (patient.n_levels, patient.max_attempts) == (n_levels, max_attempts)
    assert patient.tab.shape == (n_levels,)
    assert patient.pa_given_tab.shape == (7, n_levels)
    assert patient.att_given_pa.shape == (max_attempts, 7)
    assert patient.es_given_pa.shape == (3, 7)
    np.testing.assert_array_equal(patient.pa_given_tab, 1 / 7)
    therapist = TherapistModel.uniform(n_levels, max_attempts)
    assert therapist.tab_given_es_att.shape == (n_levels, 3, max_attempts)
    assert (therapist.es.shape, therapist.att.shape) == ((3,), (max_attempts,))
    np.testing.assert_array_equal(therapist.tab_given_es_att, 1 / n_levels)


def test_a_model_validates_every_cpd_and_names_it():
    u = PatientModel.uniform()
    bad = u.pa_given_tab.copy()
    bad[:, 3] = 0.1  # column lev_3 sums to 0.7
    with pytest.raises(
        ValueError, match=r"P\(PA \| TAB\) does not sum to 1 in column TAB=lev_3: the sum is 0\.7"
    ):
        PatientModel(
            tab=u.tab, pa_given_tab=bad, att_given_pa=u.att_given_pa, es_given_pa=u.es_given_pa
        )
    with pytest.raises(ValueError, match=r"P\(ES \| PA\) must have shape \(3, 7\), got \(2, 7\)"):
        PatientModel(
            tab=u.tab,
            pa_given_tab=u.pa_given_tab,
            att_given_pa=u.att_given_pa,
            es_given_pa=np.full((2, 7), 0.5),
        )
    t = TherapistModel.uniform()
    with pytest.raises(
        ValueError, match=r"P\(TAB \| ES, ATT\) must have shape \(7, 3, 4\), got \(7, 4, 3\)"
    ):
        TherapistModel(es=t.es, att=t.att, tab_given_es_att=np.full((7, 4, 3), 1 / 7))


def test_an_l_below_2_is_rejected_by_the_models():
    with pytest.raises(ValueError, match=r"n_levels \(L\) must be at least 2, got 1"):
        PatientModel.uniform(1, 4)
    with pytest.raises(ValueError, match=r"n_levels \(L\) must be at least 2, got 1"):
        TherapistModel(
            es=np.full(3, 1 / 3), att=np.full(4, 0.25), tab_given_es_att=np.ones((1, 3, 4))
        )
    with pytest.raises(ValueError, match=r"CPD P\(TAB\) must be a 1-d array, got shape \(7, 1\)"):
        u = PatientModel.uniform()
        PatientModel(
            tab=np.full((7, 1), 1 / 7),
            pa_given_tab=u.pa_given_tab,
            att_given_pa=u.att_given_pa,
            es_given_pa=u.es_given_pa,
        )


def test_cpds_are_read_only_after_construction():
    model = PatientModel.uniform()
    with pytest.raises(ValueError):
        model.tab[0] = 1.0


def test_map_combines_models_cpd_by_cpd_and_refuses_mismatched_ones(random_model):
    a, b = random_model(PatientModel, 1), random_model(PatientModel, 2)
    mean = a.map(lambda x, y: (x + y) / 2, b)
    np.testing.assert_allclose(mean.att_given_pa, (a.att_given_pa + b.att_given_pa) / 2)
    assert a.allclose(a.map(lambda x: x)) and not a.allclose(b)
    with pytest.raises(
        ValueError,
        match=r"cannot combine a PatientModel with L=7, K=4 and a PatientModel with L=5, K=4",
    ):
        a.map(lambda x, y: x, PatientModel.uniform(5, 4))
    with pytest.raises(ValueError, match=r"cannot combine a PatientModel .* and a TherapistModel"):
        a.map(lambda x, y: x, TherapistModel.uniform())
    assert repr(a) == "PatientModel(n_levels=7, max_attempts=4)"
