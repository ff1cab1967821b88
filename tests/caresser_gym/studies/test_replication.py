"""Tests of caresser_gym.studies.replication: a replication is a pure function of its seed, its
variants are paired on the same people, the legacy world's loop is run_cohort's, and
study.json has the documented schema."""

from __future__ import annotations

import json
from importlib import resources

import jax
import jsonschema
import numpy as np
import pandas as pd
import pytest
from budgets import TINY

from caresser_gym import stats
from caresser_gym.loop.caresser import CaresserConfig
from caresser_gym.studies.cohort import run_cohort
from caresser_gym.studies.replication import (
    VARIANTS,
    hypothesis_table,
    measure_bounds,
    measure_table,
    replication_row,
    run_replication,
    study_result,
    variants_named,
)

PAIR = {"n_mci": 1, "n_mild_dementia": 1}


def schema() -> dict:
    text = resources.files("caresser_gym").joinpath("data/study.schema.json").read_text()
    return json.loads(text)


@pytest.fixture(scope="module")
def tiny_replication():
    with jax.enable_x64(True):
        return run_replication(
            5, world="paper", variants=["caresser", "frozen", "dirichlet"], config=TINY, **PAIR
        )


def _same_tables(a, b) -> None:
    pd.testing.assert_frame_equal(a.therapist, b.therapist)
    pd.testing.assert_frame_equal(a.sessions, b.sessions)
    assert a.policies.keys() == b.policies.keys()
    for name in a.policies:
        np.testing.assert_array_equal(a.policies[name], b.policies[name])


@pytest.mark.slow
def test_a_replication_is_a_pure_function_of_its_seed(tiny_replication):
    with jax.enable_x64(True):
        again = run_replication(
            5, world="paper", variants=["caresser", "frozen", "dirichlet"], config=TINY, **PAIR
        )
        other = run_replication(6, world="paper", variants=["frozen"], config=TINY, **PAIR)
    _same_tables(tiny_replication, again)
    assert not other.therapist["attempts"].equals(tiny_replication.therapist["attempts"])


@pytest.mark.slow
def test_the_variants_play_the_same_people_with_the_same_streams(tiny_replication):
    tables = tiny_replication
    s = tables.sessions
    assert list(s["variant"].unique()) == ["caresser", "frozen", "dirichlet"]
    assert len(tables.therapist) == 2 * 6  # one therapist phase, shared by every variant
    # Session 1 is played by the offline policy, which every variant fits the same way from
    # the same questionnaire and therapist sessions: the same session, move for move.
    first = s[s["session"] == 1].drop(columns="variant").set_index(["patient", "session"])
    by_variant = [g for _, g in first.groupby(s.loc[s["session"] == 1, "variant"].to_numpy())]
    for frame in by_variant[1:]:
        pd.testing.assert_frame_equal(frame, by_variant[0])
    # The frozen policy never changes; the people are the same under every variant.
    frozen = tables.policies["frozen_levels"]
    assert np.all(frozen == frozen[:, :1])
    for name in ("caresser", "dirichlet"):
        np.testing.assert_array_equal(tables.policies[f"{name}_levels"][:, 0], frozen[:, 0])
    # A variant's rows do not depend on which other variants ran beside it.
    with jax.enable_x64(True):
        alone = run_replication(5, world="paper", variants=["frozen"], config=TINY, **PAIR)
    pd.testing.assert_frame_equal(
        alone.sessions, s[s["variant"] == "frozen"].reset_index(drop=True)
    )


@pytest.mark.slow
def test_the_caresser_variant_in_the_legacy_world_plays_what_run_cohort_plays(tmp_path):
    with jax.enable_x64(True):
        mine = run_replication(3, world="legacy", variants=["caresser"], config=TINY, **PAIR)
        results = run_cohort(tmp_path, seed=3, config=TINY, size={"mci": 1, "mild_dementia": 1})
    s, t = mine.sessions, mine.therapist
    by_patient = s.pivot(index="patient", columns="session", values="attempts")
    assert by_patient.to_numpy().tolist() == results["robot_attempts"]
    ratings = s.pivot(index="patient", columns="session", values="rating").to_numpy()
    np.testing.assert_allclose(ratings, results["ratings"], rtol=1e-12)
    goal = s.pivot(index="patient", columns="session", values="goal_mean").to_numpy()
    np.testing.assert_allclose(goal, results["goal_attempts"], rtol=1e-12)
    therapist = t.pivot(index="patient", columns="session", values="attempts").to_numpy()
    assert therapist.tolist() == results["therapist_attempts"]


