"""Simulation: GOAL, the patient-specific simulator (Sect. 5.2, Alg. 2).

* :mod:`~caresser_gym.sim.goal`: the simulated therapist and patient, the performance tracker
  and the validation loop.
"""
