"""What a persona saves, in the virtual study (issue 28 item 2): answers and policy quality.

For every virtual patient of a replication (the study's cohort, :func:`~caresser_gym.patients.
world.cohort_of`), the therapist answers the questionnaire and leads six sessions exactly as in
:func:`caresser_gym.studies.replication.run_replication`. The offline phase (questionnaire +
the first k therapist sessions -> networks -> GOAL -> MCE-IRL -> policy) is then run from four
questionnaires (:data:`CONDITIONS`), with the same GOAL stream for each (paired):

* ``full``: the therapist's own answers (all of them given from scratch);
* ``persona``: the patient's group's persona as it is (:mod:`caresser_gym.personas`), no edit;
* ``persona-edited``: the persona with the answers that are 2 or more score points from the
  therapist's own set to his (a therapist who only fixes what is clearly wrong; an assumption
  about how a persona is used);
* ``uninformative``: every answer 2.5 (:func:`~caresser_gym.personas.uninformative_questionnaire`).

Measured per patient (:func:`persona_replication`): ``answers_changed``, the answers the
therapist gives or changes (``full``: all K + 3 + L + K L = 42; ``persona``: those that differ
from his own, which he would change to get ``full``; ``persona-edited``: those he changed;
``uninformative``: those that differ from 2.5); ``agreement``, Eq. 2's action match of the
offline policy with the therapist's preference in the first robot session, on the 43 reachable
states; ``distance``, the model distance (:func:`~caresser_gym.studies.metrics.model_distance`)
of the offline patient model from the true patient in that session. :func:`persona_table`
gives each condition's means over replications with 95% t-intervals, and its paired differences
from ``full`` (per replication, the mean over patients of the difference).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from caresser_gym import stats
from caresser_gym.bn.questionnaire import changed_answers
from caresser_gym.learning.evaluation import action_match
from caresser_gym.loop.caresser import Caresser, CaresserConfig
from caresser_gym.patients.virtual import STUDY_SIZE
from caresser_gym.patients.world import STREAMS, cohort_of, person_rng
from caresser_gym.personas import PERSONAS, load_persona, uninformative_questionnaire
from caresser_gym.records.folders import FolderKind
from caresser_gym.studies.metrics import model_distance
from caresser_gym.studies.replication import STUDY_SESSIONS, _therapist_phase

CONDITIONS = ("full", "persona", "persona-edited", "uninformative")
"""The questionnaires the offline phase starts from (module docstring)."""
DEMONSTRATIONS = (1, 6)
"""Therapist sessions folded in: one (the questionnaire matters most) and the paper's six."""
EDIT_THRESHOLD = 2.0
"""``persona-edited``: the therapist changes the answers at least this far from his own."""

PERSONA_STUDY_FORMAT = "caresser-persona-study/1"
PERSONA_STUDY_DIRECTORY = FolderKind(
    what="persona-study directory",
    marker="persona-study.json",
    format=PERSONA_STUDY_FORMAT,
    schema="persona-study-folder",
    owned=("persona-study.json", "rows.csv", "table.md"),
    command="caresser persona-study",
)
"""What ``caresser persona-study --out`` writes: a new or empty directory becomes one (its
marker), a rerun replaces its ``rows.csv`` and ``table.md``, and any other non-empty directory
is refused, so that a user's files of those names are never overwritten."""

_PERSONA_OF_GROUP = {p.group: p.name for p in PERSONAS.values()}


def persona_replication(
    seed: int,
    *,
    world: str = "paper",
    config: CaresserConfig = CaresserConfig(),
    demonstrations: Sequence[int] = DEMONSTRATIONS,
    n_mci: int = STUDY_SIZE["mci"],
    n_mild_dementia: int = STUDY_SIZE["mild_dementia"],
) -> pd.DataFrame:
    """One replication: every patient's offline policy from every questionnaire of
    :data:`CONDITIONS` (module docstring).

    Args:
        seed: the replication's seed (the people and streams of ``run_replication``'s).
        world: the virtual world (:data:`caresser_gym.patients.world.WORLDS`).
        config: the loop's settings (its offline phase is used).
        demonstrations: numbers of therapist sessions (each in 1..6) to fold in.
        n_mci, n_mild_dementia: patients per group.

    Returns:
        One row per patient x condition x demonstrations: ``seed``, ``patient``, ``group``,
        ``condition``, ``demonstrations``, ``answers_changed``, ``agreement``, ``distance``.

    Raises:
        ValueError: a number of demonstrations outside 1..6.
    """
    demonstrations = list(demonstrations)
    bad = [k for k in demonstrations if not (isinstance(k, int) and 1 <= k <= STUDY_SESSIONS)]
    if bad or not demonstrations:
        raise ValueError(
            f"demonstrations must be therapist-session counts in 1..{STUDY_SESSIONS}, got "
            f"{demonstrations}"
        )
    rows = []
    for person in cohort_of(world, seed, n_mci, n_mild_dementia):
        own, logs, _ = _therapist_phase(person, seed, STUDY_SESSIONS)
        persona = load_persona(_PERSONA_OF_GROUP[person.group])
        mine, theirs = own.answers(), persona.answers()
        far = {p: v for p, v in mine.items() if abs(v - theirs[p]) >= EDIT_THRESHOLD}
        questionnaires = {
            "full": (own, len(mine)),
            "persona": (persona, len(changed_answers(persona, own))),
            "persona-edited": (persona.with_answers(far), len(far)),
            "uninformative": (
                uninformative := uninformative_questionnaire(
                    own.n_levels, own.max_attempts, rule=own.rule, digits=own.digits
                ),
                len(changed_answers(uninformative, own)),
            ),
        }
        truth, preferred = person.outcome_table("robot", 1), person.preference("robot", 1)
        live = np.flatnonzero(person.layout.reachable)
        for condition, (questionnaire, answers) in questionnaires.items():
            for k in demonstrations:
                rng = person_rng(seed, person.index, 0, STREAMS["learning"])  # paired
                result = Caresser(questionnaire, logs[:k], config).offline(rng)
                rows.append(
                    {
                        "seed": seed,
                        "patient": person.index,
                        "group": person.group,
                        "condition": condition,
                        "demonstrations": k,
                        "answers_changed": answers,
                        "agreement": action_match(result.learned.policy.levels, preferred, live),
                        "distance": model_distance(result.outcome_table, truth),
                    }
                )
    return pd.DataFrame(rows)


