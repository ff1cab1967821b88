"""Tests of caresser_gym.bn.logistic: the additive-logit success model, its gradient against
finite differences, its consistency on a large sample, and its advantage over counting."""

from __future__ import annotations

import numpy as np
import pytest

from caresser_gym.bn.cpd import normalise
from caresser_gym.bn.inference import IS_CORRECT, correct_probability, patient_outcome_table
from caresser_gym.bn.learning import patient_counts
from caresser_gym.bn.logistic import (
    LogisticFit,
    Moves,
    additive_logits,
    fit_logistic,
    logit,
    negative_log_posterior,
    with_correct_probability,
)
from caresser_gym.bn.models import PatientModel
from caresser_gym.bn.questionnaire import questionnaire_cpds
from caresser_gym.patients.world import WorldConfig, make_cohort
from caresser_gym.records.logs import session_log
from caresser_gym.sim.goal import rollout
from caresser_gym.task.mdp import outcome_probabilities

L, K = 7, 4


def additive_truth(rng, sessions=1):
    """An exactly additive P(correct) with session effects."""
    return LogisticFit(
        np.linspace(-2.0, 1.5, L) + rng.normal(0, 0.2, L),
        rng.normal(0, 0.5, 3),
        rng.normal(0, 0.5, K),
        rng.normal(0, 0.4, sessions),
    )


def sample_moves(truth, n, rng):
    """n moves with uniformly drawn (level, state, attempt, session), outcomes from the truth."""
    level, state = rng.integers(0, L, n), rng.integers(0, 3, n)
    attempt, session = rng.integers(0, K, n), rng.integers(0, len(truth.session), n)
    z = truth.level[level] + truth.state[state] + truth.attempt[attempt] + truth.session[session]
    correct = (rng.random(n) < 1 / (1 + np.exp(-z))).astype(float)
    return Moves(level, state, attempt, session, correct)


def test_additive_logits_recover_an_additive_table_exactly():
    truth = additive_truth(np.random.default_rng(0))
    p = truth._replace(session=np.zeros(0)).p_correct()
    fit = additive_logits(p)
    z = fit.level[:, None, None] + fit.state[None, :, None] + fit.attempt[None, None, :]
    np.testing.assert_allclose(z, logit(p), atol=1e-10)
    assert abs(fit.state.sum()) < 1e-12 and abs(fit.attempt.sum()) < 1e-12


def test_the_gradient_equals_central_finite_differences():
    rng = np.random.default_rng(1)
    truth = additive_truth(rng, sessions=4)
    moves = sample_moves(truth, 300, rng)
    prior = additive_logits(np.full((L, 3, K), 0.4))
    step_sd = np.array([0.3, 0.3, 1.0, 0.3])
    x = rng.normal(0, 0.7, L + 3 + K + 4)
    _, grad = negative_log_posterior(x, moves, prior, step_sd, 0.8)
    h = 1e-6
    numeric = np.array(
        [
            (
                negative_log_posterior(x + h * e, moves, prior, step_sd, 0.8)[0]
                - negative_log_posterior(x - h * e, moves, prior, step_sd, 0.8)[0]
            )
            / (2 * h)
            for e in np.eye(len(x))
        ]
    )
    np.testing.assert_allclose(grad, numeric, rtol=1e-6, atol=1e-6)


def test_the_objective_is_the_bernoulli_likelihood_plus_the_gaussian_priors():
    rng = np.random.default_rng(2)
    truth = additive_truth(rng, sessions=2)
    moves = sample_moves(truth, 50, rng)
    prior = additive_logits(np.full((L, 3, K), 0.3))
    x = rng.normal(0, 1, L + 3 + K + 2)
    value, _ = negative_log_posterior(x, moves, prior, np.array([0.5, 2.0]), 1.5)
    a, b, c, d = x[:L], x[L : L + 3], x[L + 3 : L + 3 + K], x[L + 3 + K :]
    expected = 0.0
    for m in range(50):  # slow and obvious
        z = a[moves.level[m]] + b[moves.state[m]] + c[moves.attempt[m]] + d[moves.session[m]]
        p = 1 / (1 + np.exp(-z))
        expected -= np.log(p) if moves.correct[m] else np.log(1 - p)
    for v, v0 in ((a, prior.level), (b, prior.state), (c, prior.attempt)):
        expected += np.sum((v - v0) ** 2) / (2 * 1.5**2)
    expected += d[0] ** 2 / (2 * 0.25) + (d[1] - d[0]) ** 2 / (2 * 4.0)
    assert value == pytest.approx(expected, rel=1e-12)


def test_the_fit_is_consistent_on_a_large_sample():
    rng = np.random.default_rng(3)
    truth = additive_truth(rng)
    target = truth.p_correct(0)
    prior = additive_logits(np.full((L, 3, K), 0.5))  # a wrong prior
    errors = []
    for n in (500, 5_000, 200_000):
        fit = fit_logistic(sample_moves(truth, n, rng), prior, np.array([0.3]))
        errors.append(np.abs(fit.p_correct() - target).max())
    assert errors[2] < 0.015
    assert errors[2] < errors[1] < errors[0]


