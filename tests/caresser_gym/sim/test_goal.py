"""Tests of caresser_gym.sim.goal: the performance tracker, the GOAL therapist, rollouts and the
validation loop of Sect. 5.2.

Hand counts come from a scripted patient (``references.scripted_outcome_probs``) whose every
move is fixed, so the episode can be written out move by move below.
"""

from __future__ import annotations

import numpy as np
import pytest
from references import (
    SCRIPT,
    SCRIPTED_MOVES,
    attempt_policy,
    helpful_patient,
    random_networks,
    reachable_states,
    scripted_episodes_by_hand,
    scripted_outcome_probs,
)

from caresser_gym.bn.inference import patient_outcome_table, therapist_level_table
from caresser_gym.bn.questionnaire import Questionnaire, questionnaire_cpds
from caresser_gym.patients.profile import default_patient, random_profile
from caresser_gym.records.episodes import Episodes
from caresser_gym.sim.goal import (
    EpisodesWithin,
    GoalConfig,
    MeanWithin,
    Tracker,
    Verdict,
    rollout,
    run_goal,
    simulate,
    therapist_policy,
    tracker_mode,
    validated_goal,
)
from caresser_gym.task.mdp import StateLayout, outcome_probabilities

# --- the performance tracker ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("current", "expected"),
    [
        (10.0, Tracker.NEUTRAL),
        (8.0, Tracker.NEUTRAL),  # |m_s - c_s| = thr: still neutral (boundary)
        (12.0, Tracker.NEUTRAL),
        (7.999, Tracker.CHALLENGE),  # fewer attempts than m_s - thr: better, challenge
        (5.0, Tracker.CHALLENGE),
        (12.001, Tracker.HELP),  # more attempts than m_s + thr: worse, help
        (20.0, Tracker.HELP),
    ],
)
def test_tracker_mode_compares_the_current_score_with_the_average(current, expected):
    assert tracker_mode(10.0, current, 2.0) is expected


def test_tracker_mode_with_zero_threshold_is_neutral_only_on_equality():
    assert tracker_mode(9.0, 9.0, 0.0) is Tracker.NEUTRAL
    assert tracker_mode(9.0, 9.5, 0.0) is Tracker.HELP
    assert tracker_mode(9.0, 8.5, 0.0) is Tracker.CHALLENGE


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((10.0, 9.0, -0.5), "threshold must be >= 0, got -0.5"),
        ((10.0, 9.0, float("nan")), "threshold must be >= 0, got nan"),
        ((float("nan"), 9.0, 1.0), "mean_score must be a finite number of attempts, got nan"),
        ((10.0, float("inf"), 1.0), "current_score must be a finite number of attempts, got inf"),
    ],
)
def test_tracker_mode_rejects_bad_numbers(args, message):
    with pytest.raises(ValueError, match=message):
        tracker_mode(*args)


# --- the GOAL therapist ---------------------------------------------------------------------


def peaked_level_table(best: np.ndarray, n_levels: int) -> np.ndarray:
    """(3, K, L) P(TAB | ES, ATT) with 0.5 on ``best[es, att]`` and the rest spread evenly."""
    table = np.full((*best.shape, n_levels), 0.5 / (n_levels - 1))
    es, att = np.indices(best.shape)
    table[es, att, best] = 0.5
    return table


BEST = np.array([[0, 1, 2, 6], [1, 2, 3, 6], [0, 3, 5, 6]])  # (ES, ATT) -> most likely level


def test_neutral_therapist_takes_the_most_likely_level():
    policy = therapist_policy(peaked_level_table(BEST, 7), Tracker.NEUTRAL, epsilon=0.3)
    layout = StateLayout()
    assert policy.shape == (61, 7)
    for s in range(60):
        expected = np.eye(7)[BEST[layout.es[s], layout.attempt[s] - 1]]
        np.testing.assert_array_equal(policy[s], expected)
    np.testing.assert_array_equal(policy[60], np.eye(7)[0])


