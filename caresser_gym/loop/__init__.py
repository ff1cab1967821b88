"""The CARESSER loop (Alg. 3, Fig. 4) and the studies built on it (Sects. 7-8).

* :mod:`~caresser_gym.loop.caresser`: the deployable loop for one patient.
* :mod:`~caresser_gym.loop.study`: one patient's study in simulation, in a run directory.
* :mod:`~caresser_gym.loop.cohort`: the 22-patient study in simulation.
* :mod:`~caresser_gym.loop.metrics`: the paper's evaluation measures (Sect. 8.3).
* :mod:`~caresser_gym.loop.plots`: figures of a run and of the cohort.
"""