@pytest.mark.slow
def test_a_replication_row_holds_every_variants_measures_and_tests(tiny_replication):
    row = replication_row(tiny_replication)
    assert row["n_patients"] == 2
    for name in ("caresser", "frozen", "dirichlet"):
        assert 1 <= row[f"{name}.rating_S1"] <= 5
        assert 0 <= row[f"{name}.agreement_S3"] <= 1
        assert 0 <= row[f"{name}.agreement_paper_S3"] <= 1
        assert json.loads(row[f"{name}.H1.df"]) == 2  # chi2(2) over three sessions
        assert json.loads(row[f"{name}.H5.df"]) == [1, 2]  # 2 + 2 rows, two coefficients
        assert len(json.loads(row[f"{name}.H1.consecutive_p"])) == 2
    scalars = (bool, int, float, str, type(None), np.generic)
    assert all(isinstance(v, scalars) for v in row.values())  # a sweep cell's result columns
    assert np.isnan(row["frozen.validation_rate"])  # the frozen policy never reshapes
    assert row["frozen.share_help"] == 0.0
    # the first session's measures are shared (the same offline policy)
    assert row["caresser.rating_S1"] == row["frozen.rating_S1"]


def _rows(n: int = 3) -> pd.DataFrame:
    """Hand-made replication rows of two variants."""
    rng = np.random.default_rng(0)
    rows = []
    for r in range(n):
        row = {"seed": r, "n_patients": 4}
        for name, shift in (("frozen", 0.0), ("caresser", 0.5)):
            row[f"{name}.robot_sd"] = 2.0 + shift + 0.1 * r
            row[f"{name}.therapist_mean_attempts"] = 11.0
            row[f"{name}.robot_mean_attempts"] = 9.0 + r
            row[f"{name}.goal_mean_attempts"] = 10.0
            row[f"{name}.therapist_sd"] = 2.3
            row[f"{name}.rating_S1"] = 4.0
            row[f"{name}.validation_rate"] = np.nan if name == "frozen" else 0.9
            for h, df in (("H1", 5), ("H3", [3, 40]), ("H4", [1, 42]), ("H5", [1, 42])):
                p = float(rng.uniform(0, 0.1))
                row[f"{name}.{h}.test"] = f"test of {h}"
                row[f"{name}.{h}.df"] = json.dumps(df)
                row[f"{name}.{h}.statistic"] = 3.0 + r
                row[f"{name}.{h}.p_value"] = p
                row[f"{name}.{h}.significant"] = p < 0.05
                if h != "H1":
                    row[f"{name}.{h}.beta"] = 1.0 + r
                else:
                    row[f"{name}.{h}.consecutive_p"] = json.dumps([0.01, 0.5])
                if h == "H4":
                    row[f"{name}.{h}.equivalent"] = r > 0  # the paired TOST
                    row[f"{name}.{h}.equivalent_unpaired"] = False
                    row[f"{name}.{h}.tost_margin"] = 1.0
        rows.append(row)
    return pd.DataFrame(rows)


def _paper_study(rows: pd.DataFrame) -> dict:
    """study.json of the hand-made rows of both variants in the paper world, validated."""
    result = study_result(
        rows,
        variants=["caresser", "frozen"],
        world="paper",
        config=CaresserConfig(),
        n_mci=2,
        n_mild_dementia=2,
    )
    jsonschema.validate(result, schema())
    return result