@pytest.mark.parametrize(("mode", "shift"), [(Tracker.HELP, 1), (Tracker.CHALLENGE, -1)])
def test_help_and_challenge_move_the_level_by_one_with_probability_epsilon(mode, shift):
    policy = therapist_policy(peaked_level_table(BEST, 7), mode, epsilon=0.3)
    layout = StateLayout()
    for s in range(60):
        best = BEST[layout.es[s], layout.attempt[s] - 1]
        expected = np.zeros(7)
        moved = min(max(best + shift, 0), 6)
        expected[best] += 0.7
        expected[moved] += 0.3  # clipped at the ends: all mass stays on the best level
        np.testing.assert_allclose(policy[s], expected, atol=1e-15)
    np.testing.assert_allclose(policy.sum(axis=1), 1.0, atol=1e-15)


@pytest.mark.parametrize("epsilon", [-0.1, 1.5, float("nan")])
def test_therapist_policy_rejects_epsilon_out_of_range(epsilon):
    with pytest.raises(ValueError, match="epsilon must be in"):
        therapist_policy(peaked_level_table(BEST, 7), Tracker.HELP, epsilon)


def profile_tables(name: str):
    profile = default_patient() if name == "default" else random_profile(3)
    return patient_outcome_table(profile.patient), therapist_level_table(profile.therapist)


@pytest.mark.parametrize("patient", ["default", "random"])
def test_help_and_challenge_shift_the_policy_level_in_every_state(patient):
    _, levels = profile_tables(patient)
    expected = {m: therapist_policy(levels, m, 0.3) @ np.arange(7) for m in Tracker}
    live = reachable_states()
    help_gain = expected[Tracker.HELP][live] - expected[Tracker.NEUTRAL][live]
    challenge_gain = expected[Tracker.CHALLENGE][live] - expected[Tracker.NEUTRAL][live]
    assert np.all(help_gain >= 0) and help_gain.max() > 0
    assert np.all(challenge_gain <= 0) and challenge_gain.min() < 0


@pytest.mark.parametrize("patient", ["default", "random"])
def test_help_and_challenge_shift_the_simulated_assistance_levels(patient):
    outcomes, levels = profile_tables(patient)
    best = levels.argmax(axis=-1)  # (3, K): the neutral level
    layout = StateLayout()
    mean_level, shifts = {}, {}
    for mode in Tracker:
        episodes = simulate(
            outcomes, levels, 3000, np.random.default_rng(1), mode=mode, epsilon=0.3
        )
        counts = episodes.level_counts.sum(axis=0)  # (L,)
        mean_level[mode] = counts @ np.arange(7) / counts.sum()
        s = episodes.states[episodes.mask]
        neutral = best[layout.es[s], layout.attempt[s] - 1]
        shifts[mode] = episodes.actions[episodes.mask] - neutral
        unclipped = (neutral < 6) if mode is Tracker.HELP else (neutral > 0)
        shifts[mode, "free"] = shifts[mode][unclipped]
    assert mean_level[Tracker.HELP] > mean_level[Tracker.NEUTRAL] > mean_level[Tracker.CHALLENGE]
    assert set(np.unique(shifts[Tracker.NEUTRAL])) == {0}
    assert set(np.unique(shifts[Tracker.HELP])) == {0, 1}
    assert set(np.unique(shifts[Tracker.CHALLENGE])) == {-1, 0}
    # Where the level can move, it moves with probability epsilon (binomial, 5 sigma).
    for mode in (Tracker.HELP, Tracker.CHALLENGE):
        moved = np.abs(shifts[mode, "free"])
        n = len(moved)
        assert abs(moved.mean() - 0.3) < 5 * np.sqrt(0.3 * 0.7 / n), (mode, moved.mean(), n)


# --- rollouts -------------------------------------------------------------------------------

# A scripted patient: (tokens, attempt) -> PA. Token 0 fails four times (the therapist
# places it), token 1 times out then succeeds, token 2 fails once, token 3 is right away,
# token 4 fails, times out, then succeeds.
# The moves written out: (state before, level = attempt - 1, PA, state after).


