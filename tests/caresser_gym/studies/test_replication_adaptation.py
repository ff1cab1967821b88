"""The study's ``adapt`` variant (exercise adaptation), paired with ``caresser`` on the same
people and streams."""

import numpy as np
import pandas as pd
import pytest
from budgets import TINY

from caresser_gym.studies.replication import VARIANTS, run_replication

pytestmark = pytest.mark.usefixtures("float64")


@pytest.fixture(scope="module")
def tables():
    return run_replication(
        3, world="paper", variants=["caresser", "adapt"], config=TINY, n_mci=2, n_mild_dementia=3
    )


def test_the_adapt_variant_is_the_papers_loop_with_exercise_adaptation():
    config = VARIANTS["adapt"].config(TINY)
    assert config.adaptation is not None and VARIANTS["caresser"].config(TINY).adaptation is None
    steep = VARIANTS["adapt-steep"].config(TINY).adaptation.response
    assert (steep.per_step, steep.per_digit) == (0.5, 1.0)


def test_both_variants_meet_the_same_people_and_play_their_first_session_alike(tables):
    s = tables.sessions
    fixed = s[s["variant"] == "caresser"].reset_index(drop=True)
    adapt = s[s["variant"] == "adapt"].reset_index(drop=True)
    assert fixed[["patient", "session", "name"]].equals(adapt[["patient", "session", "name"]])
    # session 1 plays the patient's own exercise with the same policy and streams
    first = ["attempts", "mistakes", "timeouts", "rating", "mean_level"]
    pd.testing.assert_frame_equal(
        fixed.loc[fixed.session == 1, first], adapt.loc[adapt.session == 1, first]
    )
    own = {"mci": "sort_sum_descending/4", "mild_dementia": "sort_descending_odd/3"}
    assert (
        adapt.loc[adapt.session == 1, "exercise"] == adapt.loc[adapt.session == 1, "group"].map(own)
    ).all()


def test_the_exercise_moves_at_most_one_step_and_one_digit_between_sessions(tables):
    s = tables.sessions
    adapt = s[s["variant"] == "adapt"].sort_values(["patient", "session"])
    for _, patient in adapt.groupby("patient"):
        assert np.all(np.abs(np.diff(patient["exercise_step"])) <= 1)
        assert np.all(np.abs(np.diff(patient["digits"])) <= 1)
        assert (
            patient["digits"].between(2, 4).all() and patient["exercise_step"].between(0, 7).all()
        )
    assert "exercise" not in s[s["variant"] == "caresser"].dropna(axis=1, how="all")
