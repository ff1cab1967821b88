"""GOAL throughput: simulated patient moves per second (issue 3, "Benchmarks").

Two implementations of Alg. 2 on the bundled default patient, in help mode (epsilon = 0.3, so
the therapist's level is sampled too):

* ``caresser_gym.sim.goal.simulate``: compiled numpy tables, all 10,000 episodes at once;
* a straightforward loop written here that asks pgmpy's ``VariableElimination`` for
  ``P(TAB | ES, ATT)`` and ``P(PA | TAB, ES, ATT)`` at every move, as the original code did
  (it built the inference object inside every query; this baseline builds one per network,
  so it is a little faster than the original). It runs fewer episodes.

Run with ``python -m pytest benchmarks/test_bench_goal.py --benchmark-only``; moves/s of both
and their ratio are in ``extra_info``. Target: at least 1,000,000 moves/s for the numpy GOAL.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from caresser_gym.bn.inference import patient_outcome_table, therapist_level_table
from caresser_gym.patients.profile import default_patient
from caresser_gym.sim.goal import Tracker, simulate
from caresser_gym.task.exercise import ES_NAMES, PA_NAMES, PA_TO_OUTCOME, attempt_names, level_names

N_EPISODES = 10_000
N_BASELINE_EPISODES = 20
EPSILON = 0.3
TARGET_MOVES_PER_S = 1_000_000
_ES_OF_TOKENS = (0, 0, 1, 1, 2)
_RESULTS: dict[str, float] = {}


def pgmpy_goal(
    patient, therapist, n_episodes: int, rng: np.random.Generator, *, epsilon: float
) -> int:
    """Alg. 2 in help mode, one move at a time, querying pgmpy at every move.

    Returns:
      The number of simulated patient moves.
    """
    from pgmpy.inference import VariableElimination

    from caresser_gym.bn.network import patient_network, therapist_network

    patient_inference = VariableElimination(patient_network(patient))
    therapist_inference = VariableElimination(therapist_network(therapist))
    levels, attempts = level_names(patient.n_levels), attempt_names(patient.max_attempts)

    def query(inference, variable, evidence, order):
        factor = inference.query([variable], evidence=evidence, show_progress=False)
        names = factor.state_names[variable]
        return np.array([factor.values[names.index(name)] for name in order])

    moves = 0
    for _ in range(n_episodes):
        tokens, attempt = 0, 1
        while tokens < 5:
            es, att = ES_NAMES[_ES_OF_TOKENS[tokens]], attempts[attempt - 1]
            p_level = query(therapist_inference, "TAB", {"ES": es, "ATT": att}, levels)
            level = int(np.argmax(p_level))
            if rng.random() < epsilon:  # help: one level more assistive
                level = min(level + 1, len(levels) - 1)
            p_pa = query(
                patient_inference, "PA", {"TAB": levels[level], "ES": es, "ATT": att}, PA_NAMES
            )
            pa = rng.choice(len(PA_NAMES), p=p_pa / p_pa.sum())
            moves += 1
            if PA_TO_OUTCOME[pa] == 0 or attempt == patient.max_attempts:
                tokens, attempt = tokens + 1, 1
            else:
                attempt += 1
    return moves


@pytest.fixture(scope="module")
def profile():
    return default_patient()


def seconds(benchmark) -> float | None:
    """Median seconds per round of a finished benchmark; None when timing is off
    (``--benchmark-disable``: a smoke run, which runs each function once)."""
    return None if benchmark.stats is None else float(benchmark.stats["median"])


@pytest.mark.benchmark(group="goal")
def test_pgmpy_goal_moves_per_second(benchmark, profile):
    moves = benchmark.pedantic(
        pgmpy_goal,
        args=(profile.patient, profile.therapist, N_BASELINE_EPISODES, np.random.default_rng(0)),
        kwargs={"epsilon": EPSILON},
        rounds=3,
        warmup_rounds=1,
    )
    if seconds(benchmark) is None:
        return
    rate = moves / seconds(benchmark)
    _RESULTS["pgmpy"] = rate
    benchmark.extra_info.update(episodes=N_BASELINE_EPISODES, moves=moves, moves_per_s=round(rate))


@pytest.mark.benchmark(group="goal")
def test_numpy_goal_moves_per_second(benchmark, profile):
    outcomes, levels = (
        patient_outcome_table(profile.patient),
        therapist_level_table(profile.therapist),
    )
    rng = np.random.default_rng(0)
    episodes = benchmark.pedantic(
        simulate,
        args=(outcomes, levels, N_EPISODES, rng),
        kwargs={"mode": Tracker.HELP, "epsilon": EPSILON},
        rounds=20,
        warmup_rounds=2,
    )
    moves = int(episodes.mask.sum())
    assert moves > 0
    if seconds(benchmark) is None:
        return
    rate = moves / seconds(benchmark)
    if "pgmpy" not in _RESULTS:  # run alone (-k): time the baseline here
        start = time.perf_counter()
        baseline_moves = pgmpy_goal(
            profile.patient, profile.therapist, 5, np.random.default_rng(0), epsilon=EPSILON
        )
        _RESULTS["pgmpy"] = baseline_moves / (time.perf_counter() - start)
    benchmark.extra_info.update(
        episodes=N_EPISODES,
        moves=moves,
        moves_per_s=round(rate),
        pgmpy_moves_per_s=round(_RESULTS["pgmpy"]),
        speedup_vs_pgmpy=round(rate / _RESULTS["pgmpy"], 1),
        target_moves_per_s=TARGET_MOVES_PER_S,
        meets_target=rate >= TARGET_MOVES_PER_S,
    )