@pytest.fixture
def scripted_episodes() -> Episodes:
    return rollout(
        scripted_outcome_probs(SCRIPT, n_levels=4), attempt_policy(4), 3, np.random.default_rng(0)
    )


def test_scripted_rollout_plays_the_moves_written_out(scripted_episodes):
    ep = scripted_episodes
    by_hand = scripted_episodes_by_hand(3, n_levels=4)
    for got, expected in zip(ep, by_hand, strict=True):
        np.testing.assert_array_equal(got, expected)
    assert ep.states.shape == (3, 20)
    n = len(SCRIPTED_MOVES)
    for e in range(3):
        got = list(
            zip(
                ep.states[e, :n],
                ep.actions[e, :n],
                ep.patient_actions[e, :n],
                ep.next_states[e, :n],
                strict=True,
            )
        )
        assert [tuple(int(v) for v in move) for move in got] == SCRIPTED_MOVES
    therapist = np.zeros(20, dtype=bool)
    therapist[3] = True
    np.testing.assert_array_equal(ep.therapist_placed, np.tile(therapist, (3, 1)))


def test_scripted_rollout_pads_after_the_end(scripted_episodes):
    ep = scripted_episodes
    assert ep.mask[:, :12].all() and not ep.mask[:, 12:].any()
    assert np.all(ep.states[:, 12:] == 60) and np.all(ep.next_states[:, 12:] == 60)
    assert np.all(ep.actions[:, 12:] == 0) and np.all(ep.patient_actions[:, 12:] == -1)


def test_rollout_chains_states_and_stays_within_the_horizon():
    outcomes, levels = profile_tables("random")
    ep = simulate(outcomes, levels, 500, np.random.default_rng(2), mode=Tracker.CHALLENGE)
    assert np.all(ep.states[:, 0] == 0)
    # Each move starts where the previous one ended; every episode reaches the terminal state.
    np.testing.assert_array_equal(
        ep.states[:, 1:][ep.mask[:, 1:]], ep.next_states[:, :-1][ep.mask[:, 1:]]
    )
    last = ep.attempts - 1
    assert np.all(ep.next_states[np.arange(500), last] == 60)
    assert ep.attempts.min() >= 5 and ep.attempts.max() <= 20


def test_patient_argmax_makes_every_episode_identical():
    outcomes, levels = profile_tables("default")
    ep = simulate(outcomes, levels, 50, np.random.default_rng(0), patient_argmax=True)
    for field in ("states", "actions", "patient_actions", "mask"):
        array = getattr(ep, field)
        assert np.all(array == array[0]), field
    probs = outcome_probabilities(StateLayout(), outcomes)
    real = ep.mask[0]
    np.testing.assert_array_equal(
        ep.patient_actions[0, real], probs[ep.states[0, real], ep.actions[0, real]].argmax(axis=-1)
    )


def test_the_same_seed_gives_identical_episodes_and_other_seeds_differ():
    outcomes, levels = profile_tables("default")

    def run(seed):
        return simulate(outcomes, levels, 200, np.random.default_rng(seed), mode=Tracker.HELP)

    first, again, other = run(7), run(7), run(8)
    for field in Episodes._fields[:-1]:
        np.testing.assert_array_equal(getattr(first, field), getattr(again, field))
    assert not np.array_equal(first.patient_actions, other.patient_actions)


def test_run_goal_equals_simulate_on_the_compiled_tables():
    profile = default_patient()
    config = GoalConfig(epochs=2, runs=10, epsilon=0.4, mode="challenge")
    got = run_goal(profile.patient, profile.therapist, config, np.random.default_rng(3))
    outcomes, levels = profile_tables("default")
    expected = simulate(
        outcomes, levels, 20, np.random.default_rng(3), mode=Tracker.CHALLENGE, epsilon=0.4
    )
    assert got.n_episodes == 20
    for field in Episodes._fields[:-1]:
        np.testing.assert_array_equal(getattr(got, field), getattr(expected, field))


