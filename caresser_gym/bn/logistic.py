"""An additive-logit model of the patient's success, fitted where counting the network is not
consistent (issue 16; the research design's Sect. 4).

The patient network of Eq. 1 is learnt by counting (Sect. 5.1.1) as if PA generated TAB, ES
and ATT. In a session ES and ATT are set by the game and TAB by the therapist's policy, so the
counted P(ATT | PA) and P(ES | PA) absorb how often the policy visits each state, and the
compiled ``P(PA | TAB, ES, ATT)`` does not converge to the patient's: on a stationary virtual
patient its P(correct) error stays near 0.08 however many exercises are counted. The success
part of that table is therefore fitted discriminatively, one logistic regression on every
logged move::

    logit P(correct | TAB = l, ES = e, ATT = k, session s) = a_l + b_e + c_k + d_s     (1)

(Eq. 1 with the questionnaire's mapping of Table 3 has nearly this additive form). The fit is a
maximum a posteriori estimate: a, b and c have Gaussian priors of standard deviation
``prior_sd`` centred on the questionnaire network's additive decomposition
(:func:`additive_logits`), and the session effect d is a random walk from 0 whose step at each
session has its own standard deviation (``step_sd``: e.g. 0.3 within a day and 1.0 at the start
of the robot day), which follows learning, fatigue and the novelty of the robot. The next
session is predicted with the last session's d. :func:`with_correct_probability` puts a fitted
P(correct) back into a network's table, keeping its reaction-time split.

The objective and its gradient are :func:`negative_log_posterior` (pure numpy);
:func:`fit_logistic` minimises it with SciPy's L-BFGS-B.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.optimize import minimize

from caresser_gym._checks import check_number
from caresser_gym.bn.inference import IS_CORRECT
from caresser_gym.records.logs import SessionLog

_CLIP = 1e-4  # probabilities are clipped to [1e-4, 1 - 1e-4] before taking logits


class Moves(NamedTuple):
    """Logged moves as the regression's data, (M,) each."""

    level: np.ndarray
    """TAB index 0..L-1."""
    state: np.ndarray
    """ES index 0..2."""
    attempt: np.ndarray
    """ATT index 0..K-1."""
    session: np.ndarray
    """0-based index of the session in the fit's order (therapist sessions first)."""
    correct: np.ndarray
    """1.0 for a correct move, 0.0 for a wrong one or a timeout."""

    @classmethod
    def from_logs(cls, logs: list[SessionLog]) -> Moves:
        """The moves of validated logs, the i-th log being session i."""
        if not logs:
            raise ValueError("the logistic model needs at least one session log")
        return cls(
            np.concatenate([log.tab for log in logs]),
            np.concatenate([log.es for log in logs]),
            np.concatenate([log.att for log in logs]),
            np.concatenate([np.full(log.n_moves, i) for i, log in enumerate(logs)]),
            np.concatenate([IS_CORRECT[log.pa].astype(np.float64) for log in logs]),
        )


class LogisticFit(NamedTuple):
    """The effects of Eq. (1) in the module docstring."""

    level: np.ndarray
    """(L,) a: one per assistance level (it carries the intercept)."""
    state: np.ndarray
    """(3,) b: one per exercise state."""
    attempt: np.ndarray
    """(K,) c: one per attempt."""
    session: np.ndarray
    """(N,) d: one per session of the data (zeros for a prior)."""

    def p_correct(self, session: int = -1) -> np.ndarray:
        """(L, 3, K) ``P(correct | TAB, ES, ATT)`` in a session (default: the last one's effect,
        the random walk's prediction for the next session)."""
        d = self.session[session] if len(self.session) else 0.0
        z = self.level[:, None, None] + self.state[None, :, None] + self.attempt[None, None, :]
        return _sigmoid(z + d)


def logit(p: np.ndarray) -> np.ndarray:
    """``log(p / (1 - p))`` with p clipped to [1e-4, 1 - 1e-4]."""
    p = np.clip(np.asarray(p, dtype=np.float64), _CLIP, 1 - _CLIP)
    return np.log(p) - np.log1p(-p)


