"""The virtual therapist's timing rule in GOAL (caresser_gym.sim.goal.TimingRule), and MCE-IRL
recovering it from GOAL's demonstrations on the timing model, checked against a slow reference:
a plain NumPy soft value iteration and forward pass written here."""

from __future__ import annotations

import numpy as np
import pytest

import irl
from caresser_gym.bn.inference import correct_probability
from caresser_gym.learning.policy import LearningConfig, fit_reward, irl_mdp, jax_float, plan
from caresser_gym.patients.profile import build_mdp, default_patient, random_profile
from caresser_gym.sim.goal import (
    GoalConfig,
    TimingRule,
    compiled_tables,
    run_goal,
    simulate,
    therapist_policy,
    timed_policy,
)
from caresser_gym.stats import mean_interval
from caresser_gym.task.features import caresser_features

SEEDS = range(8)
N_EPISODES = 100


def profile_of(seed: int):
    return default_patient() if seed == 0 else random_profile(seed)


def test_the_rule_waits_longer_where_the_patient_succeeds_alone_by_hand():
    profile = default_patient()
    outcome_table = profile.outcome_table
    rule = TimingRule(fast=0.25, medium=0.4)
    moments = rule.moments(outcome_table)
    mdp = build_mdp(profile)
    for s in range(60):
        es, att = mdp.layout.es[s], mdp.layout.attempt[s] - 1
        alone = outcome_table[0, es, att, :3].sum()  # correct_fast + _medium + _slow after lev_0
        expected = 0 if alone < 0.25 else 1 if alone < 0.4 else 2
        assert moments[s] == expected, (s, alone)
    assert moments[60] == 0
    assert sorted(set(moments[:60].tolist())) == [0, 1, 2]  # the defaults use all three
    assert np.all(TimingRule(0.0, 0.0).moments(outcome_table)[:60] == 2)
    assert np.all(TimingRule(1.0, 1.0).moments(outcome_table) == 0)


def test_goal_with_timing_demonstrates_the_levels_at_the_rules_moments():
    profile = default_patient()
    rule = TimingRule()
    config = GoalConfig(epochs=2, runs=50, timing=rule)
    episodes = run_goal(profile.patient, profile.therapist, config, np.random.default_rng(1))
    assert episodes.n_levels == 21
    outcome_table, level_table = compiled_tables(profile.patient, profile.therapist)
    states, actions = episodes.states[episodes.mask], episodes.actions[episodes.mask]
    np.testing.assert_array_equal(actions // 7, rule.moments(outcome_table)[states])
    levels = therapist_policy(level_table).argmax(axis=1)
    np.testing.assert_array_equal(actions % 7, levels[states])
    # The same seed without timing: the same levels in the first state, all offered now.
    plain = simulate(outcome_table, level_table, 10, np.random.default_rng(1))
    assert plain.n_levels == 7 and plain.actions.max() < 7


def test_timed_policy_places_each_states_levels_at_its_moment():
    policy = np.array([[0.25, 0.75], [1.0, 0.0]])
    timed = timed_policy(policy, np.array([2, 0]))
    np.testing.assert_array_equal(timed, [[0, 0, 0, 0, 0.25, 0.75], [1, 0, 0, 0, 0, 0]])
    with pytest.raises(ValueError, match=r"moments must be \(2,\) moments in 0..2"):
        timed_policy(policy, np.array([3, 0]))


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"fast": 1.5}, ValueError, "fast must be"),
        ({"fast": 0.5, "medium": 0.4}, ValueError, "medium must be at least fast, got fast=0.5"),
    ],
)
def test_bad_timing_rules_raise_clear_errors(kwargs, error, message):
    with pytest.raises(error, match=message):
        TimingRule(**kwargs)


def test_goal_config_refuses_a_timing_that_is_not_a_rule():
    with pytest.raises(
        TypeError, match="timing must be a TimingRule, a LoggedTiming or None, got dict"
    ):
        GoalConfig(timing={"fast": 0.2})


# --- MCE-IRL recovers the rule -----------------------------------------------------------------


def reference_soft_plan(transition, reward, horizon, terminal):
    """Finite-horizon soft value iteration, one step at a time in plain NumPy: entering the
    terminal state ends the episode (its value is 0). Returns the (H, S, A) policy."""
    n_states = transition.shape[0]
    value = np.zeros(n_states)
    policies = []
    for _ in range(horizon):
        q = reward + transition @ value  # (S, A)
        top = q.max(axis=1, keepdims=True)
        v = (top + np.log(np.exp(q - top).sum(axis=1, keepdims=True)))[:, 0]
        policies.append(np.exp(q - v[:, None]))
        value = np.where(np.arange(n_states) == terminal, 0.0, v)
    return np.array(policies[::-1])


