"""caresser-gym: the CARESSER framework (Andriella et al.) as a Gymnasium toolkit.

Importing the package registers ``Caresser-v0`` (and its native vector env) with Gymnasium;
``gym.make("caresser_gym:Caresser-v0")`` works without the import. The names below are
imported lazily, on first use, so that ``import caresser_gym`` stays fast: pgmpy, JAX and
matplotlib load only where they are needed.
"""

import importlib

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

_LAZY = {
    "CaresserEnv": "caresser_gym.env",
    "CaresserVectorEnv": "caresser_gym.env",
    "RewardWeights": "caresser_gym.mdp",
    "ExerciseMDP": "caresser_gym.mdp",
    "StateLayout": "caresser_gym.mdp",
    "GoalConfig": "caresser_gym.goal",
    "Tracker": "caresser_gym.goal",
    "run_goal": "caresser_gym.goal",
    "validated_goal": "caresser_gym.goal",
    "Questionnaire": "caresser_gym.bn.questionnaire",
    "PatientModel": "caresser_gym.bn.models",
    "TherapistModel": "caresser_gym.bn.models",
    "PatientProfile": "caresser_gym.patients",
    "default_patient": "caresser_gym.patients",
    "load_profile": "caresser_gym.patients",
    "Policy": "caresser_gym.policy",
    "LearningConfig": "caresser_gym.policy",
    "learn": "caresser_gym.policy",
    "Caresser": "caresser_gym.pipeline",
    "CaresserConfig": "caresser_gym.pipeline",
    "run_study": "caresser_gym.pipeline",
    "run_cohort": "caresser_gym.pipeline",
}

__all__ = ["ENV_ID", "__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'caresser_gym' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
