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
import os
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optax  # noqa: E402
import pytest  # noqa: E402

import irl  # noqa: E402
from irl import features as irl_features  # noqa: E402
from irl import mce as irl_mce  # noqa: E402
from irl.mdp import predecessors  # noqa: E402
from irl.planning import resolve_method  # noqa: E402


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
SMOKE = os.environ.get("CARESSER_BENCHMARK_SMOKE") == "1"  # benchmarks/conftest.py
# A smoke run (nothing timed) solves batches of 8 MDPs: the same programs (the batch's length
# aside) and loops, with a shard per host thread on up to 8 cores; at 1,000, building the
# problems and looping over mce_irl took a quarter of the whole smoke run (32: 3.5 s more CPU
# than 8 for these tests).
BATCH_SIZE = 8 if SMOKE else 1000
BATCH_ITERATIONS = 100

_REFERENCES = ("numpy", "imitation")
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


def _median(benchmark) -> float | None:
    """The median time, or None when timing is off (``--benchmark-disable`` smoke runs)."""
    return None if benchmark.stats is None else benchmark.stats.stats.median


def _record(benchmark, group: str, impl: str, **extra) -> None:
    """Stores the median and, next to a reference, the speed-up in extra_info."""
    benchmark.extra_info.update(extra)
    if benchmark.stats is None:  # --benchmark-disable: a smoke run, nothing to record
        return
    median = benchmark.stats.stats.median
    _MEDIANS.setdefault(group, {})[impl] = median
    _MINIMA.setdefault(group, {})[impl] = benchmark.stats.stats.min
    benchmark.extra_info["median_s"] = median
    if "iterations" in extra and not group.startswith("batch"):
        _ITERATIONS.setdefault(group, {})[impl] = extra["iterations"]
    for name in _REFERENCES:
        reference = _MEDIANS[group].get(name)
        if reference is not None and impl not in _REFERENCES:
            key = "speedup" if name == "numpy" else f"speedup_vs_{name}"
            benchmark.extra_info[key] = reference / median
            benchmark.extra_info[key + "_of_minima"] = _MINIMA[group][name] / _MINIMA[group][impl]


def _per_iteration(benchmark, group: str, impl: str, n_iterations: int) -> None:
    """Replaces a whole-solve timing by its time per iteration, and the ratios with it."""
    if benchmark.stats is None:
        return
    _MEDIANS[group][impl] /= n_iterations
    _MINIMA[group][impl] /= n_iterations
    benchmark.extra_info["per_iteration_s"] = _MEDIANS[group][impl]
    for name in _REFERENCES:
        reference = _MEDIANS[group].get(name)
        if reference is not None:
            key = "speedup" if name == "numpy" else f"speedup_vs_{name}"
            benchmark.extra_info[key] = reference / _MEDIANS[group][impl]
            benchmark.extra_info[key + "_of_minima"] = _MINIMA[group][name] / _MINIMA[group][impl]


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
        minima = _MINIMA[group]
        for reference in _REFERENCES:
            if reference not in times:
                continue
            ratios = [
                f"{impl} {times[reference] / seconds:.1f}x (of minima "
                f"{minima[reference] / minima[impl]:.1f}x)"
                for impl, seconds in times.items()
                if impl not in _REFERENCES
            ]
            line += f" -> speed-up vs {reference}: " + ", ".join(ratios)
        if "value_iteration" in times and "newton" in times:
            line += f" -> newton / value_iteration = {times['value_iteration'] / times['newton']:.1f}x faster"
        if "batch" in times and "one" in times:
            line += f" -> batch / one = {times['batch'] / times['one']:.1f}"
        if "batch" in times and "loop" in times:
            line += f", loop / batch = {times['loop'] / times['batch']:.1f}"
        if "batch-1-thread" in times and "loop" in times:
            line += f", loop / batch-1-thread = {times['loop'] / times['batch-1-thread']:.1f}"
        reporter.write_line(line)


_ADAM = optax.adam(LEARNING_RATE)


