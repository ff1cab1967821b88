"""Tests of the study's timing variant: the wait measures of a robot session against a loop
over its log's seconds, the timed visits against an identity, and (slow) a replication with
``timing`` is a pure function of its seed, played on the same people and the same therapist
phase as ``caresser``, whose therapist waits by the rule."""

from __future__ import annotations

import json
from importlib import resources

import jax
import jsonschema
import numpy as np
import pandas as pd
import pytest
from budgets import TINY

from caresser_gym.learning.evaluation import expected_attempts
from caresser_gym.patients.profile import build_mdp, default_patient
from caresser_gym.patients.world import cohort_of
from caresser_gym.records.episodes import Episodes
from caresser_gym.sim.goal import TimingRule, rollout, timed_policy
from caresser_gym.studies.metrics import expected_visits
from caresser_gym.studies.replication import (
    _paired,
    _therapist_phase,
    baseline_table,
    replication_row,
    run_replication,
    study_result,
    therapist_timing,
    variants_named,
)
from caresser_gym.studies.waits import session_waits, wait_measures
from caresser_gym.task.exercise import PA_NAMES, PA_TO_OUTCOME, Outcome
from caresser_gym.task.mdp import StateLayout

PAIR = {"n_mci": 1, "n_mild_dementia": 1}
TIMEOUT = 15.0


def _reference_waits(
    log: pd.DataFrame, probabilities, therapist_moments, model_moments, layout, n_levels
):
    """The wait measures the slow, obvious way: the log's seconds row by row (an offer is
    seen when the patient had not moved by its wait) and the states one by one."""
    seen = saved = agreed = 0
    previous = int(Outcome.CORRECT)
    for _, row in log.iterrows():
        level = int(row["assistance"].removeprefix("lev_"))
        moment = round(row["wait"] / (TIMEOUT / 3))
        state = layout.encode(int(row["token"]), int(row["attempt"]), previous)
        moved_before = row["reaction_time"] < row["wait"]
        seen += level > 0 and not moved_before
        saved += level > 0 and moved_before
        agreed += moment == therapist_moments[state]
        previous = int(PA_TO_OUTCOME[PA_NAMES.index(row["outcome"])])
    states = [s for s in range(layout.n_states) if layout.reachable[s] and s != layout.terminal]
    width = probabilities.shape[1]
    greedy_moment = [
        int(np.argmax(probabilities[s])) // n_levels if width > n_levels else 0 for s in states
    ]
    same = [m == therapist_moments[s] for m, s in zip(greedy_moment, states, strict=True)]
    as_model = [m == model_moments[s] for m, s in zip(greedy_moment, states, strict=True)]
    return {
        "wait_agreement": sum(same) / len(states),
        "wait_agreement_model": sum(as_model) / len(states),
        "wait_agreement_moves": agreed / len(log),
        "offers_seen": seen,
        "offers_saved": saved,
    }


@pytest.mark.parametrize("timed", [True, False])
def test_the_wait_measures_agree_with_a_loop_over_the_logs_seconds(timed):
    profile = default_patient()
    layout, n_levels = StateLayout(profile.max_attempts), profile.n_levels
    rng = np.random.default_rng(3)
    therapist_moments, model_moments = rng.integers(0, 3, (2, layout.n_states))
    levels = np.eye(n_levels)[rng.integers(0, n_levels, layout.n_states)]  # (S, L) greedy
    policy = timed_policy(levels, rng.integers(0, 3, layout.n_states)) if timed else levels
    mdp = build_mdp(profile, timing=timed)
    for episode in range(4):
        played = rollout(mdp.outcome_probs, policy, 1, np.random.default_rng(episode))
        log = played.to_log(np.random.default_rng(10 + episode), timeout=TIMEOUT, timing=timed)
        if not timed:
            log = log.assign(wait=0.0)  # the level-only robot offers at the start
        again = Episodes.from_log(
            log, n_levels=n_levels, max_attempts=layout.max_attempts, timing=True
        )
        got = session_waits(again, policy, therapist_moments, model_moments, layout, n_levels)
        want = _reference_waits(log, policy, therapist_moments, model_moments, layout, n_levels)
        assert got == pytest.approx(want)
        if not timed:
            assert got["offers_saved"] == 0


