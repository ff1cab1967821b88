"""Benchmarks of irl's MCE-IRL against a plain NumPy (imitation-style) reference, same run.

Run: ``python -m pytest benchmarks/test_bench_irl.py --benchmark-only``
(add ``--benchmark-json=out.json`` to keep ``extra_info``; the ratio table is printed at the end).

Every JAX timing sits in a pytest-benchmark group next to its NumPy reference, measured in the
same process after warm-up (compilation excluded, results blocked on). The speed-up,
``numpy median / jax median``, is stored in ``benchmark.extra_info["speedup"]``. Nothing here
asserts a time: machines differ, ratios measured side by side are what to compare.

Problems (float64):

* ``caresser``: a random MDP of the CARESSER size, 37 states x 7 actions, horizon 20, five
  state-action features; dense Dirichlet rows (every state reachable from every (s, a)).
* ``caresser-b3``: the same size with 3 successors per (s, a), like CARESSER's patient outcomes;
  irl uses the sparse layout, the reference stays dense as imitation does.
* ``cliff90`` / ``cliff2000``: seals-style windy cliff grids 15 x 6 (H = 18) and 100 x 20
  (H = 110): 4 diagonal moves, wind pushes up with p = 0.3, state features (x, y, cliff, goal);
  irl uses the sparse layout (2 successors per (s, a)).
* ``batch``: 1,000 random MDPs solved in one ``mce_irl_batch`` call, against one MDP and against
  a Python loop over ``mce_irl``.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optax  # noqa: E402
import pytest  # noqa: E402

import irl  # noqa: E402


def _load_reference():
    """Loads the sibling NumPy reference module whatever pytest's import mode."""
    path = Path(__file__).with_name("_irl_reference.py")
    spec = importlib.util.spec_from_file_location("_irl_reference", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


ref = _load_reference()

LEARNING_RATE = 0.05  # irl's default Adam learning rate, used by both implementations
GAP_TOL = 1e-3  # stop when max |f_theta - f_D| <= GAP_TOL (both implementations)
SOLVE_2000_ITERATIONS = 5  # the NumPy reference needs seconds per iteration at 2,000 states
BATCH_SIZE = 1000
BATCH_ITERATIONS = 100

_MEDIANS: dict[str, dict[str, float]] = {}
_ITERATIONS: dict[str, dict[str, int]] = {}
_MINIMA: dict[str, dict[str, float]] = {}


# ----------------------------------------------------------------------------------- problems
class Problem:
    """An MCE-IRL problem in both forms: NumPy arrays and an irl.TabularMDP."""

    def __init__(self, transition, initial, features, horizon, *, sparse, seed=0):
        rng = np.random.default_rng(seed)
        self.transition, self.initial, self.features, self.horizon = (
            transition,
            initial,
            features,
            horizon,
        )
        mdp = irl.TabularMDP(transition, initial, horizon=horizon)
        self.mdp = mdp.to_sparse() if sparse else mdp
        theta_true = rng.normal(size=features.shape[-1])
        expert = irl.soft_value_iteration(mdp, features @ theta_true).policy
        visits = irl.occupancy_measures(mdp, expert).state_action
        self.demo_features = np.einsum("sa,saf->f", np.asarray(visits), features)
        self.numpy = (transition, initial, features, self.demo_features, horizon, 1.0)
        self.phi = jnp.asarray(features)
        self.target = jnp.asarray(self.demo_features)


def _caresser(n_successors=None):
    rng = np.random.default_rng(37)
    transition = ref.random_transition(rng, 37, 7, n_successors)
    initial = rng.dirichlet(np.ones(37))
    features = rng.normal(size=(37, 7, 5))
    return Problem(transition, initial, features, 20, sparse=n_successors is not None)


def _cliff(width, height, horizon):
    transition, initial, state_features, _ = ref.windy_cliff(width, height)
    features = np.repeat(state_features[:, None, :], 4, axis=1)
    return Problem(transition, initial, features, horizon, sparse=True)


_BUILDERS = {
    "caresser": lambda: _caresser(),
    "caresser-b3": lambda: _caresser(3),
    "cliff90": lambda: _cliff(15, 6, 18),
    "cliff2000": lambda: _cliff(100, 20, 110),
}
_PROBLEMS: dict[str, Problem] = {}


def _problem(name: str) -> Problem:
    if name not in _PROBLEMS:
        _PROBLEMS[name] = _BUILDERS[name]()
    return _PROBLEMS[name]


# ------------------------------------------------------------------------------------ helpers
def _rounds(name: str, impl: str) -> dict:
    slow = name == "cliff2000" and impl == "numpy"
    fast = impl == "jax" and name != "cliff2000"
    return {"rounds": 3 if slow else 20, "iterations": 20 if fast else 1, "warmup_rounds": 1}


def _record(benchmark, group: str, impl: str, **extra) -> None:
    """Stores the median and, next to a reference, the speed-up in extra_info."""
    median = benchmark.stats.stats.median
    _MEDIANS.setdefault(group, {})[impl] = median
    _MINIMA.setdefault(group, {})[impl] = benchmark.stats.stats.min
    benchmark.extra_info.update(extra)
    benchmark.extra_info["median_s"] = median
    if "iterations" in extra and not group.startswith("batch"):
        _ITERATIONS.setdefault(group, {})[impl] = extra["iterations"]
    reference = _MEDIANS[group].get("numpy")
    if reference is not None and impl != "numpy":
        benchmark.extra_info["speedup"] = reference / median
        benchmark.extra_info["speedup_of_minima"] = _MINIMA[group]["numpy"] / _MINIMA[group][impl]


@pytest.fixture(scope="module", autouse=True)
def _ratio_table(request):
    yield
    reporter = request.config.pluginmanager.get_plugin("terminalreporter")
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    if reporter is None or capture is None or not _MEDIANS:
        return
    with capture.global_and_fixture_disabled():
        _write_table(reporter)


def _write_table(reporter) -> None:
    reporter.write_line("")
    reporter.write_line("irl benchmark ratios (median times, same run):")
    for group, times in _MEDIANS.items():
        cells = ", ".join(f"{impl} {seconds * 1e3:.3f} ms" for impl, seconds in times.items())
        iterations = _ITERATIONS.get(group)
        if iterations:
            cells += " (iterations: " + ", ".join(f"{k} {v}" for k, v in iterations.items()) + ")"
        line = f"  {group}: {cells}"
        if "numpy" in times:
            minima = _MINIMA[group]
            ratios = [
                f"{impl} {times['numpy'] / seconds:.1f}x (of minima "
                f"{minima['numpy'] / minima[impl]:.1f}x)"
                for impl, seconds in times.items()
                if impl != "numpy"
            ]
            line += " -> speed-up " + ", ".join(ratios)
        if "batch" in times and "one" in times:
            line += f" -> batch / one = {times['batch'] / times['one']:.1f}"
            if "loop" in times:
                line += f", loop / batch = {times['loop'] / times['batch']:.1f}"
        reporter.write_line(line)


_ADAM = optax.adam(LEARNING_RATE)


@jax.jit
def _jax_iteration(mdp, phi, target, theta, opt_state):
    """One MCE-IRL iteration: soft VI, occupancy, Eq. 12 gradient and an Adam update."""
    evaluation = irl.mce_gradient(mdp, phi, target, theta)
    updates, opt_state = _ADAM.update(evaluation.grad, opt_state, theta)
    return theta + updates, opt_state, evaluation.feature_gap


# ------------------------------------------------------------------------------ one iteration
PROBLEM_NAMES = ["caresser", "caresser-b3", "cliff90", "cliff2000"]


@pytest.mark.parametrize("impl", ["numpy", "jax"])
@pytest.mark.parametrize("name", PROBLEM_NAMES)
def test_one_iteration(benchmark, name, impl):
    problem = _problem(name)
    group = f"iteration-{name}"
    benchmark.group = group
    theta = np.zeros(problem.features.shape[-1])
    if impl == "numpy":
        state = ref.adam_init(theta)
        gap = benchmark.pedantic(
            lambda: ref.mce_step(problem.numpy, theta, state, LEARNING_RATE)[2],
            **_rounds(name, impl),
        )
    else:
        theta_j = jnp.asarray(theta)
        opt_state = _ADAM.init(theta_j)

        def run():
            return jax.block_until_ready(
                _jax_iteration(problem.mdp, problem.phi, problem.target, theta_j, opt_state)
            )[2]

        run()  # compile
        gap = benchmark.pedantic(run, **_rounds(name, impl))
    _record(benchmark, group, impl, n_states=int(problem.transition.shape[0]))
    assert np.all(np.isfinite(np.asarray(gap)))


# ---------------------------------------------------------------------------------- full solve
@pytest.mark.parametrize("impl", ["numpy", "jax"])
@pytest.mark.parametrize("name", PROBLEM_NAMES)
def test_full_solve(benchmark, name, impl):
    problem = _problem(name)
    fixed = name == "cliff2000"
    group = f"solve-{name}" + (f"-{SOLVE_2000_ITERATIONS}-iterations" if fixed else "")
    benchmark.group = group
    cap = SOLVE_2000_ITERATIONS if fixed else 5000
    gap_tol = 0.0 if fixed else GAP_TOL
    theta0 = np.zeros(problem.features.shape[-1])
    rounds = {"rounds": 1 if fixed and impl == "numpy" else 5, "iterations": 1, "warmup_rounds": 1}
    if impl == "numpy":
        if fixed:
            rounds["warmup_rounds"] = 0
        theta, iterations = benchmark.pedantic(
            lambda: ref.mce_solve(
                problem.numpy,
                theta0,
                max_iterations=cap,
                gap_tol=gap_tol,
                learning_rate=LEARNING_RATE,
            ),
            **rounds,
        )
    else:

        def run():
            result = irl.mce_irl(
                problem.mdp,
                problem.phi,
                problem.target,
                max_iterations=cap,
                grad_tol=None,
                gap_tol=None if fixed else GAP_TOL,
                learning_rate=LEARNING_RATE,
            )
            return jax.block_until_ready(result.theta), int(result.iterations)

        run()  # compile
        theta, iterations = benchmark.pedantic(run, **rounds)
    _record(
        benchmark,
        group,
        impl,
        iterations=int(iterations),
        per_iteration_s=benchmark.stats.stats.median / max(int(iterations), 1),
    )
    assert np.all(np.isfinite(np.asarray(theta)))


def test_full_solve_cliff2000_to_convergence(benchmark):
    """irl alone: the 2,000-state windy cliff solved to the gap tolerance."""
    problem = _problem("cliff2000")
    benchmark.group = "solve-cliff2000-converged"

    def run():
        result = irl.mce_irl(
            problem.mdp,
            problem.phi,
            problem.target,
            max_iterations=5000,
            grad_tol=None,
            gap_tol=GAP_TOL,
        )
        return jax.block_until_ready(result.theta), int(result.iterations), bool(result.converged)

    run()
    _, iterations, converged = benchmark.pedantic(run, rounds=3, iterations=1, warmup_rounds=0)
    _record(benchmark, "solve-cliff2000-converged", "jax", iterations=iterations)
    benchmark.extra_info["converged"] = converged


# ---------------------------------------------------------------------------------- batching
@pytest.fixture(scope="module", params=[(16, 3, 20), (4, 2, 10)], ids=["16x3-H20", "4x2-H10"])
def batch_problem(request):
    n_states, n_actions, horizon = request.param
    rng = np.random.default_rng(1000)
    mdps = [
        irl.TabularMDP(
            ref.random_transition(rng, n_states, n_actions),
            rng.dirichlet(np.ones(n_states)),
            horizon=horizon,
        )
        for _ in range(BATCH_SIZE)
    ]
    features = rng.normal(size=(BATCH_SIZE, n_states, n_actions, 3))
    targets = rng.normal(size=(BATCH_SIZE, 3))
    size = f"{n_states}x{n_actions}-H{horizon}"
    return size, mdps, irl.stack_mdps(mdps), features, targets


_BATCH_OPTIONS = {"max_iterations": BATCH_ITERATIONS, "grad_tol": None, "gap_tol": None}


def _one(mdp, features, target):
    return jax.block_until_ready(irl.mce_irl(mdp, features, target, **_BATCH_OPTIONS).theta)


@pytest.mark.parametrize("impl", ["one", "batch", "loop"])
def test_batch_of_1000(benchmark, batch_problem, impl):
    """1,000 MDPs, a fixed 100 iterations each: one MDP, one vmapped batch, a Python loop."""
    size, mdps, stacked, features, targets = batch_problem
    group = f"batch-{BATCH_SIZE}-{size}"
    benchmark.group = group
    if impl == "one":
        _one(mdps[0], features[0], targets[0])
        benchmark.pedantic(_one, args=(mdps[0], features[0], targets[0]), rounds=20, iterations=1)
    elif impl == "batch":

        def run():
            return jax.block_until_ready(
                irl.mce_irl_batch(stacked, features, targets, **_BATCH_OPTIONS).theta
            )

        run()
        benchmark.pedantic(run, rounds=3, iterations=1)
    else:
        _one(mdps[0], features[0], targets[0])

        def loop():
            return [_one(mdp, f, t) for mdp, f, t in zip(mdps, features, targets, strict=True)]

        benchmark.pedantic(loop, rounds=1, iterations=1)
    _record(benchmark, group, impl, batch_size=BATCH_SIZE, iterations=BATCH_ITERATIONS)