def additive_logits(p_correct: np.ndarray) -> LogisticFit:
    """The least-squares additive decomposition of ``logit p_correct`` (the prior's centre).

    With ``y = logit P(correct | l, e, k)`` and its grand mean ``m``: ``a_l = mean_{e,k} y``
    (the level's mean, which keeps ``m``), ``b_e = mean_{l,k} y - m``, ``c_k = mean_{l,e} y -
    m``: the main effects of the three-way layout, exact when y is additive.

    Args:
        p_correct: (L, 3, K) ``P(correct | TAB, ES, ATT)``.

    Returns:
        The effects, with no session effect.
    """
    p = np.asarray(p_correct, dtype=np.float64)
    if p.ndim != 3:
        raise ValueError(f"p_correct must have shape (L, 3, K), got {p.shape}")
    y = logit(p)
    mean = y.mean()
    return LogisticFit(
        y.mean(axis=(1, 2)), y.mean(axis=(0, 2)) - mean, y.mean(axis=(0, 1)) - mean, np.zeros(0)
    )


def negative_log_posterior(
    x: np.ndarray,
    moves: Moves,
    prior: LogisticFit,
    step_sd: np.ndarray,
    prior_sd: float,
) -> tuple[float, np.ndarray]:
    """The MAP objective of Eq. (1) and its gradient.

    ``x`` stacks (a, b, c, d). With ``z_m = a[l_m] + b[e_m] + c[k_m] + d[s_m]``::

        f = sum_m [log(1 + exp z_m) - y_m z_m]                  (Bernoulli likelihood)
          + (|a - a0|^2 + |b - b0|^2 + |c - c0|^2) / (2 prior_sd^2)
          + sum_s (d_s - d_{s-1})^2 / (2 step_sd_s^2),  d_{-1} = 0     (random walk)

        df/dz_m = sigmoid(z_m) - y_m, summed per effect; the walk adds
        (d_s - d_{s-1}) / step_sd_s^2 - (d_{s+1} - d_s) / step_sd_{s+1}^2 to df/dd_s.

    Args:
        x: (L + 3 + K + N,) the effects.
        moves: the data (sessions 0..N-1).
        prior: the centre (a0, b0, c0) of the effects' prior.
        step_sd: (N,) the random walk's step SD into each session (> 0).
        prior_sd: SD of the prior on a, b, c (> 0).

    Returns:
        ``(f, grad)``.
    """
    n_levels, n_states, k = len(prior.level), len(prior.state), len(prior.attempt)
    a, b, c, d = _unpack(x, n_levels, n_states, k)
    z = a[moves.level] + b[moves.state] + c[moves.attempt] + d[moves.session]
    nll = float(np.sum(np.logaddexp(0.0, z) - moves.correct * z))
    residual = _sigmoid(z) - moves.correct
    scale = prior_sd**-2
    penalty = (
        0.5
        * scale
        * sum(
            float(np.sum((v - v0) ** 2))
            for v, v0 in ((a, prior.level), (b, prior.state), (c, prior.attempt))
        )
    )
    steps = np.diff(np.r_[0.0, d])
    weights = np.asarray(step_sd, dtype=np.float64) ** -2
    penalty += 0.5 * float(np.sum(weights * steps**2))
    walk = weights * steps
    grad = np.concatenate(
        [
            np.bincount(moves.level, residual, n_levels) + scale * (a - prior.level),
            np.bincount(moves.state, residual, n_states) + scale * (b - prior.state),
            np.bincount(moves.attempt, residual, k) + scale * (c - prior.attempt),
            np.bincount(moves.session, residual, len(d)) + walk - np.r_[walk[1:], 0.0],
        ]
    )
    return nll + penalty, grad