def _prepared(mdp, features, target):
    """The solver's prepared problem (feature layout, transposes, predecessor lists), as
    ``mce_irl`` builds it once per solve."""
    dtype = mdp.dtype
    model = irl_features.feature_model(mdp, features, dtype)
    target = jnp.asarray(target, dtype)
    kind = "features" if target.shape == model.theta_shape else "occupancy"
    return irl_mce._prepare(
        mdp,
        model,
        target,
        predecessors(mdp),
        kind=kind,
        method=resolve_method("auto", mdp.n_states),
        dtype=dtype,
    )


@jax.jit
def _jax_iteration(problem, theta, opt_state):
    """One MCE-IRL iteration, the body of ``mce_irl``'s loop: soft VI, occupancy, the Eq. 12
    gradient and an Adam update."""
    controls = irl_mce._controls(None, None, None, 1, 100_000, LEARNING_RATE, 0.0, theta.dtype)
    warm = irl_mce._Warm(jnp.zeros_like(problem.initial), problem.initial)
    evaluation = irl_mce._evaluate(problem, theta, controls, warm)
    updates, opt_state = _ADAM.update(evaluation.grad, opt_state, theta)
    return theta + updates, opt_state, evaluation.gap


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
        prepared = _prepared(problem.mdp, problem.phi, problem.target)

        def run():
            return jax.block_until_ready(_jax_iteration(prepared, theta_j, opt_state))[2]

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
                optimizer="adam",
                l2=0.0,
                max_iterations=cap,
                grad_tol=None,
                gap_tol=None if fixed else GAP_TOL,
                learning_rate=LEARNING_RATE,
            )
            return jax.block_until_ready(result.theta), int(result.iterations)

        run()  # compile
        theta, iterations = benchmark.pedantic(run, **rounds)
    median = _median(benchmark)
    per_iteration = None if median is None else median / max(int(iterations), 1)
    _record(benchmark, group, impl, iterations=int(iterations), per_iteration_s=per_iteration)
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
            optimizer="adam",
            l2=0.0,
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


_BATCH_OPTIONS = {
    "max_iterations": BATCH_ITERATIONS,
    "grad_tol": None,
    "gap_tol": None,
    "optimizer": "adam",
    "l2": 0.0,
}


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

        if not benchmark.disabled:  # compile outside the timing (a smoke run times nothing)
            run()
        benchmark.pedantic(run, rounds=3, iterations=1)
    else:
        _one(mdps[0], features[0], targets[0])

        def loop():
            return [_one(mdp, f, t) for mdp, f, t in zip(mdps, features, targets, strict=True)]

        benchmark.pedantic(loop, rounds=1, iterations=1)
    _record(benchmark, group, impl, batch_size=BATCH_SIZE, iterations=BATCH_ITERATIONS)


# ------------------------------------------- issue 11: one-hot state features, imitation-style
CLIFF_WORLDS = {"7x4": (7, 4, 9), "100x20": (100, 20, 110)}
_CLIFF_ONE_HOT: dict[str, tuple] = {}


def _cliff_one_hot(name):
    """seals' CliffWorld with one-hot state features (imitation's tabular setting)."""
    if name not in _CLIFF_ONE_HOT:
        width, height, horizon = CLIFF_WORLDS[name]
        transition, initial, _, _ = ref.windy_cliff(width, height)
        n_states = width * height
        observations = np.eye(n_states)
        mdp = irl.TabularMDP(transition, initial, horizon=horizon).with_layout("auto")
        rng = np.random.default_rng(width)
        expert = irl.soft_value_iteration(mdp, rng.normal(size=n_states)).policy
        demo_state = np.asarray(irl.occupancy_measures(mdp, expert).state)
        _CLIFF_ONE_HOT[name] = (transition, initial, observations, demo_state, horizon, mdp)
    return _CLIFF_ONE_HOT[name]


IN_LOOP_ITERATIONS = {"7x4": 1000, "100x20": 10}