def test_wait_measures_pool_the_planned_offers():
    sessions = pd.DataFrame(
        {
            "wait_agreement": [1.0, 0.5],
            "wait_agreement_moves": [0.8, 0.4],
            "wait_agreement_model": [0.9, 0.7],
            "offers_seen": [3, 1],
            "offers_saved": [1, 0],
            "rating": [5.0, 4.0],
        }
    )
    m = wait_measures(sessions)
    assert m["share_offers_saved"] == pytest.approx(1 / 5)
    assert m["offers_saved"] == pytest.approx(0.5) and m["rating_mean"] == pytest.approx(4.5)
    none = wait_measures(sessions.assign(offers_seen=0, offers_saved=0))
    assert np.isnan(none["share_offers_saved"])


def test_the_paired_difference_is_scipys_paired_t_test():
    from scipy import stats

    a, b = np.array([1.0, 2.5, 2.0, 4.0]), np.array([0.5, 2.0, 2.5, 3.0])
    got = _paired(a, b, (0.0, np.inf))
    assert got["mean"] == pytest.approx(np.mean(a - b))
    assert got["p_value"] == pytest.approx(stats.ttest_rel(a, b).pvalue)
    half = stats.t.ppf(0.975, 3) * np.std(a - b, ddof=1) / 2
    assert got["ci_low"] == pytest.approx(np.mean(a - b) - half)
    assert _paired(a, np.full(4, np.nan), None)["p_value"] is None


@pytest.mark.slow  # JAX compiles the occupancy measures for both action counts (about 10 s)
def test_timed_visits_offered_now_are_the_level_policys_and_sum_to_the_attempts():
    profile = default_patient()
    table = profile.outcome_table
    layout = StateLayout(profile.max_attempts)
    levels = np.full((layout.n_states, profile.n_levels), 1.0 / profile.n_levels)
    now = np.zeros(layout.n_states, dtype=np.int64)
    # Two float32 computations of the same visits (the timed MDP has twice the actions): equal
    # to a few float32 ulps, not bit for bit (XLA's optimised programs differ by 1.9e-7).
    np.testing.assert_allclose(
        expected_visits(table, timed_policy(levels, now)),
        expected_visits(table, levels),
        rtol=1e-6,
    )
    waiting = timed_policy(levels, TimingRule().moments(table))
    visits = expected_visits(table, waiting)
    assert visits.sum() == pytest.approx(
        expected_attempts(build_mdp(profile, timing=True), waiting)
    )


def test_the_study_therapist_waits_only_with_a_timed_variant():
    assert therapist_timing(variants_named(["caresser", "frozen"]).values(), TINY) is None
    rule = therapist_timing(variants_named(["caresser", "timing"]).values(), TINY)
    assert rule == TimingRule()
    with pytest.raises(ValueError, match="world defined outside the package"):
        run_replication(0, world="mymodule:people", variants=["timing"], config=TINY, **PAIR)


def test_the_therapist_phase_waits_by_the_rule_on_the_true_chances():
    person = cohort_of("paper", 2, 1, 1)[1]
    rule = TimingRule()
    questionnaire, logs, _ = _therapist_phase(person, 2, 3, rule)
    level_only, plain, _ = _therapist_phase(person, 2, 3)
    assert questionnaire.to_dict() == level_only.to_dict()  # drawn first, the same stream
    for k, log in enumerate(logs, start=1):
        played = Episodes.from_log(
            log, n_levels=person.n_levels, max_attempts=person.layout.max_attempts
        )
        states = played.states[0, played.mask[0]]
        moments = rule.moments(person.outcome_table("therapist", k))
        np.testing.assert_allclose(log["wait"], moments[states] * TIMEOUT / 3)
    assert all("wait" not in log for log in plain)


