"""Tests of caresser_gym.loop.reshaping: the difference of two policies by hand, and how far
help and challenge move the greedy and the MCE policy."""

from __future__ import annotations

import numpy as np
import pytest
from references import helpful_patient

from caresser_gym.bn.inference import patient_outcome_table, therapist_level_table
from caresser_gym.learning.policy import LearningConfig
from caresser_gym.loop.reshaping import policy_difference, reshaping_effect
from caresser_gym.task.mdp import ExerciseMDP


@pytest.fixture(scope="module")
def tables():
    patient, therapist = helpful_patient()
    return patient_outcome_table(patient), therapist_level_table(therapist)


def test_policy_difference_by_hand(tables):
    mdp = ExerciseMDP.from_outcome_table(tables[0])
    neutral, reshaped = np.eye(7)[np.full(61, 3)], np.eye(7)[np.full(61, 4)]
    reshaped[0] = neutral[0]  # state 0, the start, is reachable: one state keeps its level
    effect = policy_difference(mdp, neutral, reshaped)
    reachable = int(mdp.layout.reachable.sum())
    assert effect.changed_states == reachable - 1
    assert effect.level_shift == pytest.approx((reachable - 1) / reachable)
    assert effect.total_variation == pytest.approx((reachable - 1) / reachable)
    # The helpful patient mostly succeeds from lev_4 on: fewer attempts with more help.
    assert effect.attempts_change < -5


def test_the_mce_policy_moves_by_about_epsilon_where_the_greedy_one_does_not(tables):
    # The helpful patient's therapist always prefers lev_3. Challenge at epsilon 0.3 leaves the
    # greedy policy's level everywhere (lev_3 is still the demonstrator's mode) and moves the
    # MCE policy's expected level by about -0.3; help moves it by about +0.3.
    greedy = reshaping_effect(*tables, "challenge", 0.3, np.random.default_rng(0))
    assert greedy.changed_states == 0 and greedy.level_shift == 0.0
    mce = LearningConfig(policy="mce")
    challenge = reshaping_effect(*tables, "challenge", 0.3, np.random.default_rng(0), learning=mce)
    help_ = reshaping_effect(*tables, "help", 0.3, np.random.default_rng(0), learning=mce)
    assert challenge.level_shift == pytest.approx(-0.3, abs=0.08)
    assert help_.level_shift == pytest.approx(0.3, abs=0.08) and help_.attempts_change < -2
    floor = reshaping_effect(*tables, "help", 0.0, np.random.default_rng(0), learning=mce)
    assert floor.changed_states == 0 and abs(floor.level_shift) < 0.02
    past_half = reshaping_effect(*tables, "challenge", 0.7, np.random.default_rng(0))
    assert past_half.changed_states >= 40 and past_half.level_shift == pytest.approx(-1.0)
    with pytest.raises(ValueError, match="mode must be 'help' or 'challenge'"):
        reshaping_effect(*tables, "neutral", 0.3, np.random.default_rng(0))