def reference_feature_expectation(transition, policies, features, start, terminal):
    """Sum over the horizon of the expected features of the live states' moves."""
    occupancy, total = start.copy(), np.zeros(features.shape[-1])
    live = np.arange(len(start)) != terminal
    for policy in policies:
        d = (occupancy * live)[:, None] * policy  # (S, A)
        total += np.einsum("sa,saf->f", d, features)
        occupancy = np.einsum("sa,sat->t", d, transition)
    return total


@pytest.fixture(scope="module")
def recovered():
    """Per seed: the rule's moments, the learnt greedy moments, the visit counts of the
    demonstrations, and what the reference needs."""
    rule, config = TimingRule(), LearningConfig()
    out = []
    for seed in SEEDS:
        profile = profile_of(seed)
        outcome_table, level_table = compiled_tables(profile.patient, profile.therapist)
        mdp = build_mdp(profile, timing=True)
        episodes = simulate(
            outcome_table, level_table, N_EPISODES, np.random.default_rng(seed), timing=rule
        )
        reward, result = fit_reward(mdp, episodes.demonstrations(), config)
        policy, _ = plan(mdp, reward, config)
        visits = np.bincount(episodes.states[episodes.mask], minlength=mdp.n_states)
        out.append(
            {
                "mdp": mdp,
                "episodes": episodes,
                "truth": rule.moments(outcome_table),
                "learnt": policy.levels // 7,
                "visits": visits,
                "theta": np.asarray(result.theta, dtype=np.float64),
                "reward": reward,
                "converged": bool(result.converged),
            }
        )
    return out


def agreement(run) -> float:
    """Share of the demonstrator's moves at which the learnt moment is the rule's."""
    same = run["learnt"] == run["truth"]
    return float((run["visits"] * same).sum() / run["visits"].sum())


@pytest.mark.slow
def test_mce_irl_recovers_the_therapists_timing_rule_over_seeds(recovered):
    assert all(run["converged"] for run in recovered)
    values = [agreement(run) for run in recovered]
    interval = mean_interval(values, bounds=(0.0, 1.0))
    # Chance is 1/3 (three moments); the rule is learnt wherever the therapist showed it.
    assert interval.low >= 0.95, (values, interval)
    # Power: the same learnt moments against a rule that always offers now disagree wherever
    # the therapist waited.
    now = [
        float((run["visits"] * (run["learnt"] == 0)).sum() / run["visits"].sum())
        for run in recovered
    ]
    waited = [
        float((run["visits"] * (run["truth"] > 0)).sum() / run["visits"].sum()) for run in recovered
    ]
    assert max(abs(a - (1 - w)) for a, w in zip(now, waited, strict=True)) < 0.05


