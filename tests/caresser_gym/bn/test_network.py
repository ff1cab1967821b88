"""Tests of caresser_gym.bn.network: pgmpy networks and BIF files.

pgmpy builds its BIF grammars for every file (half a second); ``load_bif`` builds them once per
process (``_bif_reader``), and a test below checks that it reads what pgmpy's own reader reads.
"""

from __future__ import annotations

import numpy as np
import pytest

from caresser_gym.bn.models import PatientModel, TherapistModel
from caresser_gym.bn.network import (
    from_network,
    load_bif,
    load_patient_bif,
    load_therapist_bif,
    patient_network,
    save_bif,
    therapist_network,
    to_network,
)
from caresser_gym.bn.questionnaire import questionnaire_cpds


def assert_exactly_equal(a, b) -> None:
    assert type(a) is type(b) and a.shape_key == b.shape_key
    for field, cpd in a.cpds():
        assert np.array_equal(cpd, getattr(b, field)), field


# --- building networks ---------------------------------------------------------------------


def test_the_patient_network_has_the_structure_states_and_values_of_the_model(random_model):
    model = random_model(PatientModel, 31)
    network = patient_network(model)
    assert sorted(network.nodes()) == ["ATT", "ES", "PA", "TAB"]
    assert sorted(network.edges()) == [("PA", "ATT"), ("PA", "ES"), ("TAB", "PA")]
    assert network.check_model()
    cpd = network.get_cpds("PA")
    assert cpd.variables == ["PA", "TAB"]
    assert cpd.state_names["PA"] == list(model.states["PA"])
    assert cpd.state_names["TAB"] == [f"lev_{k}" for k in range(7)]
    np.testing.assert_array_equal(cpd.get_values(), model.pa_given_tab)
    np.testing.assert_array_equal(network.get_cpds("TAB").get_values()[:, 0], model.tab)


def test_the_therapist_network_flattens_es_and_att_with_att_varying_fastest(random_model):
    model = random_model(TherapistModel, 32, 5, 3)
    network = therapist_network(model)
    assert sorted(network.edges()) == [("ATT", "TAB"), ("ES", "TAB")]
    cpd = network.get_cpds("TAB")
    assert cpd.variables == ["TAB", "ES", "ATT"]
    values = cpd.get_values()  # (5, 3 * 3): column = es * 3 + att
    for es in range(3):
        for att in range(3):
            np.testing.assert_array_equal(
                values[:, es * 3 + att], model.tab_given_es_att[:, es, att]
            )


def test_from_network_reads_a_network_back_exactly(random_model):
    model = random_model(TherapistModel, 33)
    assert_exactly_equal(from_network(to_network(model), TherapistModel), model)


def test_from_network_maps_states_and_parents_by_name_not_by_position(random_model):
    from pgmpy.factors.discrete import TabularCPD
    from pgmpy.models import DiscreteBayesianNetwork

    model = random_model(TherapistModel, 34, 4, 2)
    es_order = ["end", "middle", "beginning"]
    tab_order = ["lev_3", "lev_2", "lev_1", "lev_0"]
    # ES and TAB states reversed, and the evidence listed as (ATT, ES) instead of (ES, ATT)
    tab = model.tab_given_es_att[::-1, ::-1, :]  # (TAB reversed, ES reversed, ATT)
    tab = np.transpose(tab, (0, 2, 1)).reshape(4, 2 * 3)  # columns: att * 3 + es
    network = DiscreteBayesianNetwork([("ES", "TAB"), ("ATT", "TAB")])
    network.add_cpds(
        TabularCPD("ES", 3, model.es[::-1, None], state_names={"ES": es_order}),
        TabularCPD("ATT", 2, model.att[:, None], state_names={"ATT": ["att_1", "att_2"]}),
        TabularCPD(
            "TAB",
            4,
            tab,
            evidence=["ATT", "ES"],
            evidence_card=[2, 3],
            state_names={"TAB": tab_order, "ATT": ["att_1", "att_2"], "ES": es_order},
        ),
    )
    assert network.check_model()
    assert_exactly_equal(from_network(network, TherapistModel), model)


