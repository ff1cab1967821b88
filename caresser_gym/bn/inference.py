"""Inference in the two networks: compiled numpy tables, and pgmpy's exact inference.

Every hot path (GOAL, the environment, the exact MDP model) reads the compiled tables, built
once per model; pgmpy's variable elimination is the reference they are tested against, and is
what the original code called at every simulated step.

For the patient network of Eq. 1 the query of Sect. 5.1 has a closed form::

    P(PA | TAB, ES, ATT) = P(PA | TAB) P(ATT | PA) P(ES | PA) / Z(TAB, ES, ATT)

with ``Z`` the sum of the numerator over PA. The therapist network's query
``P(TAB | ES, ATT)`` is its CPD (Sect. 5.1: "directly accessible from the CPD table").
"""

from __future__ import annotations

import numpy as np

from caresser_gym._checks import check_number
from caresser_gym.bn.models import ATT, ES, PA, TAB, PatientModel, TherapistModel
from caresser_gym.task.exercise import PA_TO_OUTCOME, Outcome
from caresser_gym.task.mdp import StateLayout

IS_CORRECT = PA_TO_OUTCOME == Outcome.CORRECT
"""(7,) True for the three correct PA states (Table 2)."""


class ImpossibleEvidenceError(ValueError):
    """Some evidence combination has probability zero, so a conditional is undefined."""


def patient_outcome_table(model: PatientModel) -> np.ndarray:
    """Compile ``P(PA | TAB, ES, ATT)``.

    Returns:
        (L, 3, K, 7) array ``table[tab, es, att, pa]``; each ``table[tab, es, att]`` sums to 1.

    Raises:
        ValueError: when the network gives some evidence combination probability zero, so
            that the conditional is undefined; the message lists the combinations.
    """
    joint = (
        model.pa_given_tab.T[:, None, None, :]
        * model.es_given_pa[None, :, None, :]
        * model.att_given_pa[None, None, :, :]
    )
    evidence = joint.sum(axis=-1, keepdims=True)
    impossible = np.argwhere(evidence[..., 0] <= 0)
    if len(impossible):
        names = model.states
        combos = [
            f"({TAB}={names[TAB][t]}, {ES}={names[ES][e]}, {ATT}={names[ATT][a]})"
            for t, e, a in impossible[:5]
        ]
        more = f" and {len(impossible) - 5} more" if len(impossible) > 5 else ""
        raise ImpossibleEvidenceError(
            "the patient network gives probability 0 to the evidence "
            f"{', '.join(combos)}{more}, so P(PA | TAB, ES, ATT) is undefined there: every "
            "patient action is ruled out by P(PA | TAB), P(ATT | PA) or P(ES | PA). Make the "
            "CPDs positive (e.g. smooth them with a floor) or add the missing data."
        )
    table = joint / evidence
    table.flags.writeable = False
    return table


def therapist_level_table(model: TherapistModel) -> np.ndarray:
    """Compile ``P(TAB | ES, ATT)``.

    Returns:
        (3, K, L) array ``table[es, att, tab]``; each ``table[es, att]`` sums to 1.
    """
    table = np.ascontiguousarray(np.moveaxis(model.tab_given_es_att, 0, -1))
    table.flags.writeable = False
    return table


def preferred_levels(level_table: np.ndarray, layout: StateLayout) -> np.ndarray:
    """The therapist's preferred level in every MDP state.

    The preferred level at (ES, ATT) is the most likely level of ``P(TAB | ES, ATT)`` (the
    lowest on ties); GOAL's neutral therapist gives it (Alg. 2), a virtual therapist rates the
    robot by it, and Fig. 12a compares therapists by it.

    Args:
        level_table: (3, K, L) compiled ``P(TAB | ES, ATT)`` (:func:`therapist_level_table`).
        layout: the MDP's state layout (K must match the table).

    Returns:
        (S,) level indices, lev_0 in the terminal state (no assistance is given there).
    """
    levels = layout.at_es_att(np.asarray(level_table).argmax(axis=-1))
    levels[layout.terminal] = 0
    return levels


def correct_probability(outcome_table: np.ndarray) -> np.ndarray:
    """``P(correct | TAB, ES, ATT)``: the three correct PA states of a compiled table summed.

    Args:
        outcome_table: (L, 3, K, 7) ``P(PA | TAB, ES, ATT)`` (:func:`patient_outcome_table`).

    Returns:
        (L, 3, K) probabilities.
    """
    table = np.asarray(outcome_table, dtype=np.float64)
    if table.ndim != 4 or table.shape[-1] != len(IS_CORRECT):
        raise ValueError(f"outcome_table must have shape (L, 3, K, 7), got {table.shape}")
    return table[..., IS_CORRECT].sum(axis=-1)


def challenge_point(p_correct: np.ndarray, target: float) -> np.ndarray:
    """The challenge point at every (ES, ATT): the least assistance that is enough.

    Guadagnoli and Lee's challenge point (the paper's Sect. 8.3.4: a task should be neither
    too easy nor too hard): at (ES, ATT) the lowest level ``l`` (levels are ordered from no
    assistance, lev_0, to the most, Table 1) with ``P(correct | l, ES, ATT) >= target``; where
    no level reaches the target, the level with the highest P(correct) (the lowest on ties).

    Args:
        p_correct: (L, 3, K) ``P(correct | TAB, ES, ATT)`` (:func:`correct_probability`), or
            (..., L, 3, K) for a stack of them.
        target: p*, the success probability the assistance should reach, in (0, 1).

    Returns:
        (3, K) level indices (or (..., 3, K)).

    Example:
        >>> p = np.array([0.1, 0.3, 0.6])[:, None, None] * np.ones((3, 3, 4))
        >>> challenge_point(p, 0.25)[0].tolist(), challenge_point(p, 0.9)[0].tolist()
        ([1, 1, 1, 1], [2, 2, 2, 2])
    """
    check_number("target", target, low=0, high=1, low_open=True, high_open=True)
    p = np.asarray(p_correct, dtype=np.float64)
    if p.ndim < 3:
        raise ValueError(f"p_correct must have shape (L, 3, K), got {p.shape}")
    level_axis = p.ndim - 3
    enough = p >= target
    first = enough.argmax(axis=level_axis)
    return np.where(enough.any(axis=level_axis), first, p.argmax(axis=level_axis))


def query_patient(network, tab: str, es: str, att: str) -> np.ndarray:
    """``P(PA | TAB=tab, ES=es, ATT=att)`` by pgmpy variable elimination.

    Args:
        network: the pgmpy ``DiscreteBayesianNetwork`` of a patient
            (:func:`caresser_gym.bn.network.patient_network`).

    Returns:
        (7,) probabilities in ``PA_NAMES`` order.
    """
    return _query(network, PA, {TAB: tab, ES: es, ATT: att})


def query_therapist(network, es: str, att: str) -> np.ndarray:
    """``P(TAB | ES=es, ATT=att)`` by pgmpy variable elimination, in level order."""
    return _query(network, TAB, {ES: es, ATT: att})


def _query(network, variable: str, evidence: dict[str, str]) -> np.ndarray:
    from pgmpy.inference import VariableElimination

    factor = VariableElimination(network).query([variable], evidence=evidence, show_progress=False)
    order = network.get_cpds(variable).state_names[variable]
    got = factor.state_names[variable]
    return np.array([factor.values[got.index(name)] for name in order])