@pytest.fixture(scope="module")
def paired_replication():
    with jax.enable_x64(True):
        return run_replication(
            5, world="paper", variants=["caresser", "timing"], config=TINY, **PAIR
        )


@pytest.mark.slow
def test_a_timing_replication_is_a_pure_function_of_its_seed(paired_replication):
    with jax.enable_x64(True):
        again = run_replication(
            5, world="paper", variants=["caresser", "timing"], config=TINY, **PAIR
        )
    pd.testing.assert_frame_equal(paired_replication.therapist, again.therapist)
    pd.testing.assert_frame_equal(paired_replication.sessions, again.sessions)
    for name, array in paired_replication.policies.items():
        np.testing.assert_array_equal(array, again.policies[name])


@pytest.mark.slow
def test_timing_meets_the_same_people_and_therapist_phase_as_caresser(paired_replication):
    s = paired_replication.sessions
    timed, level_only = s[s["variant"] == "timing"], s[s["variant"] == "caresser"]
    key = ["patient", "name", "group", "session"]
    pd.testing.assert_frame_equal(
        timed[key].reset_index(drop=True), level_only[key].reset_index(drop=True)
    )
    assert (level_only["offers_saved"] == 0).all()  # offered now: every offer is seen
    with jax.enable_x64(True):
        alone = run_replication(5, world="paper", variants=["timing"], config=TINY, **PAIR)
    # The therapist phase and timing's sessions do not depend on caresser being played.
    pd.testing.assert_frame_equal(alone.therapist, paired_replication.therapist)
    pd.testing.assert_frame_equal(alone.sessions, timed.reset_index(drop=True))
    row = replication_row(paired_replication)
    for variant in ("caresser", "timing"):
        for measure in ("wait_agreement", "offers_saved", "share_offers_saved", "rating_mean"):
            assert f"{variant}.{measure}" in row
    other = dict(row, **{"timing.offers_saved": row["timing.offers_saved"] + 1.0})
    study = study_result(
        pd.DataFrame([row, other]),
        variants=["caresser", "timing"],
        world="paper",
        config=TINY,
        n_mci=1,
        n_mild_dementia=1,
    )
    text = resources.files("caresser_gym").joinpath("data/study.schema.json").read_text()
    jsonschema.validate(study, json.loads(text))
    assert study["therapist_timing"] == {"fast": 0.25, "medium": 0.4}
    paired = study["variants"]["timing"]["difference_from_baseline"]["offers_saved"]
    want = row["timing.offers_saved"] - row["caresser.offers_saved"] + 0.5
    assert paired["mean"] == pytest.approx(want) and 0 <= paired["p_value"] <= 1
    assert "difference_from_baseline" not in study["variants"]["caresser"]
    table = baseline_table([study], ["offers_saved"])
    assert table["difference"].tolist() == ["timing - caresser"]


def test_the_table_option_prints_the_committed_timing_study_paired(capsys):
    from pathlib import Path

    from caresser_gym.cli import main

    folder = Path(__file__).resolve().parents[3] / "docs" / "study" / "timing" / "paper"
    study = json.loads((folder / "study.json").read_text())
    assert main(["study", "--out", str(folder), "--table"]) == 0
    text = capsys.readouterr().out
    assert "When to assist" in text and "| wait_agreement | - | " in text
    saved = study["variants"]["timing"]["difference_from_baseline"]["offers_saved"]
    assert f"| offers_saved | timing - caresser | {saved['mean']:+.3f} [" in text
    assert main(["study", "--out", str(folder), "--table", "--variants", "caresser"]) == 0
    assert "timing - caresser" not in capsys.readouterr().out  # only the variants asked for
