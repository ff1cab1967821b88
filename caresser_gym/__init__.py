"""caresser-gym: the CARESSER framework (Andriella et al.) as a Gymnasium toolkit.

Importing the package registers ``Caresser-v0`` (and its native vector env) with Gymnasium;
``gym.make("caresser_gym:Caresser-v0")`` works without the import. Heavy modules (pgmpy, JAX,
matplotlib) are imported only where they are used.
"""

import gymnasium

__version__ = "0.1.0"

ENV_ID = "Caresser-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=ENV_ID,
        entry_point="caresser_gym.env:CaresserEnv",
        vector_entry_point="caresser_gym.env:CaresserVectorEnv",
        max_episode_steps=100,
    )
