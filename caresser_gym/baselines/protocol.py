"""The IRL-versus-RL comparison protocol (documented in the README's "IRL versus RL").

An expert, the MCE (soft-optimal) policy of :func:`irl.soft_value_iteration` under
``rationality`` times a hidden ground-truth reward (the env's ``reward_matrix``, or a random
linear reward in the CARESSER features), gives N demonstrations; IRL is :func:`irl.mce_irl` on
them with :func:`caresser_gym.task.features.caresser_features`, then the greedy planned policy;
RL is each SB3 algorithm (:mod:`caresser_gym.baselines.sb3`) and Q-learning
(:mod:`caresser_gym.baselines.qlearning`) on the true reward with a budget of environment
steps. The references are the optimal policy (value iteration on the exact model, the upper
bound of every learner), the expert and the uniform random policy. Every return is exact
(:mod:`caresser_gym.learning.evaluation`). The result is a tidy :class:`pandas.DataFrame`, one
row per method x seed x budget (:data:`RESULT_COLUMNS`); :func:`caresser_gym.baselines.stats.
summarise` adds the mean and a 95% confidence interval over seeds.

Everything takes explicit seeds or ``numpy.random.Generator``s.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from caresser_gym._checks import check_int, check_number
from caresser_gym.baselines.configs import (
    _CONFIG_TYPES,
    DEFAULT_CONFIGS,
    RL_METHODS,
    SB3_METHODS,
    RLConfig,
    TrainingRun,
    check_budgets,
    check_seed,
)
from caresser_gym.baselines.qlearning import train_q_learning
from caresser_gym.baselines.sb3 import train_sb3
from caresser_gym.learning.evaluation import (
    OptimalPlan,
    evaluation_reward,
    optimal_policy,
    policy_return,
)
from caresser_gym.learning.policy import LearningConfig, fit_reward, irl_mdp, plan
from caresser_gym.loop.metrics import action_match
from caresser_gym.patients.profile import load_profile
from caresser_gym.task.features import caresser_features
from caresser_gym.task.mdp import ExerciseMDP, build_mdp

IRL_METHOD = "mce_irl"
REFERENCE_METHODS = ("optimal", "expert", "random")
GROUND_TRUTHS = ("env", "random-linear")
RESULT_COLUMNS = [
    "method",
    "kind",
    "seed",
    "budget",
    "env_steps",
    "n_demonstrations",
    "demo_transitions",
    "return",
    "normalised_return",
    "action_match",
    "wall_clock_s",
]
"""Columns of :func:`compare`'s table. ``kind`` is ``rl``, ``irl`` or ``reference``;
``budget`` the nominal budget (env steps for RL, demonstrations for IRL, 0 for the references);
``env_steps`` the environment steps used (0 for IRL and the references; an RL checkpoint is
taken at the first vector step that reaches its budget, so Q-learning may overshoot it by
fewer than ``num_envs`` steps); ``n_demonstrations`` and
``demo_transitions`` the demonstrations given (0 for RL); ``return`` the exact expected return
under the true reward; ``normalised_return`` (random policy = 0, optimal = 1);
``action_match`` Eq. 2 against the expert's greedy policy over reachable states (for the
uniform random policy the chance level 1 / A);
``wall_clock_s`` training (or planning) seconds, evaluation excluded."""


def train(
    method: str,
    env_steps: Sequence[int] | int,
    seed: int,
    config: RLConfig | None = None,
    *,
    deterministic: bool = True,
    env_kwargs: dict[str, Any] | None = None,
) -> TrainingRun:
    """Train any RL baseline of :data:`RL_METHODS` (dispatches to :func:`train_sb3` or
    :func:`train_q_learning`)."""
    if method == "q_learning":
        return train_q_learning(env_steps, seed, config, env_kwargs=env_kwargs)  # type: ignore[arg-type]
    if method not in SB3_METHODS:
        raise ValueError(f"method must be one of {list(RL_METHODS)}, got {method!r}")
    return train_sb3(
        method, env_steps, seed, config, deterministic=deterministic, env_kwargs=env_kwargs
    )


# --- the comparison protocol --------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class ComparisonConfig:
    """The IRL-versus-RL comparison (module docstring; README "IRL versus RL").

    Attributes:
        seeds: one run of every method per seed (the seed draws the demonstrations and seeds
            the RL runs).
        n_demonstrations: the numbers N of expert demonstrations given to IRL (the first N of
            one sample per seed, so the sets are nested).
        env_steps: increasing environment-step budgets at which every RL run is evaluated; the
            last is each run's budget.
        methods: the RL methods to run (a subset of :data:`RL_METHODS`); IRL and the references
            (optimal, expert, random) always run.
        ground_truth: the hidden reward: ``"env"`` (the env's ``reward_matrix``) or
            ``"random-linear"`` (theta ~ N(0, I) from ``reward_seed`` in the CARESSER features,
            scaled to max |R| = 1 over live states; the RL envs are made with this reward).
        reward_seed: seed of the random linear reward.
        rationality: beta; the expert is the MCE policy of soft value iteration under beta * R
            (beta = 1 is the plain soft-optimal policy, larger is closer to optimal). The reward's
            per-move scale is about 1 while the best levels' returns differ by hundredths, so
            beta = 1 gives an expert barely better than random; the default 10 gives a stochastic
            but competent expert (its return is reported as the ``expert`` reference).
        patient, patient_seed: the patient (``Caresser-v0``'s arguments).
        deterministic: evaluate the greedy policies of PPO, A2C and DQN (True, as SB3's
            ``evaluate_policy(deterministic=True)``) or their stochastic ones (DQN's
            epsilon-greedy at its current rate); Q-learning and IRL are always evaluated greedily.
        irl: MCE-IRL and planning settings (:class:`caresser_gym.learning.policy.LearningConfig`; greedy
            planning is required).
        rl_configs: per-method configs overriding :data:`DEFAULT_CONFIGS`, as (method, config)
            pairs.
    """

    seeds: tuple[int, ...] = (0, 1, 2)
    n_demonstrations: tuple[int, ...] = (3, 10, 30, 100, 300)
    env_steps: tuple[int, ...] = (1_000, 2_000, 5_000, 10_000, 20_000, 50_000)
    methods: tuple[str, ...] = RL_METHODS
    ground_truth: str = "env"
    reward_seed: int = 0
    rationality: float = 10.0
    patient: str = "default"
    patient_seed: int | None = None
    deterministic: bool = True
    irl: LearningConfig = dataclasses.field(default_factory=LearningConfig)
    rl_configs: tuple[tuple[str, RLConfig], ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.seeds, tuple) or not self.seeds:
            raise ValueError(f"seeds must be a non-empty tuple of ints, got {self.seeds!r}")
        for seed in self.seeds:
            check_seed(seed)
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct, got {self.seeds!r}")
        if not isinstance(self.n_demonstrations, tuple) or not self.n_demonstrations:
            raise ValueError(
                f"n_demonstrations must be a non-empty tuple of positive ints, "
                f"got {self.n_demonstrations!r}"
            )
        for count in self.n_demonstrations:
            check_int("n_demonstrations", count)
        if not isinstance(self.env_steps, tuple):
            raise ValueError(f"env_steps must be a tuple of ints, got {self.env_steps!r}")
        if self.methods:
            check_budgets(self.env_steps)
        if not isinstance(self.methods, tuple) or any(m not in RL_METHODS for m in self.methods):
            raise ValueError(
                f"methods must be a tuple from {list(RL_METHODS)}, got {self.methods!r}"
            )
        if self.ground_truth not in GROUND_TRUTHS:
            raise ValueError(
                f"ground_truth must be one of {list(GROUND_TRUTHS)}, got {self.ground_truth!r}"
            )
        check_seed(self.reward_seed)
        check_number("rationality", self.rationality, low=0, low_open=True)
        if not isinstance(self.irl, LearningConfig):
            raise ValueError(f"irl must be a LearningConfig, got {type(self.irl).__name__}")
        if not self.irl.deterministic or self.irl.infinite:
            raise ValueError(
                "irl must plan greedily over the finite horizon (policy='greedy', "
                f"infinite=False), got {self.irl!r}"
            )
        for entry in self.rl_configs:
            if not isinstance(entry, tuple) or len(entry) != 2 or entry[0] not in RL_METHODS:
                raise ValueError(
                    f"rl_configs must hold (method, config) pairs with a method from "
                    f"{list(RL_METHODS)}, got {entry!r}"
                )
            if not isinstance(entry[1], _CONFIG_TYPES[entry[0]]):
                raise ValueError(
                    f"rl_configs[{entry[0]!r}] must be a {_CONFIG_TYPES[entry[0]].__name__}, "
                    f"got {type(entry[1]).__name__}"
                )

    def rl_config(self, method: str) -> RLConfig:
        """The config of one RL method (an override or the default)."""
        return dict(self.rl_configs).get(method, DEFAULT_CONFIGS[method])


class ComparisonSetup(NamedTuple):
    """What every method of one comparison shares."""

    mdp: ExerciseMDP
    """The exact model under the true reward."""
    reward: np.ndarray
    """(S, A) the hidden true reward (0 in the terminal state)."""
    env_kwargs: dict[str, Any]
    """``Caresser-v0`` arguments of the RL envs (they pay the true reward)."""
    features: np.ndarray
    """(S, A, F) the CARESSER features IRL uses."""
    expert_policy: np.ndarray
    """(H, S, A) the expert's soft-optimal policy."""
    expert_greedy: np.ndarray
    """(S,) the expert's most likely level in each state (at t = 0)."""
    optimal: OptimalPlan
    expert_return: float
    random_return: float


def random_linear_reward(mdp: ExerciseMDP, seed: int) -> np.ndarray:
    """(S, A) ``phi . theta`` with theta ~ N(0, I), scaled to max |R| = 1 over live states.

    Args:
        mdp: the exact model (its CARESSER features, :func:`caresser_features`).
        seed: seeds theta's generator.
    """
    features = caresser_features(mdp)
    theta = np.random.default_rng(check_seed(seed)).standard_normal(features.shape[-1])
    reward = features @ theta  # (S, A)
    reward[mdp.layout.terminal] = 0.0
    return reward / np.abs(reward).max()


def make_setup(config: ComparisonConfig = ComparisonConfig()) -> ComparisonSetup:
    """Build the true reward, the expert and the reference returns of a comparison."""
    import irl

    profile = load_profile(config.patient, seed=config.patient_seed)
    env_kwargs: dict[str, Any] = {"patient": profile}
    if config.ground_truth == "env":
        mdp = build_mdp(profile)
        reward = evaluation_reward(mdp)
    else:
        reward = random_linear_reward(build_mdp(profile), config.reward_seed)
        mdp = build_mdp(profile, reward)
        env_kwargs["reward"] = reward
    plan = irl.soft_value_iteration(irl_mdp(mdp, config.irl), config.rationality * reward)
    expert = np.array(plan.policy, dtype=np.float64)
    expert /= expert.sum(axis=-1, keepdims=True)
    uniform = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)
    return ComparisonSetup(
        mdp=mdp,
        reward=reward,
        env_kwargs=env_kwargs,
        features=caresser_features(mdp),
        expert_policy=expert,
        expert_greedy=expert[0].argmax(axis=1),
        optimal=optimal_policy(mdp, reward),
        expert_return=policy_return(mdp, expert, reward),
        random_return=policy_return(mdp, uniform, reward),
    )


def _row(setup: ComparisonSetup, method: str, kind: str, seed: int, policy: np.ndarray, **fields):
    """One tidy result row: the exact return, normalised return and action match of a policy."""
    value = policy_return(setup.mdp, policy, setup.reward)
    span = setup.optimal.value - setup.random_return
    greedy = np.asarray(policy)
    greedy = greedy[0] if greedy.ndim == 3 else greedy
    row = {
        "method": method,
        "kind": kind,
        "seed": int(seed),
        "budget": 0,
        "env_steps": 0,
        "n_demonstrations": 0,
        "demo_transitions": 0,
        "return": value,
        "normalised_return": (value - setup.random_return) / span if span > 0 else float("nan"),
        "action_match": action_match(
            greedy.argmax(axis=1), setup.expert_greedy, setup.mdp.layout.reachable
        ),
        "wall_clock_s": 0.0,
    }
    row.update(fields)
    return row


def run_references(setup: ComparisonSetup, seed: int) -> list[dict[str, Any]]:
    """Rows of the optimal (value iteration), expert and uniform random policies."""
    began = time.perf_counter()
    optimal = optimal_policy(setup.mdp, setup.reward)
    seconds = time.perf_counter() - began
    uniform = np.full((setup.mdp.n_states, setup.mdp.n_actions), 1.0 / setup.mdp.n_actions)
    return [
        _row(setup, "optimal", "reference", seed, optimal.policy, wall_clock_s=seconds),
        _row(setup, "expert", "reference", seed, setup.expert_policy),
        # A uniform policy has no greedy action: its match is the chance level 1 / A.
        _row(setup, "random", "reference", seed, uniform, action_match=1 / setup.mdp.n_actions),
    ]


def sample_expert_demonstrations(setup: ComparisonSetup, n_demonstrations: int, seed: int):
    """N expert demonstrations (an :class:`irl.Demonstrations` of (N, H) numpy arrays)."""
    import irl

    check_int("n_demonstrations", n_demonstrations)
    rng = np.random.default_rng(np.random.SeedSequence([check_seed(seed), 2]))
    return irl.sample_demonstrations(irl_mdp(setup.mdp), setup.expert_policy, n_demonstrations, rng)


def fit_irl(setup: ComparisonSetup, demonstrations, config: LearningConfig | None = None):
    """MCE-IRL on demonstrations with the CARESSER features, then the greedy planned policy.

    Returns:
        ``(policy, reward, result)``: the (S, A) one-hot policy, the learnt (S, A) reward and
        the :class:`irl.MCEIRLResult`.
    """
    config = LearningConfig() if config is None else config
    reward, result = fit_reward(setup.mdp, demonstrations, config)
    policy, _ = plan(setup.mdp, reward, config)
    return np.asarray(policy.probabilities), reward, result


def run_irl(
    setup: ComparisonSetup, seed: int, config: ComparisonConfig = ComparisonConfig()
) -> list[dict[str, Any]]:
    """Rows of MCE-IRL for each number of demonstrations (nested samples of one seed)."""
    import irl

    counts = sorted(config.n_demonstrations)
    demos = sample_expert_demonstrations(setup, counts[-1], seed)
    rows = []
    for count in counts:
        subset = irl.Demonstrations(*(np.asarray(x)[:count] for x in demos[:3]))
        began = time.perf_counter()
        policy, _, _ = fit_irl(setup, subset, config.irl)
        seconds = time.perf_counter() - began
        rows.append(
            _row(
                setup,
                IRL_METHOD,
                "irl",
                seed,
                policy,
                budget=count,
                n_demonstrations=count,
                demo_transitions=int(np.asarray(subset.mask).sum()),
                wall_clock_s=seconds,
            )
        )
    return rows


def warm_up_irl(setup: ComparisonSetup, config: ComparisonConfig = ComparisonConfig()) -> float:
    """Run MCE-IRL once so that JAX compiles it; returns the seconds it took (compilation)."""
    began = time.perf_counter()
    fit_irl(setup, sample_expert_demonstrations(setup, 2, 0), config.irl)
    return time.perf_counter() - began


def run_rl(
    setup: ComparisonSetup, method: str, seed: int, config: ComparisonConfig = ComparisonConfig()
) -> list[dict[str, Any]]:
    """Rows of one RL training run, one per checkpoint of ``config.env_steps``."""
    run = train(
        method,
        config.env_steps,
        seed,
        config.rl_config(method),
        deterministic=config.deterministic,
        env_kwargs=setup.env_kwargs,
    )
    return [
        _row(
            setup,
            method,
            "rl",
            seed,
            point.policy,
            budget=point.budget,
            env_steps=point.env_steps,
            wall_clock_s=point.seconds,
        )
        for point in run.checkpoints
    ]


def compare(
    config: ComparisonConfig = ComparisonConfig(), *, progress: bool = False
) -> pd.DataFrame:
    """Run the whole comparison: references, MCE-IRL and every RL method, for every seed.

    Args:
        config: the protocol's settings.
        progress: show a progress bar on stderr (one step per seed and method).

    Returns:
        The tidy table (:data:`RESULT_COLUMNS`), one row per method x seed x budget. IRL times
        exclude JAX's one-off compilation (``df.attrs["irl_compile_s"]``).
    """
    import sys

    from tqdm import tqdm

    setup = make_setup(config)
    compile_s = warm_up_irl(setup, config)
    rows = []
    total = len(config.seeds) * (1 + len(config.methods))
    with tqdm(total=total, desc="comparison", disable=not progress, file=sys.stderr) as bar:
        for seed in config.seeds:
            bar.set_postfix_str(f"seed {seed}: irl")
            rows += run_references(setup, seed)
            rows += run_irl(setup, seed, config)
            bar.update()
            for method in config.methods:
                bar.set_postfix_str(f"seed {seed}: {method}")
                rows += run_rl(setup, method, seed, config)
                bar.update()
    table = pd.DataFrame(rows, columns=RESULT_COLUMNS)
    table.attrs.update(
        irl_compile_s=compile_s,
        optimal_return=setup.optimal.value,
        expert_return=setup.expert_return,
        random_return=setup.random_return,
    )
    return table
