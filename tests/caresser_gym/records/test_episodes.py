"""Tests of caresser_gym.records.episodes: episode statistics against hand and loop counts, and
episodes as session logs."""

from __future__ import annotations

import numpy as np
import pytest
from references import (
    PA_STATES,
    SCRIPT,
    attempt_policy,
    scripted_episodes_by_hand,
    scripted_outcome_probs,
)

from caresser_gym.patients.profile import default_patient
from caresser_gym.records.episodes import Episodes
from caresser_gym.records.logs import validate_log
from caresser_gym.sim.goal import Tracker, rollout, simulate
from caresser_gym.task.mdp import StateLayout


@pytest.fixture
def scripted_episodes() -> Episodes:
    return scripted_episodes_by_hand(3, n_levels=4)


def profile_tables(name: str):
    from caresser_gym.bn.inference import patient_outcome_table, therapist_level_table

    profile = default_patient()
    return patient_outcome_table(profile.patient), therapist_level_table(profile.therapist)


def test_episode_statistics_match_a_hand_count(scripted_episodes):
    ep = scripted_episodes
    # 12 moves; wrong: 4 on token 0, 1 on token 2, 1 on token 4; timeouts on tokens 1 and 4;
    # the therapist placed token 0.
    np.testing.assert_array_equal(ep.attempts, [12] * 3)
    np.testing.assert_array_equal(ep.mistakes, [6] * 3)
    np.testing.assert_array_equal(ep.timeouts, [2] * 3)
    np.testing.assert_array_equal(ep.tokens_by_therapist, [1] * 3)
    # Levels (attempt - 1): 0 at moves 1, 5, 7, 9, 10; 1 at 2, 6, 8, 11; 2 at 3, 12; 3 at 4.
    np.testing.assert_array_equal(ep.level_counts, [[5, 4, 2, 1]] * 3)
    assert ep.n_episodes == 3


def test_episode_statistics_match_a_loop_count_on_a_random_rollout():
    outcomes, levels = profile_tables("default")
    ep = simulate(outcomes, levels, 6, np.random.default_rng(4), mode=Tracker.HELP, epsilon=0.5)
    for e in range(6):
        attempts = mistakes = timeouts = therapist = 0
        counts = [0] * 7
        for t in range(20):
            if not ep.mask[e, t]:
                continue
            attempts += 1
            pa = int(ep.patient_actions[e, t])
            mistakes += pa in (3, 4, 5)
            timeouts += pa == 6
            therapist += bool(ep.therapist_placed[e, t])
            counts[int(ep.actions[e, t])] += 1
        assert (ep.attempts[e], ep.mistakes[e], ep.timeouts[e], ep.tokens_by_therapist[e]) == (
            attempts,
            mistakes,
            timeouts,
            therapist,
        )
        assert ep.level_counts[e].tolist() == counts


def test_episodes_to_log_validates_and_records_every_move():
    outcomes, levels = profile_tables("default")
    ep = simulate(outcomes, levels, 40, np.random.default_rng(5), mode=Tracker.HELP)
    log = ep.to_log(np.random.default_rng(0), first_session=3)
    validate_log(log, n_levels=7, max_attempts=4)
    assert len(log) == ep.mask.sum()
    assert sorted(set(log["session"])) == list(range(3, 43))
    layout = StateLayout()
    e, t = np.nonzero(ep.mask)
    np.testing.assert_array_equal(log["step"], t)
    np.testing.assert_array_equal(log["token"], layout.tokens[ep.states[e, t]])
    np.testing.assert_array_equal(log["attempt"], layout.attempt[ep.states[e, t]])
    np.testing.assert_array_equal(log["assistance"], [f"lev_{a}" for a in ep.actions[e, t]])
    np.testing.assert_array_equal(log["outcome"], [PA_STATES[p] for p in ep.patient_actions[e, t]])


@pytest.mark.parametrize("timeout", [15.0, 9.0])
def test_episodes_to_log_reaction_times_fall_in_their_bins(timeout):
    outcomes, levels = profile_tables("default")
    ep = simulate(outcomes, levels, 300, np.random.default_rng(6))
    log = ep.to_log(np.random.default_rng(1), timeout=timeout)
    third = timeout / 3
    bounds = {"fast": (0.0, third), "medium": (third, 2 * third), "slow": (2 * third, timeout)}
    rt, elapsed = log["reaction_time"].to_numpy(), log["elapsed_time"].to_numpy()
    for name, (low, high) in bounds.items():
        rows = log["outcome"].str.endswith(name).to_numpy()
        assert rows.sum() > 0, name
        assert np.all((rt[rows] >= low) & (rt[rows] < high)), name
    timeouts = (log["outcome"] == "timeout").to_numpy()
    assert timeouts.sum() > 0
    assert np.all(rt[timeouts] == timeout) and np.all(elapsed[timeouts] == 0.0)
    assert np.all((elapsed[~timeouts] >= 1.0) & (elapsed[~timeouts] <= 4.0))
    # Times are logged to the millisecond.
    np.testing.assert_allclose(rt * 1000, np.round(rt * 1000), atol=1e-6)


def test_episodes_to_log_is_reproducible_from_its_generator(scripted_episodes):
    first = scripted_episodes.to_log(np.random.default_rng(9))
    again = scripted_episodes.to_log(np.random.default_rng(9))
    assert first.equals(again)
    assert len(first) == 36


def test_concatenate_joins_episodes_and_rejects_other_shapes(scripted_episodes):
    joined = scripted_episodes.concatenate(scripted_episodes)
    assert joined.n_episodes == 6 and joined.n_levels == 4
    np.testing.assert_array_equal(joined.level_counts, [[5, 4, 2, 1]] * 6)
    other = rollout(
        scripted_outcome_probs(SCRIPT, n_levels=3), attempt_policy(3), 1, np.random.default_rng(0)
    )
    with pytest.raises(ValueError, match="cannot concatenate episodes of different shapes"):
        scripted_episodes.concatenate(other)