def test_run_goal_rejects_networks_of_different_sizes():
    patient, _ = random_networks(0, n_levels=7)
    _, therapist = random_networks(0, n_levels=5)
    with pytest.raises(
        ValueError, match=r"patient \(L=7, K=4\) and therapist \(L=5, K=4\) networks disagree"
    ):
        run_goal(patient, therapist, GoalConfig(), np.random.default_rng(0))


def test_simulate_rejects_a_level_table_of_the_wrong_shape():
    outcomes, _ = profile_tables("default")
    with pytest.raises(
        ValueError, match=r"level_table must have shape \(3, 4, 7\), got \(3, 4, 5\)"
    ):
        simulate(outcomes, np.full((3, 4, 5), 0.2), 10, np.random.default_rng(0))


@pytest.mark.parametrize(
    ("policy", "message"),
    [
        (np.full((61, 3), 1 / 3), r"policy must have shape \(61, 4\), got \(61, 3\)"),
        (np.full((36, 4), 0.25), r"policy must have shape \(61, 4\), got \(36, 4\)"),
        (np.full((61, 4), 0.3), "policy rows must be probability distributions"),
        (np.tile([1.5, -0.5, 0.0, 0.0], (61, 1)), "policy rows must be probability distributions"),
    ],
)
def test_rollout_rejects_bad_policies(policy, message):
    probs = scripted_outcome_probs(SCRIPT, n_levels=4)
    with pytest.raises(ValueError, match=message):
        rollout(probs, policy, 5, np.random.default_rng(0))


@pytest.mark.parametrize("n_episodes", [0, -3, True, 2.0])
def test_rollout_rejects_a_bad_episode_count(n_episodes):
    probs = scripted_outcome_probs(SCRIPT, n_levels=4)
    with pytest.raises(ValueError, match="n_episodes must be a positive int"):
        rollout(probs, attempt_policy(4), n_episodes, np.random.default_rng(0))


def test_rollout_rejects_outcome_probabilities_of_an_impossible_state_count():
    with pytest.raises(ValueError, match="outcome_probs has 37 states, not a valid 15K \\+ 1"):
        rollout(np.full((37, 4, 7), 1 / 7), np.full((37, 4), 0.25), 5, np.random.default_rng(0))


def test_goal_config_defaults_and_validation():
    config = GoalConfig()
    assert (config.epochs, config.runs, config.n_episodes) == (5, 50, 250)
    assert config.mode is Tracker.NEUTRAL
    assert GoalConfig(mode="help").mode is Tracker.HELP
    with pytest.raises(ValueError, match="epochs must be a positive int, got 0"):
        GoalConfig(epochs=0)
    with pytest.raises(ValueError, match="runs must be a positive int, got True"):
        GoalConfig(runs=True)
    with pytest.raises(ValueError, match=r"epsilon must be in \[0, 1\], got 1\.5"):
        GoalConfig(epsilon=1.5)
    with pytest.raises(ValueError, match="'sideways' is not a valid Tracker"):
        GoalConfig(mode="sideways")


# --- the validation loop --------------------------------------------------------------------


def unhelpful_patient():
    """The helpful patient with the levels' effect reversed: more assistance, more failures.
    Help then raises the score, the opposite of what the tracker expects (Sect. 9.2)."""
    questionnaire = Questionnaire(
        correct_at_attempt=[3, 3, 3, 3],
        correct_at_state=[3, 3, 3],
        correct_after_level=[4.5, 4.5, 4.5, 4.5, 0.5, 0.5, 0.5],
        offer_level=[[0, 1, 3, 5, 3, 1, 0]] * 4,
    )
    return questionnaire_cpds(questionnaire)


def assert_consistent_report(report, episodes=None, *, max_retries=8, n_episodes=250):
    """What any run of the validation loop must report, whatever order it searches in: each
    try's epsilon in [0, 1] (none twice), its meeting count and its mean score possible, no
    more runs than allowed, the returned epsilon one that was tried, success exactly when some
    run met the target, and the returned episodes those of the best run."""
    tries = list(report.tries)
    epsilons = [eps for eps, _, _ in tries]
    assert 1 <= len(tries) <= max_retries + 1
    assert len(set(epsilons)) == len(epsilons)
    for eps, meeting, mean in tries:
        assert 0.0 <= eps <= 1.0 and 0 <= meeting <= n_episodes and 5 <= mean <= 20
    best = max(meeting for _, meeting, _ in tries)
    assert report.success == (best >= report.min_episodes)
    if episodes is not None:
        meeting = int(np.sum(np.abs(episodes.attempts - report.target) <= report.threshold))
        assert meeting == best
        assert (report.epsilon, meeting) in {(e, m) for e, m, _ in tries}


