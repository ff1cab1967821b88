"""Does learning *when* to assist help? The timing variant paired against the level-only robot.

For every virtual patient of a cohort (:func:`caresser_gym.patients.virtual.cohort`) the robot
learns twice from GOAL episodes on the person's true networks (their patient network at
session 1 and their therapist's hidden preference; the therapist's waits follow
:class:`caresser_gym.sim.goal.TimingRule` on the patient's true unassisted chances):

* ``level-only``: today's CARESSER, the level offered at the start of every move;
* ``timing``: the timing model (``docs/design/timing.md``), a level and a moment.

Both policies are then evaluated exactly on the patient's true timing model, the level-only
policy as the timed policy that always offers now, so the two arms meet the same people with
the same dynamics. This is the offline phase on the true networks (no questionnaire noise, no
session updates), a first measurement of what timing changes; the full virtual study has it
as the ``timing`` variant (:mod:`caresser_gym.studies.replication`).

Measures per patient and arm (per exercise, exact expectations unless said otherwise):

* ``attempts``: expected patient moves;
* ``offers``: expected assistance offers the patient saw (levels above lev_0);
* ``offers_saved``: expected planned assistance offers the patient did not need (they moved
  before the moment), 0 for the level-only robot;
* ``wait_agreement``: share of the robot's moves whose moment is the therapist's;
* ``rating``: the virtual therapist's mean H1 rating of the levels (5 - |level - preferred|);
* ``sd_attempts``: the SD of attempts over ``sessions`` sampled exercises (the same random
  numbers in both arms).

Run it with ``python -m caresser_gym.studies.timing`` (``--help`` for the options).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np
import pandas as pd

from caresser_gym._checks import check_int, check_seed
from caresser_gym.bn.inference import patient_outcome_table, therapist_level_table
from caresser_gym.learning.evaluation import expected_attempts, policy_return
from caresser_gym.learning.policy import LearningConfig, learn
from caresser_gym.patients.virtual import STUDY_SIZE, cohort
from caresser_gym.records.io import markdown_table
from caresser_gym.sim.goal import TimingRule, rollout, simulate, timed_policy
from caresser_gym.stats import mean_interval, paired_difference
from caresser_gym.task.mdp import ExerciseMDP
from caresser_gym.task.timing import N_MOMENTS, offer_made

ARMS = ("level-only", "timing")
MEASURES = ("attempts", "offers", "offers_saved", "wait_agreement", "rating", "sd_attempts")


def _measures(
    mdp: ExerciseMDP,
    policy: np.ndarray,
    moments: np.ndarray,
    preferred: np.ndarray,
    rng: np.random.Generator,
    sessions: int,
) -> dict[str, float]:
    """The module docstring's measures of an (S, 3 L) policy on a patient's timed model."""
    n_levels = mdp.n_levels
    action = np.arange(mdp.n_actions)
    level, moment = action % n_levels, action // n_levels
    assisted = (level > 0)[None, :]  # (1, A) lev_0 is no assistance
    made = np.einsum("sap,ap->sa", mdp.outcome_probs, offer_made(N_MOMENTS)[moment])  # (S, A)
    made = np.clip(made, 0.0, 1.0)  # a sum of probabilities may round past 1
    attempts = expected_attempts(mdp, policy)
    per_move = {
        "offers": made * assisted,
        "offers_saved": (1 - made) * assisted,
        "wait_agreement": (moment[None, :] == moments[:, None]).astype(np.float64),
        "rating": 5.0 - np.minimum(np.abs(level[None, :] - preferred[:, None]), 4),
    }
    out = {"attempts": attempts}
    for name, reward in per_move.items():
        total = policy_return(mdp, policy, reward)
        out[name] = total / attempts if name in ("wait_agreement", "rating") else total
    played = rollout(mdp.outcome_probs, policy, sessions, rng)
    out["sd_attempts"] = float(np.std(played.attempts, ddof=1))
    return out


def timing_comparison(
    seed: int,
    *,
    size: dict[str, int] | None = None,
    n_episodes: int = 250,
    sessions: int = 6,
    rule: TimingRule | None = None,
    learning: LearningConfig = LearningConfig(),
) -> pd.DataFrame:
    """One replication: every patient of the seed's cohort in both arms.

    Args:
        seed: the cohort, GOAL's episodes and the sampled sessions.
        size: patients per group (default: the study's 10 MCI and 12 mild dementia).
        n_episodes: GOAL's episodes per patient and arm.
        sessions: sampled exercises per patient and arm for ``sd_attempts`` (>= 2).
        rule: the virtual therapist's waits (default: :class:`TimingRule`'s defaults).
        learning: MCE-IRL and planning settings.

    Returns:
        One row per (patient, arm): ``seed``, ``patient``, ``arm`` and :data:`MEASURES`.
    """
    check_seed("seed", seed)
    check_int("n_episodes", n_episodes)
    check_int("sessions", sessions, minimum=2)
    rule = TimingRule() if rule is None else rule
    rng = np.random.default_rng(np.random.SeedSequence([seed, 27]))
    people = cohort(rng, size=STUDY_SIZE if size is None else size)
    rows = []
    for index, (patient, therapist) in enumerate(people):
        outcome_table = patient_outcome_table(patient.at_session(1))
        level_table = therapist_level_table(therapist.model)
        timed = ExerciseMDP.from_outcome_table(outcome_table, timing=True)
        level_only = ExerciseMDP.from_outcome_table(outcome_table)
        moments = rule.moments(outcome_table)
        preferred = therapist.preferred_levels(timed.layout)
        goal_seed, play_seed = rng.integers(2**32, size=2)
        for arm in ARMS:
            goal_rng = np.random.default_rng(goal_seed)  # the same GOAL draws in both arms
            if arm == "timing":
                episodes = simulate(outcome_table, level_table, n_episodes, goal_rng, timing=rule)
                policy = learn(timed, episodes, learning).policy.probabilities
            else:
                episodes = simulate(outcome_table, level_table, n_episodes, goal_rng)
                levels = learn(level_only, episodes, learning).policy.probabilities
                policy = timed_policy(levels, np.zeros(timed.n_states, dtype=np.int64))
            measures = _measures(
                timed, policy, moments, preferred, np.random.default_rng(play_seed), sessions
            )
            rows.append({"seed": seed, "patient": index, "arm": arm, **measures})
    return pd.DataFrame(rows)


def summarise(table: pd.DataFrame) -> pd.DataFrame:
    """Per measure: each arm's mean over the replications' cohort means with its 95%
    t-interval, and the paired difference timing - level-only over the replications (the
    patients are paired within each replication, so a replication's mean difference is one
    unit)."""
    means = table.groupby(["seed", "arm"])[list(MEASURES)].mean()
    rows = []
    for measure in MEASURES:
        per_arm = {arm: means.xs(arm, level="arm")[measure] for arm in ARMS}
        row: dict[str, object] = {"measure": measure}
        for arm in ARMS:
            interval = mean_interval(per_arm[arm].to_numpy())
            row[arm] = f"{interval.mean:.3f} [{interval.low:.3f}, {interval.high:.3f}]"
        if len(per_arm["timing"]) >= 2:
            diff = paired_difference(per_arm["timing"].to_numpy(), per_arm["level-only"].to_numpy())
            row["timing - level-only"] = (
                f"{diff.difference:+.3f} [{diff.ci_low:+.3f}, {diff.ci_high:+.3f}]"
            )
            row["p"] = f"{diff.p_value:.3g}"
        rows.append(row)
    return pd.DataFrame(rows)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m caresser_gym.studies.timing", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--replications", type=int, default=5, help="seeds 0 .. N-1")
    parser.add_argument("--episodes", type=int, default=250, help="GOAL episodes per arm")
    args = parser.parse_args(argv)
    check_int("--replications", args.replications)
    tables = [
        timing_comparison(seed, n_episodes=args.episodes) for seed in range(args.replications)
    ]
    print(markdown_table(summarise(pd.concat(tables, ignore_index=True))), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