@pytest.mark.parametrize(
    "impl",
    ["imitation", "numpy", "jax-one-hot", "jax-tabular", "jax-in-loop", "jax-in-loop-tabular"],
)
@pytest.mark.parametrize("name", list(CLIFF_WORLDS))
def test_one_iteration_one_hot_state_features(benchmark, name, impl):
    """One MCE-IRL iteration on CliffWorld with one-hot state features: imitation's structure
    (scipy logsumexp, (S, F) observation matrix, state occupancy), the lean NumPy reference
    (numpy logsumexp, (S, A, F) features), irl with the one-hot matrix and with
    ``features="state"`` (one jitted iteration per call, dispatch included), and the same two
    inside ``mce_irl``'s compiled training loop (``jax-in-loop*``: a fixed number of Adam
    iterations, the time per iteration recorded; what an iteration costs while training)."""
    transition, initial, observations, demo_state, horizon, mdp = _cliff_one_hot(name)
    n_states = observations.shape[0]
    group = f"iteration-one-hot-cliff{name}"
    benchmark.group = group
    large = n_states > 1000
    rounds = {"rounds": 3 if large else 20, "iterations": 1, "warmup_rounds": 1}
    theta = np.zeros(n_states)
    if impl == "imitation":
        problem = (transition, initial, observations, demo_state, horizon)
        state = ref.adam_init(theta)
        grad = benchmark.pedantic(
            lambda: ref.imitation_step(problem, theta, state, LEARNING_RATE)[2], **rounds
        )
    elif impl == "numpy":
        if large:
            pytest.skip("the lean reference's (S, A, F) features take 128 MB at 2,000 states")
        features = np.repeat(observations[:, None, :], 4, axis=1)
        problem = (transition, initial, features, demo_state, horizon, 1.0)
        state = ref.adam_init(theta)
        grad = benchmark.pedantic(
            lambda: ref.mce_step(problem, theta, state, LEARNING_RATE)[2], **rounds
        )
    elif impl.startswith("jax-in-loop"):
        features = "state" if impl.endswith("tabular") else observations
        n_iterations = IN_LOOP_ITERATIONS[name]

        def solve():
            result = irl.mce_irl(
                mdp,
                features,
                demo_state,
                optimizer="adam",
                l2=0.0,
                grad_tol=None,
                gap_tol=None,
                max_iterations=n_iterations,
                learning_rate=LEARNING_RATE,
            )
            assert int(result.iterations) == n_iterations
            return jax.block_until_ready(result.feature_gap)

        solve()
        grad = benchmark.pedantic(solve, rounds=3 if large else 10, iterations=1, warmup_rounds=1)
        _record(benchmark, group, impl, n_states=n_states, iterations_per_call=n_iterations)
        _per_iteration(benchmark, group, impl, n_iterations)
        assert np.all(np.isfinite(np.asarray(grad)))
        return
    else:
        features = observations if impl == "jax-one-hot" else "state"
        prepared = _prepared(mdp, features, demo_state)
        theta_j = jnp.asarray(theta)
        opt_state = _ADAM.init(theta_j)

        def run():
            return jax.block_until_ready(_jax_iteration(prepared, theta_j, opt_state))[2]

        run()
        rounds = {**rounds, "iterations": 5 if large else 50}
        grad = benchmark.pedantic(run, **rounds)
    _record(benchmark, group, impl, n_states=n_states)
    assert np.all(np.isfinite(np.asarray(grad)))


# ------------------------------------------------ issue 11: discounted cliff 90, Newton vs VI
_DISCOUNTED: dict[str, tuple] = {}


def _discounted_cliff90():
    """The windy cliff 15 x 6 at gamma = 0.99 (no horizon), its (x, y, cliff, goal) state
    features and the feature expectation of a soft expert of the same discounted MDP (a target
    the learner can meet; the finite-horizon problem's target is not one: its occupancy sums to
    H = 18, a discounted one to 1 / (1 - gamma) = 100)."""
    if not _DISCOUNTED:
        transition, initial, state_features, _ = ref.windy_cliff(15, 6)
        mdp = irl.TabularMDP(transition, initial, discount=0.99).to_sparse()
        features = np.repeat(state_features[:, None, :], 4, axis=1)
        theta_true = np.random.default_rng(0).normal(size=4)
        expert = irl.soft_value_iteration(mdp, features @ theta_true).policy
        visits = np.asarray(irl.occupancy_measures(mdp, expert).state_action)
        target = np.einsum("sa,saf->f", visits, features)
        _DISCOUNTED["cliff90"] = (mdp, jnp.asarray(features), jnp.asarray(target))
    return _DISCOUNTED["cliff90"]