def test_validation_loop_reaches_a_reachable_target_in_challenge_mode():
    # On the default patient about half of the episodes score 13 +/- 2 at epsilon 0.3 and
    # clearly more with full challenge, so 150 of 250 fails first and succeeds later.
    profile = default_patient()
    episodes, report = validated_goal(
        profile.patient,
        profile.therapist,
        GoalConfig(mode=Tracker.CHALLENGE),
        np.random.default_rng(0),
        target=13.0,
        threshold=2.0,
        min_episodes=150,
    )
    assert report.success
    meeting = int(np.sum(np.abs(episodes.attempts - 13.0) <= 2.0))
    assert meeting >= 150
    assert len(report.tries) > 1 and report.epsilon > report.tries[0][0]  # more challenge
    assert_consistent_report(report, episodes)
    assert report.message.startswith("GOAL met the expected score 13 +/- 2 in")
    assert "needed 150" in report.message


def test_validation_loop_reaches_a_reachable_target_in_help_mode():
    # About 10% of the episodes score 7 +/- 1 at epsilon 0.3 and most do near epsilon 1.
    patient, therapist = helpful_patient()
    episodes, report = validated_goal(
        patient,
        therapist,
        GoalConfig(mode="help"),
        np.random.default_rng(0),
        target=7.0,
        threshold=1.0,
        min_episodes=110,
    )
    assert report.success
    assert np.sum(np.abs(episodes.attempts - 7.0) <= 1.0) >= 110
    assert report.tries[0][2] > 7.0 and report.epsilon > 0.3
    assert_consistent_report(report, episodes)


def test_validation_loop_finds_the_target_when_help_raises_the_score():
    # Reshaping works the "wrong" way for this patient; the search does not assume a
    # direction, so it still brackets and meets a target above the starting score.
    patient, therapist = unhelpful_patient()
    start = validated_goal(
        patient,
        therapist,
        GoalConfig(mode="help"),
        np.random.default_rng(0),
        target=5.0,
        threshold=0.0,
        min_episodes=250,
        max_retries=0,
    )[1].tries[0][2]
    target = start + 3.0
    _, report = validated_goal(
        patient,
        therapist,
        GoalConfig(mode="help"),
        np.random.default_rng(1),
        target=target,
        threshold=1.5,
        min_episodes=100,
    )
    assert report.success, report.message
    assert report.epsilon > 0.3
    assert_consistent_report(report)


def test_validation_loop_lowers_epsilon_when_help_overshoots():
    patient, therapist = helpful_patient()
    _, report = validated_goal(
        patient,
        therapist,
        GoalConfig(mode="help", epsilon=0.9),
        np.random.default_rng(0),
        target=9.0,
        threshold=1.0,
        min_episodes=200,
    )
    assert report.tries[0][2] < 9.0  # too much help: the score is below the target
    assert report.epsilon < 0.9
    assert_consistent_report(report)


def test_validation_loop_reports_a_target_no_exercise_can_score():
    profile = default_patient()
    episodes, report = validated_goal(
        profile.patient,
        profile.therapist,
        GoalConfig(mode="challenge"),
        np.random.default_rng(0),
        target=30.0,
        threshold=1.0,
        min_episodes=10,
        max_retries=5,
    )
    assert not report.success
    # Before giving up it tried both extremes, the most and the least reshaping.
    assert {1.0, 0.0} <= {eps for eps, _, _ in report.tries}
    assert_consistent_report(report, episodes, max_retries=5)
    assert "could not reach the expected score 30 +/- 1" in report.message
    assert "takes 5 to 20 attempts" in report.message and "challenge mode" in report.message


