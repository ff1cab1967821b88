"""The therapist's moments on his days, on the robot's days and in GOAL's demonstrations.

For every person of replications 0-2 of the study's cohort (10 MCI, 12 mild dementia) in the
paper and calibrated worlds: the mean moment (0 now, 1 after T/3, 2 after 2T/3) over the 12
(ES, ATT) of the therapist's ``TimingRule`` on the person's true chances on their first
therapist day and their first robot day, of the waits the timing loop's GOAL therapist
demonstrates (``Caresser.goal_timing``: his logged waits, the rule on the loop's model
elsewhere), of the rule on the loop's model alone (what an earlier loop used), and the share of
the (ES, ATT) where each of the last two is the robot day's moment. Writes moments.csv beside
this file; no learning, about a minute.

Run: python docs/study/timing/moments.py
"""

import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from caresser_gym.loop.caresser import CaresserConfig
from caresser_gym.patients.world import cohort_of
from caresser_gym.records.io import markdown_table
from caresser_gym.sim.goal import TimingRule
from caresser_gym.studies.replication import STUDY_SESSIONS, VARIANTS, _therapist_phase

RULE = TimingRule()


def person_moments(world: str, seed: int) -> list[dict]:
    rows = []
    for person in cohort_of(world, seed, 10, 12):
        questionnaire, logs, _ = _therapist_phase(person, seed, STUDY_SESSIONS, RULE)
        loop = VARIANTS["timing"].make(questionnaire, logs, CaresserConfig())
        model = loop.offline_profile().outcome_table  # what the offline phase plans with
        demonstrated = loop.goal_timing().at_es_att(model)
        on_model = RULE.table(model)
        robot_day = RULE.table(person.outcome_table("robot", 1))
        rows.append(
            {
                "world": world,
                "seed": seed,
                "group": person.group,
                "therapist_day": RULE.table(person.outcome_table("therapist", 1)).mean(),
                "robot_day": robot_day.mean(),
                "demonstrated": demonstrated.mean(),
                "rule_on_model": on_model.mean(),
                "demonstrated_is_robot_day": np.mean(demonstrated == robot_day),
                "rule_on_model_is_robot_day": np.mean(on_model == robot_day),
            }
        )
    return rows


if __name__ == "__main__":
    warnings.simplefilter("ignore")
    rows = [
        row
        for world in ("paper", "calibrated")
        for s in range(3)
        for row in person_moments(world, s)
    ]
    table = (
        pd.DataFrame(rows).groupby("world", sort=False).mean(numeric_only=True).drop(columns="seed")
    )
    table.round(3).to_csv(Path(__file__).with_name("moments.csv"))
    print(markdown_table(table.round(3).reset_index()))