def test_the_session_effect_follows_a_change_and_predicts_the_next_session():
    rng = np.random.default_rng(4)
    truth = additive_truth(rng)._replace(session=np.array([0.0, 0.0, 1.5, 1.5]))
    prior = additive_logits(truth._replace(session=np.zeros(0)).p_correct())
    fit = fit_logistic(sample_moves(truth, 8_000, rng), prior, np.array([0.3, 0.3, 1.0, 0.3]))
    assert abs(fit.session[1] - fit.session[0]) < 0.2
    assert fit.session[3] - fit.session[1] == pytest.approx(1.5, abs=0.25)
    np.testing.assert_allclose(fit.p_correct(), fit.p_correct(3))


def test_with_correct_probability_keeps_the_split_within_correct_and_failed_moves():
    rng = np.random.default_rng(5)
    table = rng.dirichlet(np.ones(7), size=(L, 3, K))
    p = rng.random((L, 3, K))
    out = with_correct_probability(table, p)
    np.testing.assert_allclose(out.sum(-1), 1.0)
    np.testing.assert_allclose(correct_probability(out), p, atol=1e-9)
    np.testing.assert_allclose(
        out[..., IS_CORRECT] / out[..., IS_CORRECT].sum(-1, keepdims=True),
        table[..., IS_CORRECT] / table[..., IS_CORRECT].sum(-1, keepdims=True),
        atol=1e-9,
    )
    with pytest.raises(ValueError, match=r"p_correct must have shape \(7, 3, 4\)"):
        with_correct_probability(table, p[:, :2])
    with pytest.raises(ValueError, match=r"p_correct must lie in \[0, 1\]"):
        with_correct_probability(table, p + 1)


def test_moves_come_from_validated_logs(hand_log):
    log = session_log(hand_log)
    moves = Moves.from_logs([log, log])
    assert len(moves.level) == 2 * log.n_moves
    np.testing.assert_array_equal(moves.session, np.repeat([0, 1], log.n_moves))
    np.testing.assert_array_equal(moves.correct[: log.n_moves], IS_CORRECT[log.pa])
    with pytest.raises(ValueError, match="at least one session log"):
        Moves.from_logs([])


def test_fit_logistic_rejects_bad_inputs():
    rng = np.random.default_rng(6)
    truth = additive_truth(rng, sessions=2)
    moves = sample_moves(truth, 20, rng)
    prior = additive_logits(np.full((L, 3, K), 0.5))
    with pytest.raises(ValueError, match="step_sd must be one positive SD per session"):
        fit_logistic(moves, prior, np.array([0.3, 0.0]))
    with pytest.raises(ValueError, match=r"moves' session indices must lie in 0..0"):
        fit_logistic(moves, prior, np.array([0.3]))
    with pytest.raises(ValueError, match="prior_sd must be > 0"):
        fit_logistic(moves, prior, np.array([0.3, 0.3]), prior_sd=0.0)


@pytest.mark.slow
def test_the_logistic_fit_converges_where_counting_the_network_does_not():
    # Six stationary virtual patients, each played by their noisy therapist: counting the
    # network (Sect. 5.1.1, on the questionnaire prior with 10 pseudo-observations per column)
    # stays about 0.09 off in P(correct) at 2,000 exercises, the logistic fit falls to about
    # 0.03 (research design, Sect. 4).
    world = WorldConfig(drift_sd=0.0).without_human_factors()
    errors = {200: [], 2000: []}
    for person in make_cohort(world, 0, 3, 3):
        rng = np.random.default_rng(7)
        table = person.outcome_table("therapist", 1)
        prior_model, _ = questionnaire_cpds(person.questionnaire(rng))
        prior = additive_logits(correct_probability(patient_outcome_table(prior_model)))
        probs = outcome_probabilities(person.layout, table)
        episodes = rollout(probs, person.demonstration_policy(1), 2000, rng)
        for n in errors:
            log = session_log(_first(episodes, n).to_log(rng))
            counts = patient_counts(log)
            counted = PatientModel(
                **{f: normalise(10 * cpd + counts[f], cpd) for f, cpd in prior_model.cpds()}
            )
            fit = fit_logistic(Moves.from_logs([log]), prior, [0.3])
            truth = correct_probability(table)
            errors[n].append(
                (
                    np.abs(correct_probability(patient_outcome_table(counted)) - truth).mean(),
                    np.abs(fit.p_correct() - truth).mean(),
                )
            )
    counted, fitted = np.mean(errors[2000], axis=0)
    assert counted > 0.06  # counting's floor
    assert fitted < 0.5 * counted
    assert fitted < np.mean(errors[200], axis=0)[1]


def _first(episodes, n):
    """The first n episodes."""
    return episodes._replace(**{f: getattr(episodes, f)[:n] for f in episodes._fields[:-1]})
