"""``Caresser-v0``: the cognitive sorting exercise as a Gymnasium environment.

The module holds the single environment :class:`CaresserEnv` and the native vector
environment :class:`CaresserVectorEnv`; both sample from one exact tabular model
(:class:`caresser_gym.mdp.ExerciseMDP`) built once from the patient network.
"""

from __future__ import annotations

import bisect
import operator
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from caresser_gym.bn.inference import patient_outcome_table
from caresser_gym.exercise import (
    BOARD_COLS,
    BOARD_ROWS,
    DEFAULT_TIMEOUT,
    N_PATIENT_ACTIONS,
    PA_NAMES,
    RT_BINS,
    TASK_LENGTH,
    AssistanceLevel,
    PatientAction,
    generate_board,
    get_rule,
    validate_digits,
    validate_max_attempts,
    validate_n_levels,
)
from caresser_gym.mdp import ExerciseMDP, RewardWeights
from caresser_gym.patients import PatientProfile, load_profile, random_profile
from caresser_gym.render import board_image, board_text

UNIFORM_BUFFER = 256
"""Uniforms drawn from the generator at a time; the single and vector envs share this size so
that their random streams coincide under the same seeds."""
MAX_EPISODE_STEPS = 100
"""Registered time limit; every exercise ends within 5 * max_attempts moves (20 by default),
so it only guards against misuse for max_attempts <= 20."""


def make_profile(
    patient: Any = None,
    *,
    patient_seed: int | None = None,
    n_levels: int | None = None,
    max_attempts: int | None = None,
) -> PatientProfile:
    """Resolve the env's patient kwargs to a profile, checking L and K against it."""
    if n_levels is not None:
        validate_n_levels(n_levels)
    if max_attempts is not None:
        validate_max_attempts(max_attempts)
    if patient == "random":
        if patient_seed is None:
            raise ValueError(
                "patient='random' needs a patient_seed (an int) so that it is reproducible"
            )
        return random_profile(patient_seed, n_levels=n_levels or 7, max_attempts=max_attempts or 4)
    profile = load_profile(patient)
    for name, wanted, have in (
        ("n_levels", n_levels, profile.n_levels),
        ("max_attempts", max_attempts, profile.max_attempts),
    ):
        if wanted is not None and wanted != have:
            raise ValueError(
                f"{name}={wanted} does not match the patient network, which has {name}={have}"
            )
    return profile


def build_mdp(profile: PatientProfile, reward: Any = None) -> ExerciseMDP:
    """The exact model of the exercise for a patient profile and a reward specification."""
    return ExerciseMDP.from_outcome_table(patient_outcome_table(profile.patient), reward)