def test_from_network_rejects_a_network_with_the_wrong_edges():
    from pgmpy.factors.discrete import TabularCPD
    from pgmpy.models import DiscreteBayesianNetwork

    # the patient's variables, but ES -> PA instead of PA -> ES
    u = PatientModel.uniform(2, 1)
    network = DiscreteBayesianNetwork([("TAB", "PA"), ("ES", "PA"), ("PA", "ATT")])
    names = u.states
    network.add_cpds(
        TabularCPD("TAB", 2, u.tab[:, None], state_names={"TAB": list(names["TAB"])}),
        TabularCPD("ES", 3, np.full((3, 1), 1 / 3), state_names={"ES": list(names["ES"])}),
        TabularCPD(
            "PA",
            7,
            np.full((7, 6), 1 / 7),
            evidence=["TAB", "ES"],
            evidence_card=[2, 3],
            state_names={
                "PA": list(names["PA"]),
                "TAB": list(names["TAB"]),
                "ES": list(names["ES"]),
            },
        ),
        TabularCPD(
            "ATT",
            1,
            np.ones((1, 7)),
            evidence=["PA"],
            evidence_card=[7],
            state_names={"ATT": ["att_1"], "PA": list(names["PA"])},
        ),
    )
    with pytest.raises(
        ValueError,
        match=r"my net must have the edges \[\('PA', 'ATT'\), \('PA', 'ES'\), \('TAB', 'PA'\)\], got",
    ):
        from_network(network, PatientModel, source="my net")


# --- BIF round trips ------------------------------------------------------------------------


@pytest.mark.parametrize(("n_levels", "max_attempts"), [(7, 4), (5, 3)])
@pytest.mark.parametrize("kind", [PatientModel, TherapistModel])
def test_a_bif_round_trip_is_exact(tmp_path, random_model, kind, n_levels, max_attempts):
    model = random_model(kind, 40 + n_levels, n_levels, max_attempts)
    path = save_bif(model, tmp_path / "nets" / "model.bif")
    loaded = load_bif(path, kind)
    assert (loaded.n_levels, loaded.max_attempts) == (n_levels, max_attempts)
    assert_exactly_equal(loaded, model)
    assert sorted(p.name for p in path.parent.iterdir()) == ["model.bif"]


def test_the_questionnaire_networks_round_trip_through_the_typed_loaders(
    tmp_path, table3_questionnaire
):
    patient, therapist = questionnaire_cpds(table3_questionnaire)
    assert_exactly_equal(load_patient_bif(save_bif(patient, tmp_path / "patient.bif")), patient)
    assert_exactly_equal(
        load_therapist_bif(save_bif(therapist, tmp_path / "therapist.bif")), therapist
    )
    text = (tmp_path / "patient.bif").read_text()
    # the state names are explicit in the file
    assert "correct_fast" in text and "wrong_slow" in text and "lev_6" in text