def fit_logistic(
    moves: Moves,
    prior: LogisticFit,
    step_sd: np.ndarray,
    *,
    prior_sd: float = 1.0,
) -> LogisticFit:
    """The MAP estimate of Eq. (1) (module docstring) by L-BFGS-B with the analytic gradient.

    Args:
        moves: the logged moves, sessions 0..N-1.
        prior: the centre of the prior on a, b, c (:func:`additive_logits` of the
            questionnaire network's P(correct)).
        step_sd: (N,) the random walk's step SD into each session (> 0).
        prior_sd: SD of the prior on a, b, c (> 0).

    Returns:
        The effects; ``session`` has one entry per session.

    Raises:
        ValueError: data that do not fit the prior's shape, a bad SD, or a failed optimisation.
    """
    check_number("prior_sd", prior_sd, low=0, low_open=True)
    step_sd = np.asarray(step_sd, dtype=np.float64)
    n_levels, n_states, k = len(prior.level), len(prior.state), len(prior.attempt)
    n_sessions = len(step_sd)
    if step_sd.ndim != 1 or n_sessions == 0 or not np.all(np.isfinite(step_sd) & (step_sd > 0)):
        raise ValueError(f"step_sd must be one positive SD per session, got {step_sd.tolist()}")
    for name, values, size in (
        ("level", moves.level, n_levels),
        ("state", moves.state, n_states),
        ("attempt", moves.attempt, k),
        ("session", moves.session, n_sessions),
    ):
        if len(values) and (values.min() < 0 or values.max() >= size):
            raise ValueError(f"moves' {name} indices must lie in 0..{size - 1}")
    x0 = np.concatenate([prior.level, prior.state, prior.attempt, np.zeros(n_sessions)])
    result = minimize(
        negative_log_posterior,
        x0,
        args=(moves, prior, step_sd, prior_sd),
        jac=True,
        method="L-BFGS-B",
    )
    if not np.all(np.isfinite(result.x)):
        raise ValueError(f"the logistic fit failed: {result.message}")
    return LogisticFit(*_unpack(result.x, n_levels, n_states, k))


def with_correct_probability(outcome_table: np.ndarray, p_correct: np.ndarray) -> np.ndarray:
    """A patient table whose P(correct) is ``p_correct``, keeping the table's split of the
    correct mass over the reaction-time bins and of the failed mass over wrong moves and
    timeouts (an empty group splits evenly).

    Args:
        outcome_table: (L, 3, K, 7) ``P(PA | TAB, ES, ATT)``.
        p_correct: (L, 3, K) the new ``P(correct | TAB, ES, ATT)``, in [0, 1].

    Returns:
        (L, 3, K, 7) the new table.
    """
    table = np.asarray(outcome_table, dtype=np.float64)
    p = np.asarray(p_correct, dtype=np.float64)
    if table.ndim != 4 or p.shape != table.shape[:3]:
        raise ValueError(
            f"p_correct must have shape {table.shape[:3]} for an outcome table of shape "
            f"{table.shape}, got {p.shape}"
        )
    if not np.all((p >= 0) & (p <= 1)):
        raise ValueError("p_correct must lie in [0, 1]")
    correct = table[..., IS_CORRECT] + 1e-12
    failed = table[..., ~IS_CORRECT] + 1e-12
    out = np.empty_like(table)
    out[..., IS_CORRECT] = correct / correct.sum(-1, keepdims=True) * p[..., None]
    out[..., ~IS_CORRECT] = failed / failed.sum(-1, keepdims=True) * (1 - p)[..., None]
    return out


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * z))  # stable for large |z|


def _unpack(x: np.ndarray, n_levels: int, n_states: int, k: int):
    a = x[:n_levels]
    b = x[n_levels : n_levels + n_states]
    c = x[n_levels + n_states : n_levels + n_states + k]
    return a, b, c, x[n_levels + n_states + k :]


__all__ = [
    "LogisticFit",
    "Moves",
    "additive_logits",
    "fit_logistic",
    "logit",
    "negative_log_posterior",
    "with_correct_probability",
]
