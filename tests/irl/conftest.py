"""Shared fixtures for the irl tests: float64, compile counting, random and hand-built MDPs.

The canonical small problem: ``random_mdp``'s defaults (6 states, 3 actions, horizon 5, or
``horizon=None`` for a discounted one; ``n_successors=3`` for a sparse one) with 2 or 4 features.
JAX compiles every solver program anew for each array shape (S, A, horizon, batch size, feature
count), static option and dtype, and a compilation costs far more than these tiny solves, so a
test that is not about a shape uses the canonical one: the programs that one test compiled then
serve the others (in the process, and through the suite's shared compilation cache in the
others). A test that keeps another shape says why.

float64 is enabled per test by the ``float64`` fixture (test modules that compare against
float64 NumPy references to 1e-10 request it with ``pytestmark``), and restored afterwards, so
nothing here changes the precision of other test modules in the same session.
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

import irl


@pytest.fixture
def float64():
    """Runs the test with ``jax_enable_x64`` on, restoring the previous setting after it."""
    with jax.enable_x64(True):
        yield


class CompileCounter:
    """Counts XLA backend compilations while active (``jax.monitoring`` events)."""

    EVENT = "/jax/core/compile/backend_compile_duration"

    def __init__(self) -> None:
        self.count = 0
        self.active = False

    def __call__(self, name: str, duration: float, **kwargs) -> None:
        if self.active and name == self.EVENT:
            self.count += 1

    def __enter__(self) -> CompileCounter:
        self.count, self.active = 0, True
        return self

    def __exit__(self, *exc) -> None:
        self.active = False


@pytest.fixture
def compile_counter():
    """A ``CompileCounter``: ``with compile_counter as counted: ...; counted.count``."""
    counter = CompileCounter()
    jax.monitoring.register_event_duration_secs_listener(counter)
    yield counter
    jax.monitoring.unregister_event_duration_listener(counter)


def random_transition(
    rng: np.random.Generator, n_states: int, n_actions: int, n_successors: int | None = None
) -> np.ndarray:
    """A random (S, A, S) transition; with ``n_successors``, each row has that many successors."""
    if n_successors is None:
        return rng.dirichlet(np.full(n_states, 0.5), size=(n_states, n_actions))
    transition = np.zeros((n_states, n_actions, n_states))
    for s in range(n_states):
        for a in range(n_actions):
            targets = rng.choice(n_states, size=n_successors, replace=False)
            transition[s, a, targets] = rng.dirichlet(np.ones(n_successors))
    return transition


def random_mdp(
    seed: int,
    n_states: int = 6,
    n_actions: int = 3,
    *,
    horizon: int | None = 5,
    discount: float = 1.0,
    n_successors: int | None = None,
    absorbing=None,
) -> irl.TabularMDP:
    """A seeded random MDP (dense layout); the defaults are the canonical shape (see above)."""
    rng = np.random.default_rng(seed)
    transition = random_transition(rng, n_states, n_actions, n_successors)
    initial = rng.dirichlet(np.ones(n_states))
    return irl.TabularMDP(
        transition, initial, horizon=horizon, discount=discount, absorbing=absorbing
    )


@pytest.fixture
def make_random_mdp():
    """The ``random_mdp`` factory (fixtures keep the tests independent of import modes)."""
    return random_mdp


@pytest.fixture
def make_random_transition():
    """The ``random_transition`` factory."""
    return random_transition


@pytest.fixture
def two_state_mdp(float64) -> irl.TabularMDP:
    """A hand-built chain: state 0 --a0--> 0 (stay), --a1--> 1 (absorbing); start in 0.

    Rows (s, a) -> next-state distribution:
        (0, 0): [1, 0]   stay in 0
        (0, 1): [0, 1]   move to the absorbing state 1
        (1, *): [0, 1]   absorbing self-loop
    """
    transition = np.array(
        [
            [[1.0, 0.0], [0.0, 1.0]],
            [[0.0, 1.0], [0.0, 1.0]],
        ]
    )
    return irl.TabularMDP(transition, [1.0, 0.0], horizon=2, absorbing=[1])
