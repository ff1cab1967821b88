"""RL baselines on ``Caresser-v0`` and the IRL-versus-RL comparison protocol.

* :mod:`~caresser_gym.baselines.configs`: typed frozen configs of PPO, A2C, DQN (on one SB3
  base) and Q-learning; budgets and training runs.
* :mod:`~caresser_gym.baselines.sb3`: PPO, A2C and DQN from stable-baselines3 (the ``rl`` extra).
* :mod:`~caresser_gym.baselines.qlearning`: tabular Q-learning on the native vector env, and
  :func:`train` for any method.
* :mod:`~caresser_gym.baselines.protocol`: the comparison (expert, IRL, RL, references).
* :mod:`~caresser_gym.baselines.stats`: means and t-intervals over seeds, result files.

The names below are the package's public API (``from caresser_gym import baselines``).
"""

from caresser_gym.baselines.configs import (
    DEFAULT_CONFIGS,
    INSTALL_HINT,
    RL_METHODS,
    SB3_METHODS,
    A2CConfig,
    ActorCriticConfig,
    DQNConfig,
    PPOConfig,
    QLearningConfig,
    RLConfig,
    SB3Config,
)
from caresser_gym.baselines.protocol import (
    IRL_METHOD,
    REFERENCE_METHODS,
    RESULT_COLUMNS,
    ComparisonConfig,
    ComparisonSetup,
    compare,
    fit_irl,
    make_setup,
    random_linear_reward,
    run_irl,
    run_references,
    run_rl,
    sample_expert_demonstrations,
    train,
    warm_up_irl,
)
from caresser_gym.baselines.qlearning import train_q_learning
from caresser_gym.baselines.sb3 import Checkpoint, TrainingRun, sb3_policy_table, train_sb3
from caresser_gym.baselines.stats import confidence_interval, summarise, to_records, write_results

__all__ = [
    "DEFAULT_CONFIGS",
    "INSTALL_HINT",
    "IRL_METHOD",
    "REFERENCE_METHODS",
    "RESULT_COLUMNS",
    "RL_METHODS",
    "SB3_METHODS",
    "A2CConfig",
    "ActorCriticConfig",
    "Checkpoint",
    "ComparisonConfig",
    "ComparisonSetup",
    "DQNConfig",
    "PPOConfig",
    "QLearningConfig",
    "RLConfig",
    "SB3Config",
    "TrainingRun",
    "compare",
    "confidence_interval",
    "fit_irl",
    "make_setup",
    "random_linear_reward",
    "run_irl",
    "run_references",
    "run_rl",
    "sample_expert_demonstrations",
    "sb3_policy_table",
    "summarise",
    "to_records",
    "train",
    "train_q_learning",
    "train_sb3",
    "warm_up_irl",
    "write_results",
]
