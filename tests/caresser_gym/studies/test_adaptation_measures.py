"""The exercise-adaptation measures (caresser_gym.studies.adaptation) against plain loops."""

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats as st

from caresser_gym.studies.adaptation import (
    adaptation_measures,
    exercises_played,
    paired_differences,
)


def tables(seed=0, replications=4):
    rng = np.random.default_rng(seed)
    therapist, sessions = [], []
    for r in range(replications):
        for p, group in enumerate(["mci", "mild_dementia", "mild_dementia"]):
            for _ in range(3):
                therapist.append(
                    {"replication": r, "patient": p, "attempts": int(rng.integers(5, 14))}
                )
            for variant in ("caresser", "adapt"):
                for k in range(1, 5):
                    row = {
                        "replication": r,
                        "variant": variant,
                        "patient": p,
                        "group": group,
                        "session": k,
                        "attempts": int(rng.integers(5, 14)),
                        "rating": float(rng.integers(1, 6)),
                    }
                    if variant == "adapt":
                        row["exercise"] = "a/3" if k == 1 or rng.random() < 0.5 else "b/3"
                    sessions.append(row)
    return pd.DataFrame(therapist), pd.DataFrame(sessions)


def slow_measures(therapist, sessions, replication, variant, threshold):
    t = [r for r in therapist.to_dict("records") if r["replication"] == replication]
    s = [
        r
        for r in sessions.to_dict("records")
        if r["replication"] == replication and r["variant"] == variant
    ]
    patients = sorted({r["patient"] for r in s})
    m_s = {p: np.mean([r["attempts"] for r in t if r["patient"] == p]) for p in patients}
    sds = [np.std([r["attempts"] for r in s if r["patient"] == p], ddof=1) for p in patients]
    gaps = [abs(r["attempts"] - m_s[r["patient"]]) for r in s]
    firsts = {r["patient"]: r.get("exercise") for r in s if r["session"] == 1}
    moved = [
        isinstance(r.get("exercise"), str) and r["exercise"] != firsts[r["patient"]] for r in s
    ]
    return {
        "robot_sd": np.mean(sds),
        "near_target": np.mean([g <= threshold for g in gaps]),
        "mean_gap": np.mean(gaps),
        "attempts": np.mean([r["attempts"] for r in s]),
        "rating": np.mean([r["rating"] for r in s]),
        "moved": np.mean(moved),
    }


@pytest.mark.parametrize("threshold", [0.0, 1.0, 2.5])
def test_the_measures_match_plain_loops(threshold):
    therapist, sessions = tables()
    got = adaptation_measures(therapist, sessions, threshold=threshold)
    assert len(got) == 8
    for row in got.to_dict("records"):
        expected = slow_measures(therapist, sessions, row["replication"], row["variant"], threshold)
        for name, value in expected.items():
            assert row[name] == pytest.approx(value), name
    assert (got.loc[got.variant == "caresser", "moved"] == 0).all()
    assert "robot_sd_mild_dementia" in got and "near_target_mci" in got


def test_paired_differences_are_the_paired_t_test_over_replications():
    therapist, sessions = tables(1, replications=6)
    measures = adaptation_measures(therapist, sessions)
    table = paired_differences(measures, names=["robot_sd", "rating"]).set_index("measure")
    a = measures[measures.variant == "adapt"].sort_values("replication")["robot_sd"].to_numpy()
    b = measures[measures.variant == "caresser"].sort_values("replication")["robot_sd"].to_numpy()
    row = table.loc["robot_sd"]
    assert row["difference"] == pytest.approx((a - b).mean())
    assert row["p"] == pytest.approx(st.ttest_rel(a, b).pvalue)
    half = st.t.ppf(0.975, len(a) - 1) * (a - b).std(ddof=1) / math.sqrt(len(a))
    assert row["ci_high"] - row["difference"] == pytest.approx(half)
    assert row["n"] == 6 and row["baseline"] == pytest.approx(b.mean())


def test_a_variant_missing_from_a_replication_is_named():
    therapist, sessions = tables()
    measures = adaptation_measures(therapist, sessions)
    with pytest.raises(ValueError, match="must both be in every replication"):
        paired_differences(measures.drop(index=0), variant="caresser", baseline="adapt")


def test_exercises_played_counts_sessions_per_group():
    _, sessions = tables()
    counts = exercises_played(sessions)
    assert counts[["S1", "S2", "S3", "S4"]].to_numpy().sum() == (sessions.variant == "adapt").sum()
    assert counts.loc[counts.exercise == "a/3", "S1"].sum() == 4 * 3
    with pytest.raises(ValueError, match="records no exercise"):
        exercises_played(sessions, "caresser")


def test_the_report_prints_the_paired_table_and_the_exercises_played(tmp_path):
    from caresser_gym.studies.adaptation import report

    therapist, sessions = tables(2)
    therapist.to_csv(tmp_path / "therapist.csv", index=False)
    sessions.to_csv(tmp_path / "sessions.csv", index=False)
    text = report(tmp_path)
    assert "| measure | caresser | adapt | adapt - caresser | 95% CI | p | n |" in text
    assert "| robot_sd |" in text and "| near_target_mci |" in text
    assert "| mci | a/3 |" in text
