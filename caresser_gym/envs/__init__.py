"""Gymnasium environments of the exercise (``Caresser-v0``).

* :mod:`~caresser_gym.envs.caresser`: the single environment.
* :mod:`~caresser_gym.envs.vector`: the native vector environment.
* :mod:`~caresser_gym.envs.render`: text and image pictures of the board.
"""
