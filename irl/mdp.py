"""Tabular Markov decision processes without a reward (MDP\\R): the ``TabularMDP`` pytree.

An MDP here is the tuple <S, A, P, gamma> of the paper's Appendix A.1/A.3 plus an initial state
distribution, a horizon and optional absorbing states. The reward is *not* part of the MDP: it
is what inverse reinforcement learning recovers, and every planner takes it as an argument.

Layouts
    *Dense*: ``transition[s, a, s'] = P(s' | s, a)``, shape (S, A, S). One backup costs O(S^2 A).

    *Sparse successor lists*: for each (s, a), ``B`` successor indices ``successors[s, a, b]``
    (int32, shape (S, A, B)) with probabilities ``transition[s, a, b]`` (shape (S, A, B)).
    Unused slots have probability 0 (their index is any valid state). One backup costs
    O(S A B); use it when ``B << S`` (grid worlds, the windy cliff: B = 2).

Absorbing (terminal) states
    Entering an absorbing state ends the episode (Ziebart 2010, ch. 9; ``terminal="end"``, the
    default): from then on there is no reward, no entropy and no choice, so its soft value is 0
    at every step. Planners, occupancy-based feature expectations and the empirical feature
    expectations of demonstrations all use the same masked reward ``r(s, a) * (1 - absorbing[s])``,
    so the padded steps of a demonstration that ended early in a terminal state contribute nothing
    to the gradient. The constructor *replaces* the transition rows of absorbing states by
    self-loops (where the occupancy keeps the ended episodes' probability mass), so their given
    rows do not matter (they may even be all zero).

    ``terminal="loop"`` keeps the behaviour of irl before 0.2: the absorbing state is an ordinary
    zero-reward self-loop in which the soft planner keeps choosing among its A actions, so it
    earns ``log A`` of entropy per remaining step, ``V_t = (H - t) log A``. That equals "the
    episode ends" plus a reward of ``-log A`` on every live step: use it only to reproduce old
    results, or for problems in which the agent really keeps acting after absorption.

Horizon and discount
    ``horizon=H`` (finite): time steps t = 0..H-1 earn rewards, ``V[H] = 0``, and rewards at time
    t are discounted by ``discount ** t`` (``discount`` in (0, 1]). ``horizon=None`` (infinite,
    discounted): ``discount`` must be in (0, 1).

Example:
    >>> import numpy as np, irl
    >>> transition = np.zeros((2, 1, 2)); transition[0, 0] = [0.5, 0.5]
    >>> mdp = irl.TabularMDP(transition, initial=[1.0, 0.0], horizon=3, absorbing=[1])
    >>> mdp
    TabularMDP(n_states=2, n_actions=1, horizon=3, discount=1.0, layout='dense', n_absorbing=1)
    >>> mdp.transition[1, 0].tolist()
    [0.0, 1.0]

References:
    Ziebart, B. D. (2010). Modeling Purposeful Adaptive Behavior with the Principle of Maximum
    Causal Entropy. PhD thesis, Carnegie Mellon University.
    Andriella et al. (2022). CARESSER, Appendix A.1 (MDP) and A.3 (IRL).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from irl import _checks

#: Sparse layouts with at most this many successor slots unroll the expectation over slots
#: (faster on XLA:CPU than a reduction over a short minor axis).
_UNROLL_MAX_SUCCESSORS = 16

_UNSET: Any = object()

#: What entering an absorbing state means to the soft planner (see the module docstring).
TERMINAL_SEMANTICS = ("end", "loop")

#: ``layout="auto"`` picks the sparse layout when the densest (s, a) row has at most this
#: fraction of S successors (and S is not tiny): a sparse backup costs O(S A B), a dense O(S^2 A).
SPARSE_MAX_FILL = 0.25
SPARSE_MIN_STATES = 32


@dataclasses.dataclass(frozen=True, init=False, eq=False, repr=False)
class TabularMDP:
    """A finite MDP without reward, as a JAX pytree (dense or sparse transitions).

    Attributes:
        transition: dense (S, A, S) with ``transition[s, a, s'] = P(s' | s, a)``, or sparse
            (S, A, B) probabilities over ``successors``; every row sums to 1.
        initial: (S,) initial state distribution.
        discount: () discount factor gamma, same dtype as ``transition``.
        absorbing: (S,) bool mask of absorbing states (self-loops with zero reward).
        successors: None (dense layout) or (S, A, B) int32 successor indices (sparse layout).
        horizon: static; a finite horizon H >= 1, or None for the infinite discounted problem.
        terminal: static; what entering an absorbing state means to the soft planner: "end"
            (the episode is over: soft value 0) or "loop" (zero-reward self-loop that keeps
            earning entropy; see the module docstring).

    ``horizon`` and ``terminal`` are static pytree metadata and the layout is part of the tree
    structure
    (``successors`` is None or an array), so ``jax.jit`` specialises on both; everything else
    is data and can be traced, batched with ``jax.vmap`` (see :func:`stack_mdps`) and
    differentiated. Use ``mdp.replace(...)`` to change fields; it validates again.
    """

    transition: jax.Array
    initial: jax.Array
    discount: jax.Array
    absorbing: jax.Array
    successors: jax.Array | None
    horizon: int | None
    terminal: str

    def __init__(
        self,
        transition: Any,
        initial: Any,
        horizon: int | None = None,
        discount: Any = 1.0,
        absorbing: Any = None,
        successors: Any = None,
        *,
        terminal: str = "end",
        dtype: Any = None,
        validate: bool = True,
    ) -> None:
        """Builds and validates an MDP.

        Args:
            transition: dense (S, A, S) transition probabilities, or (S, A, B) probabilities
                over ``successors`` for the sparse layout.
            initial: (S,) initial state distribution.
            horizon: finite horizon H >= 1, or None for the infinite discounted problem.
            discount: discount factor in (0, 1]; must be < 1 when ``horizon`` is None.
            absorbing: None, a (S,) bool mask, or a sequence of state indices. The rows of these
                states are replaced by self-loops; they earn zero reward.
            successors: None (dense layout) or (S, A, B) integer successor indices.
            terminal: "end" (default: entering an absorbing state ends the episode) or "loop"
                (the behaviour before irl 0.2; see the module docstring).
            dtype: floating dtype of the arrays; default: that of ``transition`` (float64 input
                with ``jax_enable_x64`` off warns with ``irl.PrecisionWarning`` and uses
                float32).
            validate: check probabilities (finite, non-negative, rows summing to 1 within 1e-6),
                the initial distribution and the discount value. Shapes and the horizon are
                always checked. Value checks are skipped for traced inputs.

        Raises:
            ValueError: shapes that do not match, rows that do not sum to 1 (the worst (s, a) is
                reported), negative probabilities, an initial vector that is not a distribution,
                successor indices out of range, ``horizon < 1``, ``discount`` outside (0, 1],
                or ``horizon=None`` with ``discount >= 1``.
            TypeError: a non-integer horizon, or non-integer successor indices.
        """
        horizon = _check_horizon(horizon)
        if terminal not in TERMINAL_SEMANTICS:
            raise ValueError(f"terminal must be one of {TERMINAL_SEMANTICS}, got {terminal!r}")
        dtype = _checks.resolve_dtype(dtype, transition)
        transition = _checks.as_array(transition, dtype)
        initial = _checks.as_array(initial, dtype)
        discount = _checks.as_array(discount, dtype)
        if transition.ndim != 3:
            expected = "(S, A, B)" if successors is not None else "(S, A, S)"
            raise ValueError(
                f"transition must have shape {expected}, got {_checks.shape_str(transition.shape)}"
            )
        n_states, n_actions = transition.shape[0], transition.shape[1]
        if n_states < 1 or n_actions < 1 or transition.shape[2] < 1:
            raise ValueError(
                f"transition must have at least one state, action and successor, got shape "
                f"{_checks.shape_str(transition.shape)}"
            )
        if successors is None:
            if transition.shape[2] != n_states:
                raise ValueError(
                    f"transition must have shape (S, A, S) = "
                    f"{_checks.shape_str((n_states, n_actions, n_states))}, got "
                    f"{_checks.shape_str(transition.shape)}"
                )
        else:
            if not isinstance(successors, jax.Array):  # on the host, as the rows below
                successors = np.asarray(successors)
            if not jnp.issubdtype(successors.dtype, jnp.integer):
                raise TypeError(f"successors must be integer indices, got dtype {successors.dtype}")
            if successors.shape != transition.shape:
                raise ValueError(
                    f"successors must have the shape of transition "
                    f"{_checks.shape_str(transition.shape)}, got "
                    f"{_checks.shape_str(successors.shape)}"
                )
            successors = _checks.as_array(successors, jnp.int32)
        if initial.shape != (n_states,):
            raise ValueError(
                f"initial must have shape (S,) = {_checks.shape_str((n_states,))}, got "
                f"{_checks.shape_str(initial.shape)}"
            )
        if discount.shape != ():
            raise ValueError(
                f"discount must be a scalar, got shape {_checks.shape_str(discount.shape)}"
            )
        absorbing_mask = _absorbing_mask(absorbing, n_states)
        transition, successors = _make_absorbing(transition, successors, absorbing_mask)
        if _checks.is_concrete(discount):
            _check_discount(float(discount), horizon)
        if validate and _checks.is_concrete(transition, initial, successors):
            _check_transition(transition, successors)
            _checks.check_distribution("initial", initial)
        object.__setattr__(self, "transition", transition)
        object.__setattr__(self, "initial", initial)
        object.__setattr__(self, "discount", discount)
        object.__setattr__(self, "absorbing", absorbing_mask)
        object.__setattr__(self, "successors", successors)
        object.__setattr__(self, "horizon", horizon)
        object.__setattr__(self, "terminal", terminal)

    # ----------------------------------------------------------------------------- properties
    @property
    def n_states(self) -> int:
        """Number of states S."""
        return int(self.initial.shape[-1])

    @property
    def n_actions(self) -> int:
        """Number of actions A."""
        return int(self.transition.shape[-2])

    @property
    def is_sparse(self) -> bool:
        """Whether the MDP uses the sparse successor-list layout."""
        return self.successors is not None

    @property
    def n_successors(self) -> int:
        """Successor slots per (s, a): B for the sparse layout, S for the dense one."""
        return int(self.transition.shape[-1])

    @property
    def dtype(self) -> jnp.dtype:
        """Floating dtype of the transition probabilities (and of every planner output)."""
        return self.transition.dtype

    def __repr__(self) -> str:
        layout = "sparse" if self.is_sparse else "dense"
        if _checks.is_concrete(self.discount, self.absorbing) and self.discount.ndim == 0:
            discount = repr(float(self.discount))
            n_absorbing = str(int(np.asarray(self.absorbing).sum()))
        else:
            discount = n_absorbing = "<traced or batched>"
        return (
            f"TabularMDP(n_states={self.n_states}, n_actions={self.n_actions}, "
            f"horizon={self.horizon}, discount={discount}, layout={layout!r}, "
            f"n_absorbing={n_absorbing}"
            + ("" if self.terminal == "end" else ", terminal='loop'")
            + ")"
        )

    # ---------------------------------------------------------------------------- conversions
    def replace(self, **changes: Any) -> TabularMDP:
        """Returns a copy with ``changes`` applied (validated again).

        Args:
            **changes: any of ``transition``, ``initial``, ``horizon``, ``discount``,
                ``absorbing``, ``successors``, ``terminal``.

        Returns:
            A new ``TabularMDP``.
        """
        fields = {
            "transition": self.transition,
            "initial": self.initial,
            "horizon": self.horizon,
            "discount": self.discount,
            "absorbing": self.absorbing,
            "successors": self.successors,
            "terminal": self.terminal,
        }
        unknown = set(changes) - set(fields)
        if unknown:
            raise TypeError(f"replace() got unknown fields {sorted(unknown)}")
        fields.update(changes)
        return TabularMDP(**fields)

    def to_dense(self) -> TabularMDP:
        """The same MDP in the dense (S, A, S) layout (a no-op for a dense MDP).

        Works under ``jax.jit`` (the dense array is built with a scatter-add).
        """
        if not self.is_sparse:
            return self
        n_states, n_actions = self.n_states, self.n_actions
        rows = jnp.arange(n_states)[:, None, None]
        cols = jnp.arange(n_actions)[None, :, None]
        dense = (
            jnp.zeros((n_states, n_actions, n_states), self.dtype)
            .at[rows, cols, self.successors]
            .add(self.transition)
        )
        return _unchecked(self, transition=dense, successors=None)

    def to_sparse(self, n_successors: int | None = None) -> TabularMDP:
        """The same MDP in the sparse successor-list layout (host-side; needs concrete arrays).

        Args:
            n_successors: number of successor slots B; defaults to the largest number of
                non-zero entries in any (s, a) row. Shorter rows are padded with probability 0.

        Returns:
            A sparse ``TabularMDP`` with ``successors`` (S, A, B) and ``transition`` (S, A, B).

        Raises:
            ValueError: ``n_successors`` is smaller than some row's number of successors.
        """
        if self.is_sparse and n_successors in (None, self.n_successors):
            return self
        dense = np.asarray(self.to_dense().transition)
        counts = (dense > 0).sum(axis=-1)
        needed = max(int(counts.max()), 1)
        if n_successors is None:
            n_successors = needed
        n_successors = _checks.check_positive_int("n_successors", n_successors)
        if n_successors < needed:
            s, a = np.unravel_index(int(np.argmax(counts)), counts.shape)
            raise ValueError(
                f"n_successors must be >= {needed} (row (s={s}, a={a}) has {needed} successors), "
                f"got {n_successors}"
            )
        n_successors = min(n_successors, self.n_states)
        # Non-zero entries first, in index order; the padding slots point at zero entries.
        order = np.argsort(dense == 0, axis=-1, kind="stable")[..., :n_successors]
        probabilities = np.take_along_axis(dense, order, axis=-1)
        return _unchecked(
            self,
            transition=jax.device_put(probabilities.astype(self.dtype)),
            successors=jax.device_put(order.astype(np.int32)),
        )

    def with_layout(self, layout: str) -> TabularMDP:
        """This MDP in the layout ``"dense"``, ``"sparse"`` or ``"auto"`` (host-side).

        ``"auto"`` picks the sparse successor-list layout when the densest (s, a) row has at
        most ``SPARSE_MAX_FILL * S`` successors and ``S >= SPARSE_MIN_STATES``, else dense.
        """
        if layout not in ("auto", "dense", "sparse"):
            raise ValueError(f"layout must be 'auto', 'dense' or 'sparse', got {layout!r}")
        if layout == "dense":
            return self.to_dense()
        if layout == "sparse":
            return self.to_sparse()
        dense = np.asarray(self.to_dense().transition)
        widest = int((dense > 0).sum(axis=-1).max())
        sparse = self.n_states >= SPARSE_MIN_STATES and widest <= SPARSE_MAX_FILL * self.n_states
        return self.to_sparse() if sparse else self.to_dense()

    # ---------------------------------------------------------------------------- constructors
    @classmethod
    def from_toy_text(
        cls,
        env: Any,
        *,
        horizon: Any = _UNSET,
        discount: float = 1.0,
        return_reward: bool = False,
        dtype: Any = None,
        layout: str = "dense",
        terminal: str = "end",
    ) -> TabularMDP | tuple[TabularMDP, jax.Array]:
        """Builds the MDP of a Gymnasium toy-text env (FrozenLake, CliffWalking, Taxi).

        Reads ``env.unwrapped.P[s][a] = [(prob, next_state, reward, terminated), ...]`` and the
        initial distribution ``initial_state_distrib`` (Gymnasium's name) or
        ``initial_state_dist`` (seals' name). Probabilities of repeated outcomes are summed.

        Terminal handling: every state entered by a transition with ``terminated=True`` becomes
        absorbing (the episode ends there). The reward of the terminating transition is kept on
        the (s, a) that takes it, so returns match the env's episodes. A state that is entered
        both by terminating and by non-terminating transitions (from live states) cannot be
        represented this way and raises ``ValueError``.

        Args:
            env: a toy-text env (wrapped or not).
            horizon: finite horizon, or None for the discounted problem. Default: the env's
                own ``horizon`` attribute, else its time limit (the ``TimeLimit`` wrapper of
                ``gym.make``, or ``env.spec.max_episode_steps``: 100 for FrozenLake-v1),
                else None.
            discount: discount factor (must be < 1 when ``horizon`` is None).
            return_reward: also return the expected reward r(s, a) = sum p * reward, (S, A),
                zero in absorbing states.
            dtype: floating dtype (default: JAX's default float).
            layout: "dense", "sparse" or "auto" (sparse when rows are sparse; see ``from_env``).
            terminal: see ``TabularMDP``.

        Returns:
            The ``TabularMDP``, or ``(mdp, reward)`` when ``return_reward``.

        Raises:
            TypeError: ``env`` has no toy-text model ``P`` or no initial distribution.
            ValueError: inconsistent terminal flags, or any constructor check.
        """
        base = getattr(env, "unwrapped", env)
        model = getattr(base, "P", None)
        if not isinstance(model, dict):
            raise TypeError(
                f"env must expose a toy-text model env.unwrapped.P (dict), got "
                f"{type(model).__name__}"
            )
        initial = _first_attribute(base, ("initial_state_distrib", "initial_state_dist"))
        n_states = len(model)
        n_actions = len(model[0])
        transition = np.zeros((n_states, n_actions, n_states))
        reward = np.zeros((n_states, n_actions))
        terminal_states = np.zeros(n_states, dtype=bool)
        for s in range(n_states):
            for a in range(n_actions):
                for prob, next_state, rew, terminated in model[s][a]:
                    transition[s, a, next_state] += prob
                    reward[s, a] += prob * rew
                    if terminated and prob > 0:
                        terminal_states[next_state] = True
        for s in np.flatnonzero(~terminal_states):
            for a in range(n_actions):
                for prob, next_state, _, terminated in model[s][a]:
                    if prob > 0 and terminal_states[next_state] and not terminated:
                        raise ValueError(
                            f"state {next_state} is entered with terminated=True elsewhere but "
                            f"with terminated=False from (s={s}, a={a}); toy-text terminal "
                            f"states must be terminal on every entry"
                        )
        reward[terminal_states] = 0.0
        dtype = dtype if dtype is not None else _checks.float_dtype(np.float64)
        mdp = cls(
            np.asarray(transition, dtype),
            np.asarray(initial, dtype),
            horizon=_env_horizon(env) if horizon is _UNSET else horizon,
            discount=discount,
            absorbing=terminal_states,
            terminal=terminal,
        )
        mdp = mdp.with_layout(layout)
        if return_reward:
            return mdp, jnp.asarray(reward, mdp.dtype)
        return mdp

    @classmethod
    def from_env(
        cls,
        env: Any,
        *,
        horizon: Any = _UNSET,
        discount: float = 1.0,
        absorbing: Any = _UNSET,
        return_reward: bool = False,
        dtype: Any = None,
        layout: str = "dense",
        terminal: str = "end",
    ) -> TabularMDP | tuple[TabularMDP, jax.Array]:
        """Builds the MDP of an env that exposes its tabular model.

        Reads seals-style attributes ``transition_matrix`` (S, A, S), ``initial_state_dist``
        (or Gymnasium's ``initial_state_distrib``) (S,), ``horizon`` and optionally
        ``reward_matrix`` ((S,), (S, A) or (S, A, S)), or the project's names ``transition``,
        ``initial`` and ``reward``, from ``env.unwrapped`` (or ``env``). An ``absorbing``
        attribute is used when present. seals marks no states absorbing (its cliff and goal
        states are rewarding self-loops) and neither does this. An env with no transition array
        but a toy-text model ``P`` (FrozenLake-v1, CliffWalking-v1, Taxi) is read by
        ``from_toy_text`` (its ``terminated`` flags give the absorbing states).

        Args:
            env: the env.
            horizon: finite horizon, or None for the discounted problem. Default: the env's
                ``horizon`` attribute, else its time limit (as in ``from_toy_text``), else None.
            discount: discount factor.
            absorbing: overrides the env's ``absorbing`` attribute (default: read it, or None).
            return_reward: also return the env's reward array (as given: (S,), (S, A) or
                (S, A, S); toy-text: the expected (S, A) reward).
            dtype: floating dtype (default: that of the env's arrays; float64 with x64 off
                warns, see ``TabularMDP``).
            layout: "dense" (for now the default, which callers that read ``transition``
                as (S, A, S) rely on), "sparse", or "auto" (sparse successor lists when the
                densest (s, a) row has at most a quarter of S successors and S >= 32, else
                dense; Caresser-v0's 61 states with at most 3 successors go sparse).
            terminal: see ``TabularMDP``.

        Returns:
            The ``TabularMDP``, or ``(mdp, reward)`` when ``return_reward``.

        Raises:
            TypeError: a required attribute is missing.
            ValueError: an unknown ``layout``, or any constructor check.
        """
        base = getattr(env, "unwrapped", env)
        has_array = any(
            getattr(base, name, None) is not None for name in ("transition_matrix", "transition")
        )
        if not has_array and isinstance(getattr(base, "P", None), dict):
            return cls.from_toy_text(
                env,
                horizon=horizon,
                discount=discount,
                return_reward=return_reward,
                dtype=dtype,
                layout=layout,
                terminal=terminal,
            )
        transition = _first_attribute(base, ("transition_matrix", "transition"))
        initial = _first_attribute(base, ("initial_state_dist", "initial_state_distrib", "initial"))
        if horizon is _UNSET:
            horizon = _env_horizon(env)
        if absorbing is _UNSET:
            absorbing = getattr(base, "absorbing", None)
        transition = np.asarray(transition)
        dtype = _checks.resolve_dtype(dtype, transition)
        mdp = cls(
            np.asarray(transition, dtype),
            np.asarray(initial, dtype),
            horizon=horizon,
            discount=discount,
            absorbing=absorbing,
            terminal=terminal,
        ).with_layout(layout)
        if return_reward:
            reward = _first_attribute(base, ("reward_matrix", "reward"))
            return mdp, jnp.asarray(np.asarray(reward), mdp.dtype)
        return mdp

    @classmethod
    def from_episodes(
        cls,
        states: Any,
        actions: Any,
        next_states: Any,
        mask: Any = None,
        *,
        n_states: int,
        n_actions: int,
        prior: Any = None,
        initial: Any = None,
        horizon: int | None = None,
        discount: float = 1.0,
        absorbing: Any = None,
        dtype: Any = None,
    ) -> TabularMDP:
        """Estimates transitions from logged steps: counts plus a Dirichlet prior.

        ``P(s' | s, a) = (n(s, a, s') + alpha(s, a, s')) / (n(s, a) + sum_s' alpha(s, a, s'))``,
        the posterior mean under a Dirichlet(alpha) prior, so no row is empty.

        Args:
            states: (N, T) integer states s_t.
            actions: (N, T) integer actions a_t.
            next_states: (N, T) integer successor states s_{t+1}.
            mask: optional (N, T) bool; False steps (padding) are ignored.
            n_states: number of states S.
            n_actions: number of actions A.
            prior: pseudo-counts alpha. None: 1/S per cell (a uniform prior of total strength 1
                per (s, a)); a float > 0: that many pseudo-counts per cell; an array
                broadcastable to (S, A, S) of non-negative pseudo-counts (for example
                ``strength * reference_transition``).
            initial: (S,) initial distribution; default: the empirical distribution of the
                first step of every episode whose first step is unmasked.
            horizon: finite horizon, or None.
            discount: discount factor.
            absorbing: absorbing states (see ``TabularMDP``).
            dtype: floating dtype (default: JAX's default float).

        Returns:
            The estimated ``TabularMDP`` (dense).

        Raises:
            ValueError: shape mismatches, indices out of range, a negative prior, or a row with
                neither data nor prior mass.
        """
        n_states = _checks.check_positive_int("n_states", n_states)
        n_actions = _checks.check_positive_int("n_actions", n_actions)
        arrays = {
            "states": np.asarray(states),
            "actions": np.asarray(actions),
            "next_states": np.asarray(next_states),
        }
        shape = arrays["states"].shape
        if len(shape) != 2:
            raise ValueError(f"states must have shape (N, T), got {_checks.shape_str(shape)}")
        for name, array in arrays.items():
            if array.shape != shape:
                raise ValueError(
                    f"{name} must have the shape of states {_checks.shape_str(shape)}, got "
                    f"{_checks.shape_str(array.shape)}"
                )
            if not np.issubdtype(array.dtype, np.integer):
                raise TypeError(f"{name} must hold integers, got dtype {array.dtype}")
        mask = np.ones(shape, bool) if mask is None else np.asarray(mask, bool)
        if mask.shape != shape:
            raise ValueError(
                f"mask must have the shape of states {_checks.shape_str(shape)}, got "
                f"{_checks.shape_str(mask.shape)}"
            )
        limits = {"states": n_states, "actions": n_actions, "next_states": n_states}
        for name, array in arrays.items():
            bad = mask & ((array < 0) | (array >= limits[name]))
            if bad.any():
                index = tuple(int(i) for i in np.argwhere(bad)[0])
                raise ValueError(
                    f"{name}{list(index)} = {int(array[index])} is out of range [0, {limits[name]})"
                )
        counts = np.zeros((n_states, n_actions, n_states))
        np.add.at(
            counts,
            (arrays["states"][mask], arrays["actions"][mask], arrays["next_states"][mask]),
            1.0,
        )
        if prior is None:
            alpha = np.full(counts.shape, 1.0 / n_states)
        else:
            alpha = np.asarray(prior, dtype=np.float64)
            try:
                alpha = np.broadcast_to(alpha, counts.shape)
            except ValueError:
                raise ValueError(
                    f"prior must be a float or broadcastable to (S, A, S) = "
                    f"{_checks.shape_str(counts.shape)}, got shape {_checks.shape_str(alpha.shape)}"
                ) from None
            _checks.check_finite("prior", alpha)
            if (alpha < 0).any():
                raise ValueError(f"prior must be non-negative, got minimum {float(alpha.min())!r}")
        posterior = counts + alpha
        totals = posterior.sum(axis=-1)
        if (totals <= 0).any():
            s, a = (int(i) for i in np.argwhere(totals <= 0)[0])
            raise ValueError(
                f"row (s={s}, a={a}) has no data and no prior mass; give prior > 0 there"
            )
        if initial is None:
            first = arrays["states"][:, 0][mask[:, 0]]
            if first.size == 0:
                raise ValueError(
                    "initial is None but no episode has an unmasked first step; pass initial"
                )
            initial = np.bincount(first, minlength=n_states) / first.size
        dtype = dtype if dtype is not None else _checks.float_dtype(np.float64)
        return cls(
            np.asarray(posterior / totals[..., None], dtype),
            np.asarray(initial, dtype),
            horizon=horizon,
            discount=discount,
            absorbing=absorbing,
        )


def _flatten_with_keys(mdp: TabularMDP):
    children = tuple(
        (jax.tree_util.GetAttrKey(name), getattr(mdp, name))
        for name in ("transition", "initial", "discount", "absorbing", "successors")
    )
    return children, (mdp.horizon, mdp.terminal)


def _flatten(mdp: TabularMDP):
    children = (mdp.transition, mdp.initial, mdp.discount, mdp.absorbing, mdp.successors)
    return children, (mdp.horizon, mdp.terminal)


def _unflatten(aux: tuple[int | None, str], children: Sequence[Any]) -> TabularMDP:
    # Bypasses __init__: pytree operations rebuild nodes from tracers or placeholders.
    mdp = object.__new__(TabularMDP)
    names = ("transition", "initial", "discount", "absorbing", "successors")
    for name, value in zip(names, children, strict=True):
        object.__setattr__(mdp, name, value)
    object.__setattr__(mdp, "horizon", aux[0])
    object.__setattr__(mdp, "terminal", aux[1])
    return mdp


jax.tree_util.register_pytree_with_keys(TabularMDP, _flatten_with_keys, _unflatten, _flatten)


def _unchecked(mdp: TabularMDP, **changes: Any) -> TabularMDP:
    """A copy of ``mdp`` with ``changes``, without validation (for derived, valid data)."""
    children, aux = _flatten(mdp)
    names = ("transition", "initial", "discount", "absorbing", "successors")
    values = dict(zip(names, children, strict=True))
    values.update(changes)
    return _unflatten(aux, [values[name] for name in names])


def stack_mdps(mdps: Sequence[TabularMDP]) -> TabularMDP:
    """Stacks MDPs of one size, horizon and layout along a new leading batch axis.

    The result is a ``TabularMDP`` whose arrays have a leading axis N (``transition``
    (N, S, A, S) or (N, S, A, B), ``initial`` (N, S), ``discount`` (N,), ...). Pass it to the
    batched solvers (``mce_irl_batch``) or to ``jax.vmap`` over functions of one MDP.

    Args:
        mdps: a non-empty sequence of ``TabularMDP``.

    Returns:
        The stacked ``TabularMDP``.

    Raises:
        ValueError: the MDPs differ in horizon, layout, shapes or dtype.
    """
    mdps = list(mdps)
    if not mdps:
        raise ValueError("mdps must be a non-empty sequence, got an empty one")
    for index, mdp in enumerate(mdps):
        if not isinstance(mdp, TabularMDP):
            raise TypeError(f"mdps[{index}] must be a TabularMDP, got {type(mdp).__name__}")
    first = mdps[0]
    for index, mdp in enumerate(mdps[1:], start=1):
        for name in ("horizon", "terminal", "is_sparse", "dtype"):
            if getattr(mdp, name) != getattr(first, name):
                raise ValueError(
                    f"mdps must share {name}: mdps[0].{name} = {getattr(first, name)!r}, "
                    f"mdps[{index}].{name} = {getattr(mdp, name)!r}"
                )
        if mdp.transition.shape != first.transition.shape:
            raise ValueError(
                f"mdps must share the transition shape: mdps[0] has "
                f"{_checks.shape_str(first.transition.shape)}, mdps[{index}] has "
                f"{_checks.shape_str(mdp.transition.shape)}"
            )
    return jax.tree.map(lambda *leaves: jnp.stack(leaves), *mdps)


# --------------------------------------------------------------------------- layout operators
def expected_next(mdp: TabularMDP, values: jax.Array) -> jax.Array:
    """Expected next-state values ``sum_s' P(s' | s, a) values[s']`` for every (s, a).

    Args:
        mdp: the MDP (dense or sparse).
        values: (S,) a function of the next state.

    Returns:
        (S, A) expectations.
    """
    if mdp.successors is None:
        n_states, n_actions, _ = mdp.transition.shape
        flat = mdp.transition.reshape(n_states * n_actions, n_states)
        return (flat @ values).reshape(n_states, n_actions)
    return _gather_sum(mdp.successors, mdp.transition, values)


def next_state_distribution(mdp: TabularMDP, state_action: jax.Array) -> jax.Array:
    """Pushes a state-action measure through the dynamics: ``sum_{s,a} d(s, a) P(s' | s, a)``.

    Args:
        mdp: the MDP (dense or sparse).
        state_action: (S, A) non-negative measure d(s, a).

    Returns:
        (S,) the next-state measure.
    """
    if mdp.successors is None:
        n_states, n_actions, _ = mdp.transition.shape
        flat = mdp.transition.reshape(n_states * n_actions, n_states)
        return state_action.reshape(n_states * n_actions) @ flat
    return _scatter_sum(mdp.successors, mdp.transition, state_action, mdp.transition.shape[0])


def _gather_sum(successors: jax.Array, probabilities: jax.Array, values: jax.Array) -> jax.Array:
    """``sum_b probabilities[..., b] * values[successors[..., b]]`` over (X, Y, B) slot arrays.

    Few slots are unrolled (faster on XLA:CPU than reducing a short minor axis).
    """
    n_slots = successors.shape[-1]
    if n_slots > _UNROLL_MAX_SUCCESSORS:
        gathered = values.at[successors].get(mode="promise_in_bounds")
        return jnp.sum(probabilities * gathered, axis=-1)
    total = None
    for b in range(n_slots):
        term = probabilities[..., b] * values.at[successors[..., b]].get(mode="promise_in_bounds")
        total = term if total is None else total + term
    return total


def _scatter_sum(
    successors: jax.Array, probabilities: jax.Array, measure: jax.Array, n_states: int
) -> jax.Array:
    """``out[s'] = sum of measure * probabilities over the slots whose successor is s'``, (S,)."""
    out = jnp.zeros((n_states,), measure.dtype)
    n_slots = successors.shape[-1]
    if n_slots > _UNROLL_MAX_SUCCESSORS:
        return out.at[successors].add(measure[..., None] * probabilities, mode="promise_in_bounds")
    for b in range(n_slots):
        out = out.at[successors[..., b]].add(
            measure * probabilities[..., b], mode="promise_in_bounds"
        )
    return out


def policy_transition_matrix(mdp: TabularMDP, policy: jax.Array) -> jax.Array:
    """The state-to-state transition matrix of a stationary policy (dense, for small S).

    Args:
        mdp: the MDP (dense or sparse).
        policy: (S, A) stationary policy pi(a | s).

    Returns:
        (S, S) ``M[s, s'] = sum_a pi(a | s) P(s' | s, a)``.
    """
    if mdp.successors is None:
        return jnp.einsum("sa,sax->sx", policy, mdp.transition)
    n_states = mdp.transition.shape[0]
    weights = policy[..., None] * mdp.transition
    rows = jnp.broadcast_to(jnp.arange(n_states)[:, None, None], mdp.successors.shape)
    return jnp.zeros((n_states, n_states), weights.dtype).at[rows, mdp.successors].add(weights)


class ActionMajor(NamedTuple):
    """The transition in action-major layout, for the planners' inner loops.

    XLA:CPU reduces over a short *major* axis much faster than over a short minor one, so the
    scans work with Q (A, S) and policies (A, S) and convert at their boundaries, and the
    sparse slot arrays put the slot axis first: each slot is then one contiguous (A, S) or
    (S,) plane (a strided minor-axis slice cost 25% more per forward step on the 2,000-state
    windy cliff). Build it once per solve (``action_major``), outside every loop.

    Attributes:
        flat: dense layout: (A * S, S), row ``a * S + s`` is P(. | s, a); else None.
        successors: sparse layout: (B, A, S) successor indices; else None.
        probabilities: sparse layout: (B, A, S) probabilities; else None.
        sources: sparse layout with predecessor lists: (K, S) flat (A * S) indices of the
            (a, s) pairs that can lead to each state (padded); else None. Pushing a measure
            forward is then a gather instead of a scatter (much faster on XLA:CPU).
        source_weights: (K, S) the matching probabilities (0 on padding); else None.
    """

    flat: jax.Array | None
    successors: jax.Array | None
    probabilities: jax.Array | None
    sources: jax.Array | None = None
    source_weights: jax.Array | None = None


class Predecessors(NamedTuple):
    """Host-built predecessor lists of a sparse MDP (see ``predecessors``).

    Attributes:
        slots: (S, K) int32 flat indices into the action-major (A, S, B) slot array.
        valid: (S, K) bool, False on padding.
    """

    slots: jax.Array
    valid: jax.Array


def predecessors(mdp: TabularMDP) -> Predecessors | None:
    """Predecessor lists of a sparse MDP with concrete successors (None otherwise).

    For every state s', the slots (a, s, b) with ``successors[s, a, b] == s'``, padded to the
    largest in-degree K (see ``predecessor_lists``). Computed on the host once per solve; only
    the index structure is stored, so the probabilities stay differentiable; when they are
    concrete (nothing differentiates them) slots of probability 0 are left out.
    """
    if mdp.successors is None or not _checks.is_concrete(mdp.successors):
        return None
    if mdp.successors.ndim != 3:
        return None  # a stacked batch: built per member by the batched solvers
    concrete = _checks.is_concrete(mdp.transition)
    lists = predecessor_lists(
        np.asarray(mdp.successors), np.asarray(mdp.transition) if concrete else None
    )
    return Predecessors(jnp.asarray(lists.slots), jnp.asarray(lists.valid))


def predecessor_lists(
    successors: np.ndarray, probabilities: np.ndarray | None = None
) -> Predecessors:
    """Host-side predecessor lists of one sparse MDP (see ``predecessors``), as NumPy arrays.

    Args:
        successors: (S, A, B) successor indices.
        probabilities: (S, A, B) their probabilities; when given, slots of probability 0 are
            left out. Padding slots often all point at one state (``to_sparse`` pads with the
            first zero entries), whose in-degree would otherwise set K for every state (the
            2,000-state windy cliff: K = 442 instead of 11, and a 30x slower forward pass).
    """
    n_states = successors.shape[0]
    flat = np.swapaxes(successors, 0, 1).reshape(-1)  # action-major (A * S * B,)
    used = np.arange(flat.size)
    if probabilities is not None:
        used = used[np.swapaxes(probabilities, 0, 1).reshape(-1) != 0]
    targets = flat[used]
    order = np.argsort(targets, kind="stable")
    counts = np.bincount(targets, minlength=n_states)
    width = max(int(counts.max()), 1)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.arange(targets.size) - starts[targets[order]]
    slots = np.zeros((n_states, width), np.int32)
    valid = np.zeros((n_states, width), bool)
    slots[targets[order], rank] = used[order]
    valid[targets[order], rank] = True
    return Predecessors(slots, valid)


def action_major(mdp: TabularMDP, preds: Predecessors | None = None) -> ActionMajor:
    """The action-major view of ``mdp``'s transition (one transpose; hoist it out of loops)."""
    if mdp.successors is None:
        n_states, n_actions, _ = mdp.transition.shape
        flat = jnp.swapaxes(mdp.transition, 0, 1).reshape(n_actions * n_states, n_states)
        return ActionMajor(flat, None, None)
    successors = jnp.transpose(mdp.successors, (2, 1, 0))  # (B, A, S)
    probabilities = jnp.transpose(mdp.transition, (2, 1, 0))
    if preds is None:
        return ActionMajor(None, successors, probabilities)
    n_slots = probabilities.shape[0]
    slot_probabilities = jnp.swapaxes(mdp.transition, 0, 1).reshape(-1)  # (A * S * B,)
    weights = jnp.where(preds.valid, slot_probabilities[preds.slots], 0)
    return ActionMajor(None, successors, probabilities, (preds.slots // n_slots).T, weights.T)


def _slot_sum(indices: jax.Array, weights: jax.Array, values: jax.Array) -> jax.Array:
    """``sum_k weights[k] * values[indices[k]]`` over a leading slot axis K.

    Few slots are unrolled into one fused loop (XLA:CPU otherwise materialises the gather).
    """
    if indices.shape[0] > _UNROLL_MAX_SUCCESSORS:
        return jnp.sum(weights * values.at[indices].get(mode="promise_in_bounds"), axis=0)
    shape = indices.shape[1:]
    indices, weights = indices.reshape(indices.shape[0], -1), weights.reshape(weights.shape[0], -1)
    total = None
    for k in range(indices.shape[0]):
        term = weights[k] * values.at[indices[k]].get(mode="promise_in_bounds")
        total = term if total is None else total + term
    return total.reshape(shape)


def expect_action_major(op: ActionMajor, values: jax.Array) -> jax.Array:
    """``sum_s' P(s' | s, a) values[s']`` as an (A, S) array (see ``expected_next``)."""
    if op.flat is not None:
        return (op.flat @ values).reshape(-1, values.shape[0])
    return _slot_sum(op.successors, op.probabilities, values)


def push_action_major(op: ActionMajor, measure: jax.Array) -> jax.Array:
    """``sum_{s,a} d(a, s) P(s' | s, a)`` for an (A, S) measure (see ``next_state_distribution``)."""
    if op.flat is not None:
        return measure.reshape(-1) @ op.flat
    if op.sources is not None:
        return _slot_sum(op.sources, op.source_weights, measure.reshape(-1))
    out = jnp.zeros((measure.shape[-1],), measure.dtype)
    return out.at[op.successors].add(measure[None] * op.probabilities, mode="promise_in_bounds")


def policy_matrix_action_major(op: ActionMajor, policy: jax.Array) -> jax.Array:
    """(S, S) ``M[s, s'] = sum_a pi(a | s) P(s' | s, a)`` for an (A, S) policy."""
    if op.flat is not None:
        n_actions, n_states = policy.shape
        return jnp.einsum("as,asx->sx", policy, op.flat.reshape(n_actions, n_states, n_states))
    n_states = policy.shape[1]
    weights = policy[None] * op.probabilities  # (B, A, S)
    rows = jnp.broadcast_to(jnp.arange(n_states)[None, None, :], op.successors.shape)
    return jnp.zeros((n_states, n_states), weights.dtype).at[rows, op.successors].add(weights)


# --------------------------------------------------------------------------------- validation
def _check_horizon(horizon: Any) -> int | None:
    if horizon is None:
        return None
    if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer):
        raise TypeError(f"horizon must be an int or None, got {type(horizon).__name__} {horizon!r}")
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1 or None, got {horizon!r}")
    return int(horizon)


def _check_discount(discount: float, horizon: int | None) -> None:
    if not (0.0 < discount <= 1.0):
        raise ValueError(f"discount must be in (0, 1], got {discount!r}")
    if horizon is None and discount >= 1.0:
        raise ValueError(
            f"horizon=None (infinite horizon) requires discount < 1, got discount={discount!r}; "
            f"give a finite horizon or a discount below 1"
        )


# Building an MDP from concrete arrays (the usual case) works on the host and copies the result
# with device_put: each eager jnp operation (jnp.asarray of a host array included) is a program
# compiled for its shapes, about 0.3 s for the dozen of a new MDP size.


def _absorbing_mask(absorbing: Any, n_states: int) -> jax.Array:
    if absorbing is None:
        return jax.device_put(np.zeros((n_states,), bool))
    array = absorbing if isinstance(absorbing, jax.Array) else np.asarray(absorbing)
    if array.dtype == np.bool_:
        if array.shape != (n_states,):
            raise ValueError(
                f"absorbing mask must have shape (S,) = {_checks.shape_str((n_states,))}, got "
                f"{_checks.shape_str(array.shape)}"
            )
        return _checks.as_array(array, bool)
    if not np.issubdtype(array.dtype, np.integer) and array.size > 0:
        raise TypeError(
            f"absorbing must be a bool mask or integer state indices, got dtype {array.dtype}"
        )
    indices = array.reshape(-1).astype(np.int32)
    if _checks.is_concrete(indices):
        host = np.asarray(indices)
        bad = (host < 0) | (host >= n_states)
        if bad.any():
            raise ValueError(
                f"absorbing state indices must be in [0, {n_states}), got {int(host[bad][0])}"
            )
        mask = np.zeros((n_states,), bool)
        mask[host] = True
        return jax.device_put(mask)
    return jnp.zeros((n_states,), bool).at[indices].set(True)


def _make_absorbing(
    transition: jax.Array, successors: jax.Array | None, absorbing: jax.Array
) -> tuple[jax.Array, jax.Array | None]:
    """Replaces the rows of absorbing states by self-loops."""
    if _checks.is_concrete(absorbing) and not bool(np.asarray(absorbing).any()):
        return transition, successors
    n_states = transition.shape[0]
    # the same operations in NumPy for concrete arrays (no programs to compile), in jnp inside
    # a caller's jit
    concrete = _checks.is_concrete(transition, successors, absorbing)
    xp = np if concrete else jnp
    mask = xp.asarray(absorbing)[:, None, None]
    if successors is None:
        loop = xp.eye(n_states, dtype=transition.dtype)[:, None, :]
        transition = xp.where(mask, loop, transition)
    else:
        first_slot = (xp.arange(transition.shape[2]) == 0).astype(transition.dtype)
        transition = xp.where(mask, first_slot, transition)
        states = xp.arange(n_states, dtype=successors.dtype)[:, None, None]
        successors = xp.where(mask, xp.broadcast_to(states, successors.shape), successors)
    if concrete:  # back on the device, as the jnp path leaves them
        transition, successors = jax.device_put((transition, successors))
    return transition, successors


def _check_transition(transition: jax.Array, successors: jax.Array | None) -> None:
    host = np.asarray(transition)
    _checks.check_finite("transition", host)
    if (host < 0).any():
        index = tuple(int(i) for i in np.argwhere(host < 0)[0])
        last = "b" if successors is not None else "s'"
        raise ValueError(
            f"transition probabilities must be non-negative; got {float(host[index])!r} at "
            f"(s={index[0]}, a={index[1]}, {last}={index[2]})"
        )
    sums = host.sum(axis=-1, dtype=np.float64)
    error = np.abs(sums - 1.0)
    worst = np.unravel_index(int(np.argmax(error)), error.shape)
    if error[worst] > _checks.PROBABILITY_ATOL:
        raise ValueError(
            f"transition rows must sum to 1 (tolerance {_checks.PROBABILITY_ATOL:g}); worst row "
            f"(s={worst[0]}, a={worst[1]}) sums to {float(sums[worst])!r}"
        )
    if successors is not None:
        indices = np.asarray(successors)
        n_states = host.shape[0]
        bad = (indices < 0) | (indices >= n_states)
        if bad.any():
            index = tuple(int(i) for i in np.argwhere(bad)[0])
            raise ValueError(
                f"successors must be in [0, {n_states}); got {int(indices[index])} at "
                f"(s={index[0]}, a={index[1]}, b={index[2]})"
            )


def _env_horizon(env: Any) -> int | None:
    """The horizon an env states: its own ``horizon``, else its time limit, else None.

    The time limit is the ``max_episode_steps`` of the outermost ``TimeLimit`` wrapper (what
    ``gym.make(..., max_episode_steps=N)`` installs), else of ``env.spec``: the episodes the env
    produces are that long at most, so the finite-horizon MDP of that length is the env's own.
    """
    base = getattr(env, "unwrapped", env)
    horizon = getattr(base, "horizon", None)
    layer = env
    while horizon is None and layer is not None and layer is not base:
        horizon = getattr(layer, "_max_episode_steps", None)  # gymnasium's TimeLimit
        layer = getattr(layer, "env", None)
    if horizon is None:
        horizon = getattr(getattr(env, "spec", None), "max_episode_steps", None)
    return None if horizon is None else int(horizon)


def _first_attribute(base: Any, names: tuple[str, ...]) -> Any:
    for name in names:
        value = getattr(base, name, None)
        if value is not None:
            return value
    raise TypeError(
        f"env must expose one of the attributes {', '.join(names)}; {type(base).__name__} has none"
    )