MEASURES = {
    "answers_changed": (0.0, math.inf),
    "agreement": (0.0, 1.0),
    "distance": (0.0, 1.0),
}
"""The measures of :func:`persona_replication`, with the range each cannot leave."""


def persona_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Each condition's measures over replications, and its paired difference from ``full``.

    Args:
        rows: :func:`persona_replication`'s rows of R >= 2 replications (``seed`` tells them
            apart).

    Returns:
        One row per demonstrations x condition: for each measure its mean over replications
        (of the mean over patients) with the 95% t-interval (``<m>``, ``<m>_low``,
        ``<m>_high``), and for agreement and distance the paired difference from ``full`` with
        its interval (``<m>_vs_full``, ``..._low``, ``..._high``); ``replications``.
    """
    per_seed = rows.groupby(["demonstrations", "condition", "seed"])[list(MEASURES)].mean()
    n = rows["seed"].nunique()
    out = []
    for (k, condition), frame in per_seed.groupby(level=["demonstrations", "condition"]):
        row = {"demonstrations": int(k), "condition": condition, "replications": n}
        for measure, bounds in MEASURES.items():
            i = stats.mean_interval(frame[measure].to_numpy(), bounds=bounds)
            row |= {measure: i.mean, f"{measure}_low": i.low, f"{measure}_high": i.high}
        full = per_seed.loc[(k, "full")]
        for measure in ("agreement", "distance"):
            if condition == "full":
                continue
            d = stats.paired_difference(frame[measure].to_numpy(), full[measure].to_numpy())
            row |= {
                f"{measure}_vs_full": d.difference,
                f"{measure}_vs_full_low": d.ci_low,
                f"{measure}_vs_full_high": d.ci_high,
            }
        out.append(row)
    order = {c: i for i, c in enumerate(CONDITIONS)}
    table = pd.DataFrame(out)
    return table.sort_values(
        ["demonstrations", "condition"], key=lambda c: c.map(order) if c.name == "condition" else c
    ).reset_index(drop=True)


def answers_by_group(rows: pd.DataFrame) -> pd.DataFrame:
    """The answers the therapist changes in each group's persona, over replications.

    Args:
        rows: :func:`persona_replication`'s rows of R >= 2 replications.

    Returns:
        One row per group x persona condition (``persona``, ``persona-edited``): the mean over
        replications of the mean over the group's patients, its 95% t-interval
        (``answers_changed``, ``_low``, ``_high``) and ``patients`` per replication.
    """
    chosen = rows[rows["condition"].isin(["persona", "persona-edited"])]
    chosen = chosen[chosen["demonstrations"] == chosen["demonstrations"].min()]  # the same for all
    out = []
    for (group, condition), frame in chosen.groupby(["group", "condition"]):
        per_seed = frame.groupby("seed")["answers_changed"].mean().to_numpy()
        i = stats.mean_interval(per_seed, bounds=MEASURES["answers_changed"])
        patients = int(frame.groupby("seed")["patient"].nunique().iloc[0])
        out.append(
            {
                "group": group,
                "condition": condition,
                "patients": patients,
                "answers_changed": i.mean,
                "answers_changed_low": i.low,
                "answers_changed_high": i.high,
            }
        )
    return pd.DataFrame(out)


def markdown(table: pd.DataFrame, by_group: pd.DataFrame | None = None) -> str:
    """:func:`persona_table` (and :func:`answers_by_group`) as the results page prints them:
    ``mean [low, high]`` cells."""

    def cell(row: pd.Series, name: str, digits: int) -> str:
        if name not in row or pd.isna(row[name]):
            return "-"
        return f"{row[name]:.{digits}f} [{row[f'{name}_low']:.{digits}f}, {row[f'{name}_high']:.{digits}f}]"

    lines = [
        "| therapist sessions | questionnaire | answers given or changed | agreement (Eq. 2) "
        "| agreement - full | model distance | distance - full |",
        "|---|---|---|---|---|---|---|",
    ]
    for _, row in table.iterrows():
        lines.append(
            f"| {row['demonstrations']} | {row['condition']} | {cell(row, 'answers_changed', 1)} "
            f"| {cell(row, 'agreement', 3)} | {cell(row, 'agreement_vs_full', 3)} "
            f"| {cell(row, 'distance', 3)} | {cell(row, 'distance_vs_full', 3)} |"
        )
    if by_group is not None:
        lines += [
            "",
            "| group | questionnaire | patients per replication | answers changed (of 42) |",
            "|---|---|---|---|",
        ]
        for _, row in by_group.iterrows():
            lines.append(
                f"| {row['group']} | {row['condition']} | {row['patients']} "
                f"| {cell(row, 'answers_changed', 1)} |"
            )
    return "\n".join(lines) + "\n"


__all__ = [
    "CONDITIONS",
    "DEMONSTRATIONS",
    "EDIT_THRESHOLD",
    "answers_by_group",
    "markdown",
    "persona_replication",
    "persona_table",
]