def test_validation_loop_reports_a_target_that_reshaping_cannot_reach():
    # 19 attempts is a possible score, but no epsilon brings the mean of this patient there.
    profile = default_patient()
    _, report = validated_goal(
        profile.patient,
        profile.therapist,
        GoalConfig(mode="challenge"),
        np.random.default_rng(0),
        target=19.0,
        threshold=0.5,
        min_episodes=100,
    )
    assert not report.success
    assert {1.0, 0.0} <= {eps for eps, _, _ in report.tries}
    assert_consistent_report(report)
    assert "in 100 of 250 episodes in challenge mode" in report.message
    assert "mean scores tried" in report.message and "cannot move" in report.message


def test_validation_loop_stops_when_the_bracket_closes():
    patient, therapist = helpful_patient()
    _, report = validated_goal(
        patient,
        therapist,
        GoalConfig(mode="help"),
        np.random.default_rng(0),
        target=7.0,
        threshold=0.0,
        min_episodes=250,  # essentially never met
        max_retries=100,
    )
    assert not report.success
    assert len(report.tries) < 20  # the bracket is below 1e-3 long before 100 retries
    assert_consistent_report(report, max_retries=100)


def test_validation_loop_runs_neutral_mode_once():
    profile = default_patient()
    for target in (9.5, 19.0):  # reachable or not, epsilon cannot change anything
        _, report = validated_goal(
            profile.patient,
            profile.therapist,
            GoalConfig(mode="neutral"),
            np.random.default_rng(0),
            target=target,
            threshold=0.5,
            min_episodes=200,
        )
        assert len(report.tries) == 1
        assert report.epsilon == 0.0
    assert not report.success and "neutral mode" in report.message


def test_validation_loop_with_no_retries_runs_once():
    profile = default_patient()
    _, report = validated_goal(
        profile.patient,
        profile.therapist,
        GoalConfig(mode="help"),
        np.random.default_rng(0),
        target=30.0,
        threshold=1.0,
        min_episodes=10,
        max_retries=0,
    )
    assert len(report.tries) == 1 and not report.success


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"min_episodes": 0}, r"min_episodes must be an int in 1\.\.250, got 0"),
        ({"min_episodes": 251}, r"min_episodes must be an int in 1\.\.250, got 251"),
        ({"min_episodes": 5.0}, r"min_episodes must be an int in 1\.\.250, got 5.0"),
        ({"threshold": -1.0}, "threshold must be >= 0, got -1.0"),
        ({"max_retries": -1}, "max_retries must be an int >= 0, got -1"),
    ],
)
def test_validation_loop_rejects_bad_settings(kwargs, message):
    profile = default_patient()
    settings = {"target": 10.0, "threshold": 1.0, "min_episodes": 10} | kwargs
    with pytest.raises(ValueError, match=message):
        validated_goal(
            profile.patient, profile.therapist, GoalConfig(), np.random.default_rng(0), **settings
        )


# --- validation criteria ----------------------------------------------------------------------


def test_the_mean_criterion_fails_where_the_papers_passes_and_searches_epsilon():
    # At epsilon 0.3 help gives a mean of about 12.2 attempts with a wide spread: 91 of 250
    # episodes lie within 1 of 11, so the paper's criterion (a quarter of them) passes at once,
    # while GOAL's mean is 1.2 away; the mean criterion fails there and bisects to a mean
    # within 0.5 of 11.
    patient, therapist = helpful_patient()
    config = GoalConfig(mode="help")
    _, paper = validated_goal(
        patient,
        therapist,
        config,
        np.random.default_rng(0),
        target=11,
        threshold=1,
        min_episodes=63,
    )
    assert paper.success and len(paper.tries) == 1 and paper.tries[0][2] > 12
    episodes, report = validated_goal(
        patient,
        therapist,
        config,
        np.random.default_rng(0),
        target=11,
        threshold=0.5,
        criterion=MeanWithin(11, 0.5),
    )
    assert not report.verdicts[0].met and report.verdicts[0].value == report.tries[0][2]
    assert report.success and 0.3 < report.epsilon < 0.5
    assert abs(episodes.attempts.mean() - 11) <= 0.5
    assert report.min_episodes is None and len(report.verdicts) == len(report.tries)
    assert report.criterion == "GOAL's mean score within 0.5 of 11"
    assert report.message.startswith("GOAL met the validation criterion (GOAL's mean score")
    assert_consistent_mean_search(report)