@pytest.mark.parametrize("impl", ["value_iteration", "newton"])
def test_discounted_cliff90_full_solve(benchmark, impl):
    """The windy cliff 15 x 6 at gamma = 0.99, solved to the gap tolerance with Adam: the
    previous inner solver (soft value iteration with MacQueen bounds, warm-started) against
    Newton (soft policy iteration, the occupancy from the last LU)."""
    mdp, features, target = _discounted_cliff90()
    group = "solve-discounted-cliff90-gamma0.99"
    benchmark.group = group

    def run():
        result = irl.mce_irl(
            mdp,
            features,
            target,
            optimizer="adam",
            l2=0.0,
            grad_tol=None,
            gap_tol=GAP_TOL,
            max_iterations=5000,
            method=impl,
        )
        return jax.block_until_ready(result.theta), int(result.iterations), bool(result.converged)

    run()  # compile
    theta, iterations, converged = benchmark.pedantic(run, rounds=2, iterations=1)
    _record(benchmark, group, impl, iterations=iterations)
    benchmark.extra_info["converged"] = converged
    benchmark.extra_info["theta"] = np.asarray(theta).tolist()
    assert converged
    assert np.all(np.isfinite(np.asarray(theta)))


# -------------------------------------------- issue 11: a batch of 1,000 with tolerances
@pytest.fixture(scope="module")
def converging_batch():
    """1,000 random 16 x 3 x H20 MDPs whose targets are feature expectations of soft experts."""
    rng = np.random.default_rng(2000)
    n_states, n_actions, horizon = 16, 3, 20
    mdps, features, targets = [], [], []
    for _ in range(BATCH_SIZE):
        mdp = irl.TabularMDP(
            ref.random_transition(rng, n_states, n_actions),
            rng.dirichlet(np.ones(n_states)),
            horizon=horizon,
        )
        phi = rng.normal(size=(n_states, n_actions, 3))
        expert = irl.soft_value_iteration(mdp, phi @ rng.normal(size=3), validate=False).policy
        visits = np.asarray(irl.occupancy_measures(mdp, expert, validate=False).state_action)
        mdps.append(mdp)
        features.append(phi)
        targets.append(np.einsum("sa,saf->f", visits, phi))
    return mdps, irl.stack_mdps(mdps), np.stack(features), np.stack(targets)


@pytest.mark.parametrize("optimizer", ["lbfgs", "adam"])
@pytest.mark.parametrize("impl", ["batch", "batch-1-thread", "loop"])
def test_batch_of_1000_with_tolerances(benchmark, converging_batch, impl, optimizer):
    """1,000 MDPs solved to the default tolerances: one mce_irl_batch call (its default, a host
    thread per core; and ``workers=1``) vs a Python loop over mce_irl."""
    mdps, stacked, features, targets = converging_batch
    group = f"batch-{BATCH_SIZE}-16x3-H20-tolerances-{optimizer}"
    benchmark.group = group
    options = {"optimizer": optimizer, "l2": 0.0, "max_iterations": 1000}
    if impl.startswith("batch"):
        if impl == "batch-1-thread":
            options["workers"] = 1

        def run():
            result = irl.mce_irl_batch(stacked, features, targets, **options)
            return jax.block_until_ready(result.theta), np.asarray(result.iterations)

    else:

        def run():
            out = [
                irl.mce_irl(m, f, t, **options)
                for m, f, t in zip(mdps, features, targets, strict=True)
            ]
            return np.stack([np.asarray(r.theta) for r in out]), np.array(
                [int(r.iterations) for r in out]
            )

    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", irl.ConvergenceWarning)
        if not benchmark.disabled:  # compile outside the timing (a smoke run times nothing)
            if impl.startswith("batch"):
                irl.mce_irl_batch(stacked, features, targets, **options)
            else:
                irl.mce_irl(mdps[0], features[0], targets[0], **options)
        _, iterations = benchmark.pedantic(run, rounds=1, iterations=1, warmup_rounds=0)
    _record(
        benchmark,
        group,
        impl,
        batch_size=BATCH_SIZE,
        total_iterations=int(np.sum(iterations)),
        max_iterations=int(np.max(iterations)),
    )
