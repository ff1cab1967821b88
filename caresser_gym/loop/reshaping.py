"""How much GOAL's reshaping moves the learnt policy (issue 16: does the tracker act?).

The performance tracker asks GOAL for more help or more challenge (Sect. 5.2): each simulated
move's level is moved one step with probability epsilon. :func:`reshaping_effect` learns the
robot's policy from a neutral GOAL run and from a reshaped one (independent draws, the same
patient and therapist models) and says how far apart the two policies are, over the reachable
states. Run with epsilon = 0 it measures the sampling noise of two neutral runs: the floor a
reshaping must clear to count.

Under the greedy policy a reshaping below epsilon = 0.5 leaves the demonstrator's most frequent
level unchanged, so few states change; under the MCE soft policy the probability moves with
epsilon (:mod:`caresser_gym.learning.policy`).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from caresser_gym.learning.evaluation import expected_attempts
from caresser_gym.learning.policy import LearningConfig, learn
from caresser_gym.sim.goal import GoalConfig, Tracker, simulate
from caresser_gym.task.mdp import ExerciseMDP


class ReshapingEffect(NamedTuple):
    """The reshaped policy against the neutral one, over the reachable states."""

    changed_states: int
    """States whose most likely level differs."""
    level_shift: float
    """Mean change of the expected level (> 0: more assistance)."""
    total_variation: float
    """Mean total-variation distance between the two policies' rows."""
    attempts_change: float
    """Change of the policy's exact expected attempts on the patient model."""


def policy_difference(
    mdp: ExerciseMDP, neutral: np.ndarray, reshaped: np.ndarray
) -> ReshapingEffect:
    """How a reshaped (S, L) policy differs from a neutral one on a patient model.

    Args:
        mdp: the patient model's exact MDP.
        neutral, reshaped: (S, L) action probabilities.
    """
    neutral, reshaped = (np.asarray(p, dtype=np.float64) for p in (neutral, reshaped))
    states = np.flatnonzero(mdp.layout.reachable)
    levels = np.arange(neutral.shape[1])
    a, b = neutral[states], reshaped[states]
    return ReshapingEffect(
        int(np.sum(a.argmax(axis=1) != b.argmax(axis=1))),
        float(np.mean(b @ levels - a @ levels)),
        float(np.mean(0.5 * np.abs(a - b).sum(axis=1))),
        expected_attempts(mdp, reshaped) - expected_attempts(mdp, neutral),
    )


def reshaping_effect(
    outcome_table: np.ndarray,
    level_table: np.ndarray,
    mode: Tracker | str,
    epsilon: float,
    rng: np.random.Generator,
    *,
    goal: GoalConfig = GoalConfig(),
    learning: LearningConfig = LearningConfig(),
) -> ReshapingEffect:
    """Learn from a neutral and from a reshaped GOAL run and compare the two policies.

    Args:
        outcome_table: (L, 3, K, 7) the patient model.
        level_table: (3, K, L) the therapist model.
        mode: the reshaping, ``"help"`` or ``"challenge"``.
        epsilon: its probability per move, in [0, 1] (0: two neutral runs, the noise floor).
        rng: draws both runs.
        goal: GOAL's size (its mode and epsilon are set here).
        learning: MCE-IRL and the policy's form.
    """
    mode = Tracker(mode)
    if mode is Tracker.NEUTRAL:
        raise ValueError("mode must be 'help' or 'challenge': neutral GOAL does not reshape")
    mdp = ExerciseMDP.from_outcome_table(outcome_table)
    policies = []
    for run_mode, run_epsilon in ((Tracker.NEUTRAL, 0.0), (mode, epsilon)):
        run = dataclasses.replace(goal, mode=run_mode, epsilon=run_epsilon)
        episodes = simulate(
            outcome_table,
            level_table,
            run.n_episodes,
            rng,
            mode=run.mode,
            epsilon=run.epsilon,
            patient_argmax=run.patient_argmax,
        )
        policies.append(learn(mdp, episodes, learning).policy.probabilities)
    return policy_difference(mdp, *policies)


__all__ = ["ReshapingEffect", "policy_difference", "reshaping_effect"]