def assert_consistent_mean_search(report):
    """The search's invariants for a mean criterion: the returned run is the first that met it,
    or, when none did, the one whose mean is closest to the target."""
    means = [mean for _, _, mean in report.tries]
    met = [abs(m - report.target) <= report.threshold for m in means]
    assert report.success == any(met)
    chosen = [eps for eps, _, _ in report.tries].index(report.epsilon)
    if any(met):
        assert chosen == met.index(True)
    else:
        assert chosen == int(np.argmin(np.abs(np.array(means) - report.target)))


def test_the_mean_criterion_fails_a_target_reshaping_cannot_reach():
    patient, therapist = helpful_patient()
    _, report = validated_goal(
        patient,
        therapist,
        GoalConfig(mode="help"),
        np.random.default_rng(0),
        target=4.8,
        threshold=0.5,
        criterion=MeanWithin(4.8, 0.5),
    )
    assert not report.success
    assert report.epsilon == 1.0  # the closest mean: full help
    assert "could not meet the validation criterion (GOAL's mean score within 0.5" in report.message
    assert_consistent_mean_search(report)


def test_a_criterion_callback_steers_the_search_and_returns_its_detail():
    seen = []

    def fewest_moves(episodes):
        value = float(np.median(episodes.attempts))
        seen.append(value)
        return Verdict(value <= 8, value, (-value,), f"median {value:g}", detail=len(seen))

    patient, therapist = helpful_patient()
    _, report = validated_goal(
        patient,
        therapist,
        GoalConfig(mode="help"),
        np.random.default_rng(0),
        target=8.0,
        threshold=0.0,
        criterion=fewest_moves,
    )
    assert report.success and report.detail == len(seen) == len(report.tries)
    assert [v.value for v in report.verdicts] == seen and seen[-1] <= 8 < seen[0]


def test_the_papers_criterion_is_the_default_and_its_report_is_unchanged():
    profile = default_patient()
    args = (profile.patient, profile.therapist, GoalConfig(mode="challenge"))
    kw = {"target": 13.0, "threshold": 2.0}
    _, default = validated_goal(*args, np.random.default_rng(0), min_episodes=150, **kw)
    _, explicit = validated_goal(
        *args, np.random.default_rng(0), criterion=EpisodesWithin(13.0, 2.0, 150), **kw
    )
    assert default.tries == explicit.tries and default.message == explicit.message
    assert default.min_episodes == 150
    assert default.criterion == "at least 150 episodes within 2 of 13"


def test_validated_goal_rejects_a_bad_criterion():
    profile = default_patient()
    args = (profile.patient, profile.therapist, GoalConfig(mode="help"), np.random.default_rng(0))
    with pytest.raises(
        ValueError, match="pass min_episodes \\(the paper's criterion\\) or a criterion"
    ):
        validated_goal(*args, target=10.0, threshold=1.0)
    with pytest.raises(ValueError, match="pass min_episodes or a criterion, not both"):
        validated_goal(
            *args, target=10.0, threshold=1.0, min_episodes=3, criterion=MeanWithin(10, 1)
        )
    with pytest.raises(TypeError, match="criterion must be callable, got int"):
        validated_goal(*args, target=10.0, threshold=1.0, criterion=3)
    with pytest.raises(TypeError, match="criterion must return a Verdict, got bool"):
        validated_goal(*args, target=10.0, threshold=1.0, criterion=lambda episodes: True)
    with pytest.raises(ValueError, match="threshold must be >= 0"):
        MeanWithin(10.0, -1.0)
    with pytest.raises(ValueError, match="min_episodes must be a positive int, got 0"):
        EpisodesWithin(10.0, 1.0, 0)