@pytest.mark.slow
def test_without_the_timing_block_the_rule_is_not_recovered(recovered):
    # Ablation (the test above fails without the features' timing block): the level blocks
    # alone see the moment only through the expected reaction time, and reproduce the
    # therapist's waits at about chance (measured: mean 0.47 over the 8 seeds).
    config = LearningConfig()
    values = []
    for run in recovered:
        mdp = run["mdp"]
        levels_only = caresser_features(mdp)[..., : 7 * 12]
        result = irl.mce_irl(
            irl_mdp(mdp, config),
            levels_only,
            run["episodes"].demonstrations(),
            l2=config.l2,
            grad_tol=config.gradient_tolerance(jax_float()),
            dtype=jax_float(),
        )
        policy, _ = plan(mdp, np.asarray(result.reward, dtype=np.float64), config)
        values.append(agreement(run | {"learnt": policy.levels // 7}))
    assert mean_interval(values).high < 0.9, values


@pytest.mark.slow
def test_the_learnt_reward_meets_mce_optimality_in_a_slow_numpy_reference(recovered):
    # MCE-IRL's optimum: the soft policy's expected features equal the demonstrations' up to
    # the L2 term (f_theta - f_D + l2 theta = 0). Both sides are computed here in plain NumPy
    # from the learnt theta; the reference's soft policy also waits where the rule waits.
    l2 = LearningConfig().l2
    for run in recovered[:3]:
        mdp, episodes = run["mdp"], run["episodes"]
        features = caresser_features(mdp)
        reward = features @ run["theta"]
        np.testing.assert_allclose(reward, run["reward"], atol=1e-4)
        transition = mdp.transition_matrix
        terminal = mdp.layout.terminal
        policies = reference_soft_plan(transition, reward, mdp.horizon, terminal)
        expected = reference_feature_expectation(
            transition, policies, features, mdp.initial_state_dist, terminal
        )
        mask = episodes.mask
        demo = features[episodes.states[mask], episodes.actions[mask]].sum(axis=0)
        demo /= episodes.n_episodes
        gap = expected - demo + l2 * run["theta"]
        assert np.abs(gap).max() < 5e-3, np.abs(gap).max()
        first = policies[0].reshape(mdp.n_states, 3, 7).sum(axis=2).argmax(axis=1)
        shown = run["visits"] > 0
        np.testing.assert_array_equal(first[shown], run["truth"][shown])


def test_correct_probability_is_the_rules_input():
    # The rule reads P(correct | lev_0, ES, ATT); a patient who succeeds alone more often
    # is waited for at least as long.
    table = default_patient().outcome_table
    alone = correct_probability(table)[0]
    moments = TimingRule().moments(table)[:60]
    mdp = build_mdp(default_patient())
    p = alone[mdp.layout.es[:60], mdp.layout.attempt[:60] - 1]
    order = np.argsort(p)
    assert np.all(np.diff(moments[order]) >= 0)


def test_logged_timing_replays_the_demonstrated_waits():
    from caresser_gym.records.logs import session_log
    from caresser_gym.sim.goal import LoggedTiming

    profile = default_patient()
    outcome_table, level_table = compiled_tables(profile.patient, profile.therapist)
    rule = TimingRule()
    demos = simulate(outcome_table, level_table, 30, np.random.default_rng(2), timing=rule)
    log = session_log(demos.to_log(np.random.default_rng(3), timing=True))
    logged = LoggedTiming.from_logs([log])
    seen = np.zeros((3, 4), dtype=bool)
    seen[log.es, log.att] = True
    expected = rule.moments(outcome_table)
    mdp = build_mdp(profile)
    at = (mdp.layout.es[:60], mdp.layout.attempt[:60] - 1)
    shown = seen[at]
    np.testing.assert_array_equal(logged.moments(outcome_table)[:60][shown], expected[:60][shown])
    assert np.all(logged.moments(outcome_table)[:60][~shown] == 0)  # never logged: offer now
    # GOAL with the logged waits demonstrates them.
    replay = simulate(outcome_table, level_table, 20, np.random.default_rng(4), timing=logged)
    states = replay.states[replay.mask]
    np.testing.assert_array_equal(
        replay.actions[replay.mask] // 7, logged.moments(outcome_table)[states]
    )
    with pytest.raises(ValueError, match="needs at least one session log"):
        LoggedTiming.from_logs([])
    with pytest.raises(ValueError, match=r"table must be \(3, K\) moments in 0..2"):
        LoggedTiming(np.full((3, 4), 3))


def test_logged_timing_falls_back_to_the_rule_where_no_wait_is_logged():
    from caresser_gym.records.logs import session_log
    from caresser_gym.sim.goal import LoggedTiming

    profile = default_patient()
    outcome_table, level_table = compiled_tables(profile.patient, profile.therapist)
    # Two short sessions with waits (one offering always now, one always after the medium
    # bin: their votes tie in some cells) and a longer one without waits.
    timed = [
        simulate(outcome_table, level_table, 1, np.random.default_rng(seed), timing=rule)
        .to_log(np.random.default_rng(seed), timing=True)
        .assign(session=seed)
        for seed, rule in ((1, TimingRule(1, 1)), (2, TimingRule(0, 0)))
    ]
    untimed = simulate(outcome_table, level_table, 40, np.random.default_rng(7)).to_log(
        np.random.default_rng(8)
    )
    logs = [*(session_log(log) for log in timed), session_log(untimed)]
    rule = TimingRule()
    logged = LoggedTiming.from_logs(logs, fallback=rule)
    # The slow way: count the waits cell by cell over the logs that have them.
    expected = rule.table(outcome_table).copy()
    stages = {"beginning": 0, "middle": 1, "end": 2}
    votes: dict = {}
    for log in timed:
        for row in log.itertuples(index=False):
            cell = (stages[row.exercise_state], row.attempt - 1)
            votes.setdefault(cell, []).append(int(row.wait // 5.0))
    for cell, moments in votes.items():  # the most frequent; a tie goes to the earlier
        expected[cell] = max(range(3), key=lambda m: (moments.count(m), -m))
    np.testing.assert_array_equal(logged.at_es_att(outcome_table), expected)
    assert logged.logged.sum() == len(votes) < 12  # the untimed log logs no wait
    assert any(votes[c].count(0) == votes[c].count(2) > 0 for c in votes)  # a tie was broken
    # Without a fallback the cells with no logged wait offer now.
    bare = LoggedTiming.from_logs(logs)
    np.testing.assert_array_equal(
        bare.at_es_att(outcome_table), np.where(logged.logged, expected, 0)
    )
    assert bare.describe().endswith(f"at the other {12 - len(votes)} GOAL's therapist offers now")
    with pytest.raises(TypeError, match="fallback must be a TimingRule or None, got dict"):
        LoggedTiming(np.zeros((3, 4)), fallback={})
    with pytest.raises(ValueError, match=r"logged must be a \(3, 4\) boolean array"):
        LoggedTiming(np.zeros((3, 4)), logged=np.ones((3, 3), dtype=bool))
