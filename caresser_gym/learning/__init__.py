"""The learning component (Sect. 5.3, Alg. 3 lines 6-8), through :mod:`irl`.

* :mod:`~caresser_gym.learning.policy`: policies (JSON), MCE-IRL and planning.
* :mod:`~caresser_gym.learning.evaluation`: exact and Monte-Carlo policy evaluation.
"""