class CaresserEnv(gym.Env):
    """The cognitive sorting exercise of CARESSER, seen by the robot that assists the patient.

    ## Description
    A patient sorts numbered tokens on a 5 x 4 board (Sect. 3 of Andriella et al.): the first
    five tokens under a rule (e.g. odd numbers in descending order) go to the top row. Before
    each move the agent, the robot therapist, chooses an assistance level (Table 1); the
    patient then moves correctly, wrongly, or not at all (timeout), with the probabilities of
    their Bayesian-network model ``P(PA | TAB, ES, ATT)`` (Sect. 5.1). A wrong token goes back;
    after ``max_attempts`` failures on a token the therapist places it. The agent's aim is the
    challenge point: progress with as little assistance as the patient needs.

    ## Action Space
    ``Discrete(L)``, the assistance level (L = 7 by default):
    0 turn taking, 1 encouragement, 2 rules reminder, 3 suggest row, 4 suggest area,
    5 suggest token, 6 offer token.

    ## Observation Space
    ``Discrete(15K + 1)`` (61 for K = 4): the state (tokens placed 0..4, attempt 1..K,
    previous outcome correct/wrong/timeout) with index
    ``(tokens * K + attempt - 1) * 3 + previous``, plus the absorbing terminal state 15K.
    Example: two tokens placed, third attempt after a timeout: (2 * 4 + 2) * 3 + 2 = 32.
    The paper's 36 + 1 state (exercise state instead of tokens) is ``info["paper_state"]``;
    :mod:`caresser_gym.mdp` explains why the token count is needed for a Markov state.

    ## Starting State
    State 0: no token placed, attempt 1, nothing failed yet. The board is dealt at random.

    ## Rewards
    By default per move (:class:`caresser_gym.mdp.RewardWeights`): +1 for a token the patient
    places, -0.25 for a wrong move, -0.5 for a timeout, -1 when the therapist has to place the
    token, and -0.6 * a / (L - 1) for assistance level a. A user table R[s, a] (e.g. learnt by
    IRL) can replace it.

    ## Episode End
    Termination: the fifth token is placed (the terminal state). Truncation: at
    ``max_episode_steps`` (100 when made with ``gym.make``), which the exercise never reaches
    for ``max_attempts <= 20``.

    ## Information
    ``tokens_placed``, ``exercise_state``, ``attempt``, ``previous_outcome``, ``paper_state``,
    ``terminal`` (the decoded state); after a step also ``patient_action`` (the PA state with
    its reaction-time bin, e.g. ``"wrong_slow"``), ``outcome`` (correct / wrong / timeout),
    ``reaction_time_bin`` (fast / medium / slow / timeout), ``therapist_placed``,
    ``assistance`` (the level's name); and ``board``, the (4, 5) grid with row 0 the solution
    row (0 = empty cell).

    ## Arguments
    ```python
    gym.make("Caresser-v0", patient="default", patient_seed=None, rule=None, digits=None,
             n_levels=None, max_attempts=None, reward=None, timeout=15.0, render_mode=None)
    ```
    * ``patient``: ``"default"`` (the bundled patient), ``"random"`` (with ``patient_seed``), a
      questionnaire ``.json`` file, a folder with ``patient.bif`` / ``therapist.bif``, or a
      :class:`caresser_gym.patients.PatientProfile`.
    * ``rule``, ``digits``: the exercise shown on the board (default: the patient's).
    * ``n_levels``, ``max_attempts``: checked against the patient network (L >= 2); they set
      the size of a random patient.
    * ``reward``: None, a :class:`~caresser_gym.mdp.RewardWeights`, or an (S, A) table.
    * ``timeout``: seconds of the timeout, which sets the reaction-time bins.
    * ``render_mode``: ``"ansi"`` or ``"rgb_array"``.

    The exact model: ``transition_matrix`` (S, A, S), ``reward_matrix`` (S, A),
    ``initial_state_dist`` (S,), ``horizon`` and toy-text style ``P[s][a]``.

    ## References
    A. Andriella, C. Torras, C. Abdelnour, G. Alenyà. Introducing CARESSER: A framework for in
    situ learning robot social assistance from expert knowledge and demonstrations. User
    Modeling and User-Adapted Interaction, 2022.

    ## Version History
    * v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["ansi", "rgb_array"], "render_fps": 2}

    def __init__(
        self,
        patient: Any = "default",
        *,
        patient_seed: int | None = None,
        rule: str | None = None,
        digits: int | None = None,
        n_levels: int | None = None,
        max_attempts: int | None = None,
        reward: Any = None,
        timeout: float = DEFAULT_TIMEOUT,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}"
            )
        if not timeout > 0:
            raise ValueError(f"timeout must be > 0 seconds, got {timeout!r}")
        self.profile = make_profile(
            patient, patient_seed=patient_seed, n_levels=n_levels, max_attempts=max_attempts
        )
        self.rule = get_rule(rule if rule is not None else self.profile.rule).name
        self.digits = validate_digits(digits if digits is not None else self.profile.digits)
        self.timeout = float(timeout)
        self.render_mode = render_mode
        self.model = build_mdp(self.profile, reward)
        layout = self.model.layout
        self.observation_space = spaces.Discrete(layout.n_states)
        self.action_space = spaces.Discrete(self.model.n_actions)
        # Python lists: scalar lookups in them are several times faster than numpy indexing.
        self._cdf = self.model.cdf.tolist()
        self._next = layout.next_state.tolist()
        self._reward = self.model.move_reward.tolist()
        self._placed = layout.therapist_placed.tolist()
        self._state_info = [layout.describe(s) for s in range(layout.n_states)]
        move_info = [_move_info(pa) for pa in range(len(PA_NAMES))]
        # The info of every (state, PA) step without the level's name and the board, built
        # once; step() copies it and fills in the two (the key order is the documented one).
        self._step_info = [
            [
                self._state_info[self._next[s][pa]]
                | move_info[pa]
                | {"therapist_placed": self._placed[s][pa], "assistance": None}
                for pa in range(len(PA_NAMES))
            ]
            for s in range(layout.n_states)
        ]
        self._levels = [
            AssistanceLevel(a).name.lower() if a < len(AssistanceLevel) else f"lev_{a}"
            for a in range(self.model.n_actions)
        ]
        self._n_actions = self.model.n_actions
        self._terminal = layout.terminal
        self._initial = layout.initial
        self._uniforms: list[float] = []
        self._cursor = UNIFORM_BUFFER
        self.state = layout.initial
        self.board = None
        self._board_rng: np.random.Generator | None = None
        self._grids: list[np.ndarray | None] = [None] * (TASK_LENGTH + 1)
        self._cells: list[tuple[int, int, int]] | None = None
        self._last: tuple[str, str] | None = None  # (assistance, patient action) of the last step

    # --- the exact model (seals / toy-text attributes) --------------------------------------

    @property
    def transition_matrix(self) -> np.ndarray:
        """(S, A, S) exact transition probabilities."""
        return self.model.transition_matrix

    @property
    def reward_matrix(self) -> np.ndarray:
        """(S, A) expected reward."""
        return self.model.reward_matrix

    @property
    def initial_state_dist(self) -> np.ndarray:
        """(S,) the start distribution (a point mass on state 0)."""
        return self.model.initial_state_dist

    @property
    def horizon(self) -> int:
        """Moves within which every exercise ends (5 * max_attempts)."""
        return self.model.horizon

    @property
    def absorbing(self) -> np.ndarray:
        """(S,) True for the absorbing terminal state (read by ``irl.TabularMDP.from_env``)."""
        mask = np.zeros(self.model.n_states, dtype=bool)
        mask[self.model.layout.terminal] = True
        return mask

    @property
    def P(self) -> dict[int, dict[int, list[tuple[float, int, float, bool]]]]:
        """Toy-text model: ``P[s][a] = [(prob, next_state, reward, terminated), ...]``."""
        if not hasattr(self, "_toy_text"):
            self._toy_text = _toy_text_model(self.model)
        return self._toy_text

    # --- Gymnasium API ------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None or self._board_rng is None:
            self._cursor = UNIFORM_BUFFER  # a fresh stream for the new generator
            # Boards come from a child of the seed sequence, so dealing them never shifts the
            # dynamics' random stream (the vector env, which deals none, stays in lockstep).
            board_seed = self.np_random.bit_generator.seed_seq.spawn(1)[0]
            self._board_rng = np.random.default_rng(board_seed)
        self.board = generate_board(self.rule, self.digits, self._board_rng)
        self._grids = [None] * (TASK_LENGTH + 1)
        self._cells = None
        self.state = self._initial
        self._last = None
        return self.state, self._info()

    def step(self, action):
        try:
            a = operator.index(action)
        except TypeError:
            a = -1
        if not 0 <= a < self._n_actions:
            raise ValueError(
                f"action must be an assistance level in 0..{self._n_actions - 1}, got {action!r}"
            )
        if self.board is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        s = self.state
        cursor = self._cursor
        if cursor >= UNIFORM_BUFFER:
            self._uniforms = self.np_random.random(UNIFORM_BUFFER).tolist()
            cursor = 0
        self._cursor = cursor + 1
        pa = bisect.bisect_right(self._cdf[s][a], self._uniforms[cursor])
        self.state = nxt = self._next[s][pa]
        info = self._step_info[s][pa].copy()
        info["assistance"] = self._levels[a]
        self._last = (info["assistance"], info["patient_action"])
        grid = self._grids[info["tokens_placed"]]
        info["board"] = (self._grid(info["tokens_placed"]) if grid is None else grid).copy()
        return nxt, self._reward[s][a][pa], nxt == self._terminal, False, info

    def _info(self) -> dict[str, Any]:
        """The info of the current state (as after a reset: no move keys)."""
        info = self._state_info[self.state].copy()
        info["board"] = self._grid(info["tokens_placed"]).copy()
        return info

    def _grid(self, tokens: int) -> np.ndarray:
        """``self.board.grids[tokens]``, built on demand one placement at a time (cheaper
        than all six grids at every reset)."""
        grid = self._grids[tokens]
        if grid is None:
            if tokens == 0:
                grid = np.zeros((BOARD_ROWS, BOARD_COLS), dtype=np.int64)
                grid[1:] = self.board.tokens
            else:
                if self._cells is None:  # (number, row, col) of each solution token
                    flat = self.board.tokens.ravel().tolist()
                    self._cells = [
                        (n, *divmod(flat.index(n) + BOARD_COLS, BOARD_COLS))
                        for n in self.board.solution.tolist()
                    ]
                number, row, col = self._cells[tokens - 1]
                grid = self._grid(tokens - 1).copy()
                grid[0, tokens - 1] = number
                grid[row, col] = 0
            self._grids[tokens] = grid
        return grid

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "render() was called without a render_mode; pass render_mode='ansi' or 'rgb_array'"
            )
            return None
        if self.board is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        info = self._info()
        title = f"{self.rule} ({self.digits} digits) - {info['exercise_state']}, attempt {info['attempt']}"
        if self._last is not None:
            caption = "assistance {} -> {}".format(*self._last)
        else:
            caption = "exercise starts"
        if self.render_mode == "ansi":
            return board_text(info["board"], f"{title}\n{caption}")
        return board_image(info["board"], title, caption)


def _move_info(pa: int) -> dict[str, Any]:
    action = PatientAction(pa)
    rt_bin = "timeout" if action is PatientAction.TIMEOUT else RT_BINS[pa % 3]
    return {
        "patient_action": action.state_name,
        "outcome": action.outcome.name.lower(),
        "reaction_time_bin": rt_bin,
    }


def _toy_text_model(
    model: ExerciseMDP,
) -> dict[int, dict[int, list[tuple[float, int, float, bool]]]]:
    """Merge the patient actions that lead to the same (next state, reward)."""
    terminal = model.layout.terminal
    table: dict[int, dict[int, list[tuple[float, int, float, bool]]]] = {}
    for s in range(model.n_states):
        table[s] = {}
        for a in range(model.n_actions):
            merged: dict[tuple[int, float], float] = {}
            for pa, p in enumerate(model.outcome_probs[s, a]):
                if p > 0:
                    key = (int(model.layout.next_state[s, pa]), float(model.move_reward[s, a, pa]))
                    merged[key] = merged.get(key, 0.0) + float(p)
            table[s][a] = [(p, nxt, r, nxt == terminal) for (nxt, r), p in merged.items()]
    return table


class CaresserVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`CaresserEnv` stepped at once in numpy.

    Sub-environment ``i`` draws the same random stream as a single env seeded ``seed + i``,
    so the two agree move for move. Autoreset follows Gymnasium's NEXT_STEP mode: the step
    after an episode ends resets that sub-environment (reward 0, not terminated) and ignores
    its action. ``info`` holds arrays ``patient_action`` (PA index, -1 on reset steps) and
    ``therapist_placed``; boards are not dealt (use the single env to render).
    """

    metadata: ClassVar[dict[str, Any]] = {
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": [],
    }

    def __init__(
        self,
        num_envs: int = 1,
        patient: Any = "default",
        *,
        patient_seed: int | None = None,
        n_levels: int | None = None,
        max_attempts: int | None = None,
        reward: Any = None,
        max_episode_steps: int | None = MAX_EPISODE_STEPS,
        rule: str | None = None,
        digits: int | None = None,
        timeout: float = DEFAULT_TIMEOUT,
        render_mode: str | None = None,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("CaresserVectorEnv does not render; use CaresserEnv for pictures")
        if max_episode_steps is not None and max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1 or None, got {max_episode_steps!r}")
        del rule, digits, timeout  # the board does not affect the dynamics
        profile = make_profile(
            patient, patient_seed=patient_seed, n_levels=n_levels, max_attempts=max_attempts
        )
        self.model = build_mdp(profile, reward)
        self.num_envs = num_envs
        self.max_episode_steps = max_episode_steps
        self.single_observation_space = spaces.Discrete(self.model.n_states)
        self.single_action_space = spaces.Discrete(self.model.n_actions)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        layout = self.model.layout
        n_actions = self.model.n_actions
        self._n_actions, self._initial, self._terminal = n_actions, layout.initial, layout.terminal
        # The model's tables laid out for one gather per step (derived once, read-only):
        # the CDF as (7, S*A) columns, and next state / reward / placement by (s*A + a)*7 + pa.
        self._cdf_t = np.ascontiguousarray(self.model.cdf.reshape(-1, N_PATIENT_ACTIONS).T)
        self._next = np.repeat(layout.next_state[:, None, :], n_actions, axis=1).reshape(-1)
        self._reward = self.model.move_reward.reshape(-1)
        self._placed = np.repeat(layout.therapist_placed[:, None, :], n_actions, axis=1).reshape(-1)
        self._rows = np.arange(num_envs)
        self._rngs: list[np.random.Generator] = []
        self._uniforms = np.zeros((num_envs, UNIFORM_BUFFER))
        self._uniforms_flat = self._uniforms.reshape(-1)  # a view: refills show through
        self._offsets = self._rows * UNIFORM_BUFFER
        self._cursor = np.zeros(num_envs, dtype=np.int64)
        self._state = np.full(num_envs, self.model.layout.initial)
        self._steps = np.zeros(num_envs, dtype=np.int64)
        self._autoreset = np.zeros(num_envs, dtype=bool)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if seed is None and not self._rngs:
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        if seed is not None:
            seeds = (
                [seed + i for i in range(self.num_envs)]
                if isinstance(seed, int | np.integer)
                else list(seed)
            )
            if len(seeds) != self.num_envs:
                raise ValueError(
                    f"seed must be an int or a list of {self.num_envs} ints, got {len(seeds)} seeds"
                )
            self._rngs = [
                np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(s)))) for s in seeds
            ]
            self._np_random_seed = seeds[0]
            self._cursor[:] = UNIFORM_BUFFER
            self._refill(self._rows)
        self._state[:] = self._initial
        self._steps[:] = 0
        self._autoreset[:] = False
        return self._state.copy(), {}

    def step(self, actions):
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,) or actions.dtype.kind not in "iu":
            raise ValueError(f"actions must be {self.num_envs} integer levels, got {actions!r}")
        if actions.min() < 0 or actions.max() >= self._n_actions:
            raise ValueError(
                f"actions must be assistance levels in 0..{self._n_actions - 1}, got {actions!r}"
            )
        if not self._rngs:
            raise gym.error.ResetNeeded("call reset() before step()")
        actions = actions.astype(np.int64, copy=False)  # uint64 levels would make float indices
        resetting = self._autoreset
        u = self._uniforms_flat.take(self._offsets + self._cursor)
        self._cursor += ~resetting
        if self._cursor.max() >= UNIFORM_BUFFER:
            self._refill(np.flatnonzero(self._cursor >= UNIFORM_BUFFER))
        sa = self._state * self._n_actions + actions
        # PA = the number of CDF entries <= u (as the single env's bisect_right).
        pa = (self._cdf_t.take(sa, axis=1) <= u).sum(axis=0)
        move = sa * N_PATIENT_ACTIONS + pa
        nxt = self._next.take(move)
        reward = self._reward.take(move)
        placed = self._placed.take(move)
        terminated = nxt == self._terminal
        self._steps += 1
        if resetting.any():
            rows = np.flatnonzero(resetting)
            nxt[rows] = self._initial
            reward[rows] = 0.0
            terminated[rows] = False
            placed[rows] = False
            pa[rows] = -1
            self._steps[rows] = 0
        if self.max_episode_steps is None:
            truncated = np.zeros(self.num_envs, dtype=bool)
        else:
            # As gymnasium's TimeLimit: an episode that ends at the limit is both.
            truncated = self._steps >= self.max_episode_steps
        self._state = nxt
        self._autoreset = terminated | truncated
        info = {"patient_action": pa, "therapist_placed": placed}
        return nxt.copy(), reward, terminated, truncated, info

    def _refill(self, envs: np.ndarray) -> None:
        for i in envs:
            self._uniforms[i] = self._rngs[i].random(UNIFORM_BUFFER)
        self._cursor[envs] = 0


__all__ = [
    "MAX_EPISODE_STEPS",
    "CaresserEnv",
    "CaresserVectorEnv",
    "RewardWeights",
    "build_mdp",
    "make_profile",
]