def test_study_json_gives_each_measure_its_interval_over_replications_and_validates():
    rows = _rows()
    result = _paper_study(rows)
    assert result["replications"] == 3 and result["main_variant"] == "caresser"
    sd = result["measures"]["robot_sd"]
    expected = stats.mean_interval([2.5, 2.6, 2.7])
    assert (sd["mean"], sd["ci_low"], sd["ci_high"]) == pytest.approx(
        (expected.mean, expected.low, expected.high)
    )
    assert sd["paper"] == 1.73 and result["measures"]["validation_rate"]["paper"] is None
    frozen = result["variants"]["frozen"]["measures"]["validation_rate"]
    assert frozen == {"mean": None, "ci_low": None, "ci_high": None, "n": 0, "paper": None}
    assert sd["n"] == 3
    paired = result["variants"]["caresser"]["difference_from_frozen"]["robot_sd"]
    assert paired["mean"] == pytest.approx(0.5) and paired["ci_low"] == pytest.approx(0.5)
    assert "difference_from_frozen" not in result["variants"]["frozen"]
    h4 = result["hypotheses"]["H4"]
    assert h4["df"] == [1, 42] and h4["fraction_equivalent"] == pytest.approx(2 / 3)
    assert h4["paper"]["df"] == [1, 43]
    h1 = result["hypotheses"]["H1"]
    assert h1["consecutive_fraction_significant"] == [1.0, 0.0]
    fraction = np.mean(rows["caresser.H1.significant"])
    assert h1["fraction_significant"] == pytest.approx(fraction)
    assert h1["reproduced"] == stats.reproduced(fraction)
    assert (
        "H2" in result["not_simulated"] and "assumption" in result["not_simulated"]["time_of_day"]
    )
    json.dumps(result, allow_nan=False)  # strict JSON: no NaN anywhere


def test_bounded_measures_keep_their_intervals_in_range_and_few_replications_say_so():
    assert measure_bounds("agreement_S6") == measure_bounds("robot_share_lev_0") == (0.0, 1.0)
    assert measure_bounds("agreement_change") == (-1.0, 1.0)
    assert measure_bounds("rating_S1") == (1.0, 5.0) and measure_bounds("rating_change") == (-4, 4)
    assert measure_bounds("distance_S1") == (0.0, 1.0) and measure_bounds("robot_sd")[0] == 0.0
    assert measure_bounds("eq2_robot_27") is None
    rows = _rows(2)
    for name, values in (("frozen", [0.3, 1.0]), ("caresser", [0.9, 1.0])):
        rows[f"{name}.agreement_S6"] = values
    result = _paper_study(rows)
    agreement = result["variants"]["frozen"]["measures"]["agreement_S6"]
    assert agreement["ci_low"] == 0.0 and agreement["ci_high"] == 1.0  # t: [-3.8, 5.1]
    change = result["variants"]["caresser"]["difference_from_frozen"]["agreement_S6"]
    assert -1.0 <= change["ci_low"] <= change["ci_high"] <= 1.0
    table = measure_table([result], ["agreement_S6"], ["frozen"])
    assert table.loc[0, "frozen"] == "0.650 [0.000, 1.000] (n = 2: t-interval)"
    five = study_result(
        _rows(5), variants=["frozen"], world="paper", config=CaresserConfig(), n_mci=2,
        n_mild_dementia=2,
    )  # fmt: skip
    assert "(n =" not in measure_table([five], ["robot_sd"], ["frozen"]).loc[0, "frozen"]


def test_a_study_without_time_of_day_says_so():
    result = study_result(
        _rows(2),
        variants=["frozen"],
        world="legacy",
        config=CaresserConfig(),
        n_mci=2,
        n_mild_dementia=2,
    )
    assert result["main_variant"] == "frozen"  # caresser not run: the first variant
    assert "no time of day" in result["not_simulated"]["time_of_day"]
    jsonschema.validate(result, schema())


