"""Patients: who plays the exercise.

* :mod:`~caresser_gym.patients.profile`: a patient's networks and exercise, the bundled default
  patient, and the one resolver of patient specifications.
* :mod:`~caresser_gym.patients.virtual`: virtual patients and therapists with a known truth, and
  the study's cohort.
* :mod:`~caresser_gym.patients.world`: the virtual world of a simulated study (its legacy and
  paper presets), the people of a replication and their random streams.
"""