def test_a_failing_bif_writer_leaves_the_old_file_intact(tmp_path, monkeypatch):
    from pgmpy.readwrite import BIFWriter

    path = save_bif(TherapistModel.uniform(), tmp_path / "therapist.bif")
    before = path.read_bytes()

    def broken_write(self, filename):
        with open(filename, "w") as f:
            f.write("network unknown {")
        raise OSError("disk full")

    monkeypatch.setattr(BIFWriter, "write", broken_write)
    with pytest.raises(OSError, match="disk full"):
        save_bif(TherapistModel.uniform(5, 3), path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["therapist.bif"]


def _bif_files(tmp_path, random_model) -> list:
    from caresser_gym.patients.profile import default_patient_dir

    bundled = sorted(default_patient_dir().rglob("*.bif"))
    written = [
        save_bif(random_model(kind, 7, 5, 3), tmp_path / f"{kind.__name__}.bif")
        for kind in (PatientModel, TherapistModel)
    ]
    assert bundled, "the bundled patient has BIF files"
    return [*bundled, *written]


def test_the_shared_grammar_reader_reads_what_pgmpys_own_reader_reads(tmp_path, random_model):
    from pgmpy.readwrite import BIFReader

    from caresser_gym.bn.network import _bif_reader

    for path in _bif_files(tmp_path, random_model) * 2:  # the second pass reuses the grammars
        ours, theirs = _bif_reader()(str(path)).get_model(), BIFReader(str(path)).get_model()
        assert sorted(ours.edges()) == sorted(theirs.edges()), path
        for cpd in theirs.get_cpds():
            mine = ours.get_cpds(cpd.variable)
            assert mine.state_names == cpd.state_names, (path, cpd.variable)
            assert np.array_equal(mine.get_values(), cpd.get_values()), (path, cpd.variable)


def test_bif_files_read_in_threads_at_once_are_each_read_whole(tmp_path, random_model):
    from concurrent.futures import ThreadPoolExecutor

    models = [random_model(PatientModel, seed, 7, 4) for seed in range(6)]
    paths = [save_bif(m, tmp_path / f"p{i}.bif") for i, m in enumerate(models)]
    with ThreadPoolExecutor(max_workers=4) as pool:
        loaded = list(pool.map(load_patient_bif, paths))
    for model, back in zip(models, loaded, strict=True):
        assert_exactly_equal(back, model)


# --- bad BIF files --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def therapist_bif_text(tmp_path_factory) -> str:
    path = save_bif(TherapistModel.uniform(5, 3), tmp_path_factory.mktemp("bif") / "t.bif")
    return path.read_text()


@pytest.fixture
def write_bif(tmp_path):
    def write(text: str):
        path = tmp_path / "bad.bif"
        path.write_text(text)
        return path

    return write


def test_unknown_state_names_in_a_bif_file_are_named(write_bif, therapist_bif_text):
    with pytest.raises(
        ValueError,
        match=r"bad\.bif': ES must have the states \['beginning', 'middle', 'end'\], got \['start', 'middle', 'end'\]",
    ):
        load_bif(write_bif(therapist_bif_text.replace("beginning", "start")), TherapistModel)
    with pytest.raises(
        ValueError, match=r"bad\.bif': TAB states must be lev_0\.\.lev_4, got \['lev_0', 'lev_9', "
    ):
        load_bif(write_bif(therapist_bif_text.replace("lev_1", "lev_9")), TherapistModel)


def test_a_bif_file_of_the_other_network_is_the_wrong_structure(write_bif, therapist_bif_text):
    with pytest.raises(
        ValueError,
        match=r"bad\.bif' must have the variables \['ATT', 'ES', 'PA', 'TAB'\] of the patient network, got \['ATT', 'ES', 'TAB'\]",
    ):
        load_bif(write_bif(therapist_bif_text), PatientModel)


def test_a_bif_file_whose_column_does_not_sum_to_1_is_rejected(write_bif, therapist_bif_text):
    row = "( middle, att_2 ) 0.2, 0.2, 0.2, 0.2, 0.2;"
    assert row in therapist_bif_text
    text = therapist_bif_text.replace(row, "( middle, att_2 ) 0.2, 0.2, 0.2, 0.2, 0.7;")
    with pytest.raises(
        ValueError,
        match=r"P\(TAB \| ES, ATT\) does not sum to 1 in column ES=middle, ATT=att_2: the sum is 1\.5",
    ):
        load_bif(write_bif(text), TherapistModel)


def test_a_negative_entry_in_a_bif_file_is_rejected(write_bif, therapist_bif_text):
    row = "( end, att_1 ) 0.2, 0.2, 0.2, 0.2, 0.2;"
    text = therapist_bif_text.replace(row, "( end, att_1 ) 0.6, -0.2, 0.2, 0.2, 0.2;")
    with pytest.raises(ValueError, match=r"bad\.bif'.*(negative|non-negative)"):
        load_bif(write_bif(text), TherapistModel)


@pytest.mark.parametrize("text", ["this is not a network {", ""])
def test_a_file_that_is_not_bif_is_named(write_bif, text):
    with pytest.raises(ValueError, match=r"BIF file '.*bad\.bif'"):
        load_bif(write_bif(text), TherapistModel)


def test_a_missing_bif_file_is_named(tmp_path):
    with pytest.raises(ValueError, match=r"BIF file '.*nothing\.bif' does not exist"):
        load_bif(tmp_path / "nothing.bif", PatientModel)