def test_every_variant_has_a_description_and_known_settings():
    for name, variant in VARIANTS.items():
        assert variant.name == name and variant.description
        variant.config(CaresserConfig())  # its settings are CaresserConfig fields
    assert VARIANTS["literal"].config(CaresserConfig()).log_prior_weight == 0.0
    assert VARIANTS["dirichlet"].config(CaresserConfig()).update == "dirichlet"
    assert VARIANTS["frozen"].config(CaresserConfig()).update == "frozen"
    acting = VARIANTS["acting"].config(TINY)
    assert acting.learning.policy == "mce" and acting.validation == "policy"
    assert acting.learning.max_iterations == TINY.learning.max_iterations  # the base is kept


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: variants_named(["caresser", "nope"]), r"unknown variant\(s\) \['nope'\]"),
        (lambda: variants_named(["frozen", "frozen"]), "distinct names"),
        (lambda: variants_named([]), "one or more"),
        (lambda: run_replication(0, n_mci=1, n_mild_dementia=0), "at least two patients"),
        (
            lambda: run_replication(0, config=CaresserConfig(sessions=2), **PAIR),
            r"config.sessions must be >= 3",
        ),
        (lambda: run_replication(0, world="moon", **PAIR), "unknown world 'moon'"),
        (
            lambda: study_result(
                pd.DataFrame(),
                variants=["frozen"],
                world="paper",
                config=TINY,
                n_mci=1,
                n_mild_dementia=1,
            ),
            "at least one replication row",
        ),
    ],
)
def test_bad_settings_are_refused_naming_them(call, message):
    with pytest.raises(ValueError, match=message):
        call()


@pytest.mark.slow
def test_every_variant_plays_a_replication_and_the_tracker_off_ones_never_reshape(
    tiny_replication,
):
    """Every variant of VARIANTS plays seed 5's people: those of ``tiny_replication`` are taken
    from it, the others play now. Playing them apart gives the rows that one replication of
    every variant would (a variant's rows do not depend on which others ran beside it: see
    test_the_variants_play_the_same_people_with_the_same_streams)."""
    done = list(tiny_replication.sessions["variant"].unique())
    with jax.enable_x64(True):
        tables = run_replication(
            5, world="paper", variants=[v for v in VARIANTS if v not in done], config=TINY, **PAIR
        )
    pd.testing.assert_frame_equal(tables.therapist, tiny_replication.therapist)  # same people
    s = pd.concat([tiny_replication.sessions, tables.sessions], ignore_index=True)
    assert s.groupby("variant").size().to_dict() == dict.fromkeys(VARIANTS, 2 * 3)
    for name in ("corrections", "hybrid"):
        assert set(s.loc[s["variant"] == name, "mode"]) == {"neutral"}, name
    assert set(s.loc[s["variant"] == "frozen", "mode"]) == {"neutral"}
    row = replication_row(tiny_replication) | replication_row(tables)
    for name in VARIANTS:
        assert 0 <= row[f"{name}.agreement_S3"] <= 1, name
        assert row[f"{name}.irl_convergence_rate"] > 0, name


def test_report_tables_set_each_variant_beside_the_paper_from_any_of_several_studies():
    first = study_result(
        _rows(),
        variants=["caresser", "frozen"],
        world="paper",
        config=TINY,
        n_mci=2,
        n_mild_dementia=2,
    )
    second = study_result(
        _rows(), variants=["frozen"], world="paper", config=TINY, n_mci=2, n_mild_dementia=2
    )
    table = measure_table([second, first], ["robot_sd", "validation_rate"], ["caresser", "frozen"])
    assert table.columns.tolist() == ["measure", "paper", "caresser", "frozen"]
    sd = first["variants"]["caresser"]["measures"]["robot_sd"]
    interval = f"{sd['mean']:.3f} [{sd['ci_low']:.3f}, {sd['ci_high']:.3f}]"
    assert table.loc[0, "caresser"] == f"{interval} (n = 3: t-interval)"
    assert table.loc[0, "paper"] == "1.73"
    assert table.loc[1, "frozen"] == "-" and table.loc[1, "paper"] == "-"
    hypotheses = hypothesis_table([first], ["caresser"])
    # the paper's four tests, then those beside them (H4's paired and unpaired TOST here)
    assert hypotheses["hypothesis"].tolist() == ["H1", "H3", "H4", "H5", "H4", "H4"]
    assert hypotheses.loc[4, "test (df)"] == "paired TOST: equivalent within 1 attempt(s)"
    assert hypotheses.loc[4, "caresser"] == "0.67" and hypotheses.loc[5, "caresser"] == "0.00"
    h1 = first["hypotheses"]["H1"]
    assert hypotheses.loc[0, "caresser"] == f"{h1['fraction_significant']:.2f} ({h1['reproduced']})"
    with pytest.raises(ValueError, match="no study holds the variant 'hybrid'"):
        measure_table([first], ["robot_sd"], ["hybrid"])
