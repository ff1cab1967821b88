"""The paper's cohort study in simulation: 22 virtual patients, 6 therapist + 6 robot sessions.

Equivalent to `caresser cohort`; here with a smaller cohort so that it runs quickly.

Run: python examples/cohort_study.py [--full]
"""

import sys

from caresser_gym.loop.cohort import cohort_table, run_cohort
from caresser_gym.loop.plots import plot_cohort
from caresser_gym.records.io import markdown_table

size = None if "--full" in sys.argv else {"mci": 2, "mild_dementia": 2}
results = run_cohort("runs/cohort-example", seed=0, size=size)
print(markdown_table(cohort_table(results)))
for path in plot_cohort(results, "runs/cohort-example/plots"):
    print("wrote", path)
